//! Non-articulatory channels: blinks, gaze and small head motion, generated from a seed so that
//! the same utterance and seed give the same face, and switched on and off one by one.
//!
//! A [`Channels`] track gives a [`Pose`] at any time: the eyelids' closure (the `eyeBlinkLeft`
//! and `eyeBlinkRight` Face Units), the eyes' direction in the head (drawn with the `eyeLook*`
//! units) and the head's rotation in degrees. The renderer adds these to the six articulatory
//! parameters in its deformation pass; the six parameters themselves are never read or changed
//! here, so the articulation is the same with the channels on or off.
//!
//! - **Blinks** come at the rate and with the durations people show while talking (figures and
//!   sources at [`CONVERSATION_BLINKS_PER_MIN`] and [`BLINK_DURATION_S`]); the lids close faster
//!   than they open. No blink covers the centre of a bilabial closure, so the lips' cue for
//!   [p b m] stays in view of a viewer who watches the eyes.
//! - **Gaze**: fixations toward the camera with small saccades between them, now and then a
//!   short look away; saccade durations follow the main sequence ([`saccade_duration`]). The
//!   eyes counter-rotate against the head motion, so the fixation stays on the camera.
//! - **Head motion**: a slow drift on each axis plus a nod that follows the speech envelope,
//!   softly limited to [`HEAD_LIMITS_DEG`].
//!
//! Each channel draws from its own random stream, so switching one on or off leaves the others
//! unchanged.

use crate::rng::Rng;

/// The Face Units the channels drive, in the order the renderer stores them.
pub const UNITS: [&str; N_UNITS] = [
    "eyeBlinkLeft",
    "eyeBlinkRight",
    "eyeLookUpLeft",
    "eyeLookDownLeft",
    "eyeLookInLeft",
    "eyeLookOutLeft",
    "eyeLookUpRight",
    "eyeLookDownRight",
    "eyeLookInRight",
    "eyeLookOutRight",
];

/// Number of [`UNITS`].
pub const N_UNITS: usize = 10;

/// Spontaneous blink rates (blinks per minute) of healthy adults at rest, in conversation and
/// while reading: the means of Bentivoglio, Bressman, Cassetta, Carretta, Tonali & Albanese
/// (1997), "Analysis of blink rate patterns in normal subjects", Movement Disorders 12(6),
/// 1028–1034.
pub const REST_BLINKS_PER_MIN: f64 = 17.0;
/// See [`REST_BLINKS_PER_MIN`]; the rate a talking face blinks at.
pub const CONVERSATION_BLINKS_PER_MIN: f64 = 26.0;
/// See [`REST_BLINKS_PER_MIN`].
pub const READING_BLINKS_PER_MIN: f64 = 4.5;

/// The span of a blink's duration, seconds: a blink lasts 100 to 400 ms (Schiffman, "Sensation
/// and Perception", 5th ed., 2001); spontaneous blinks are drawn in the middle of that span.
pub const BLINK_DURATION_S: (f64, f64) = (0.15, 0.30);

/// The share of a blink spent closing, fully closed, and opening: the down phase is about twice
/// as fast as the up phase (Evinger, Manning & Sibony (1991), "Eyelid movements. Mechanisms and
/// normal data", Investigative Ophthalmology & Visual Science 32(2), 387–400).
const BLINK_PHASES: (f64, f64) = (0.3, 0.1);

/// The shortest time between two blinks' starts, seconds (no double blinks).
const MIN_BLINK_INTERVAL_S: f64 = 0.6;

/// How far a blink is kept from a bilabial closure's centre, seconds, on either side.
const BILABIAL_MARGIN_S: f64 = 0.03;

/// Limits of the head's rotation, degrees: pitch, yaw, roll. Small: a speaker facing a camera.
pub const HEAD_LIMITS_DEG: [f64; 3] = [4.0, 5.0, 3.0];

/// The largest eye rotation asked of the Face Units, degrees, on each axis.
pub const GAZE_LIMIT_DEG: f64 = 15.0;

/// Which channels are on, and the seed they are drawn from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ChannelOptions {
    pub blink: bool,
    pub gaze: bool,
    pub head_motion: bool,
    pub seed: u64,
}

impl ChannelOptions {
    /// All off: the face moves only with the six parameters.
    pub const OFF: ChannelOptions = ChannelOptions {
        blink: false,
        gaze: false,
        head_motion: false,
        seed: 0,
    };

    /// All on, from `seed`.
    pub fn all(seed: u64) -> ChannelOptions {
        ChannelOptions {
            blink: true,
            gaze: true,
            head_motion: true,
            seed,
        }
    }

    /// Whether any channel is on.
    pub fn any(&self) -> bool {
        self.blink || self.gaze || self.head_motion
    }

    /// Whether a channel needs the speaker's eyelid and eye Face Units.
    pub fn needs_units(&self) -> bool {
        self.blink || self.gaze
    }

    /// `blink=on gaze=off head_motion=on seed=3`, for reports.
    pub fn describe(&self) -> String {
        let s = |b: bool| if b { "on" } else { "off" };
        format!(
            "blink={} gaze={} head_motion={} seed={}",
            s(self.blink),
            s(self.gaze),
            s(self.head_motion),
            self.seed
        )
    }
}

/// Parses an on/off cell or flag value: `on`, `off`, `1`, `0`, `true`, `false`, `yes`, `no`.
pub fn parse_switch(s: &str) -> Result<bool, String> {
    match s.trim().to_ascii_lowercase().as_str() {
        "on" | "1" | "true" | "yes" => Ok(true),
        "off" | "0" | "false" | "no" => Ok(false),
        o => Err(format!(
            "`{o}` is not on or off (also 1/0, true/false, yes/no)"
        )),
    }
}

/// What the channels add to one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// Eyelid closure of the speaker's left and right eye: 0 open, 1 closed.
    pub blink: [f32; 2],
    /// The eyes' direction in the head, degrees: yaw (positive towards the speaker's left) and
    /// pitch (positive up).
    pub gaze_deg: [f32; 2],
    /// The head's rotation, degrees: pitch (positive: chin up), yaw (positive: turning to the
    /// speaker's left) and roll (positive: the top of the head to the speaker's left).
    pub head_deg: [f32; 3],
}

impl Pose {
    /// Open eyes looking straight ahead, the head still.
    pub const REST: Pose = Pose {
        blink: [0.0; 2],
        gaze_deg: [0.0; 2],
        head_deg: [0.0; 3],
    };

    pub fn is_rest(&self) -> bool {
        *self == Pose::REST
    }
}

/// The loudness of a sound over time: 0 (silence, or 40 dB below the loudest) to 1, every 10 ms.
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    /// Values per second.
    pub rate: f64,
    pub values: Vec<f32>,
}

impl Envelope {
    /// The envelope of interleaved samples: RMS over 10 ms windows, in dB relative to the
    /// loudest window, mapped from −40 dB (0) to 0 dB (1).
    pub fn from_samples(samples: &[f32], channels: u16, rate: u32) -> Envelope {
        let ch = channels.max(1) as usize;
        let window = ((rate as usize) / 100).max(1);
        let frames = samples.len() / ch;
        let mut rms = Vec::with_capacity(frames / window + 1);
        let mut k = 0;
        while k < frames {
            let end = (k + window).min(frames);
            let mut acc = 0.0f64;
            for f in k..end {
                let mut m = 0.0f64;
                for c in 0..ch {
                    m += samples[f * ch + c] as f64;
                }
                m /= ch as f64;
                acc += m * m;
            }
            rms.push((acc / (end - k) as f64).sqrt());
            k = end;
        }
        let peak = rms.iter().copied().fold(0.0, f64::max);
        let values = rms
            .iter()
            .map(|&r| {
                if peak <= 0.0 || r <= 0.0 {
                    return 0.0;
                }
                let db = 20.0 * (r / peak).log10();
                ((db + 40.0) / 40.0).clamp(0.0, 1.0) as f32
            })
            .collect();
        Envelope {
            rate: rate as f64 / window as f64,
            values,
        }
    }

    /// The value at `t` (linear between windows; 0 outside the sound).
    pub fn at(&self, t: f64) -> f64 {
        if self.values.is_empty() || t < 0.0 {
            return 0.0;
        }
        let x = t * self.rate;
        let i = x.floor() as usize;
        if i + 1 >= self.values.len() {
            return if i < self.values.len() {
                self.values[i] as f64
            } else {
                0.0
            };
        }
        let f = x - i as f64;
        self.values[i] as f64 * (1.0 - f) + self.values[i + 1] as f64 * f
    }

    /// The envelope smoothed by a centred moving average `width` seconds wide.
    pub fn smoothed(&self, width: f64) -> Envelope {
        let half = ((width * self.rate) / 2.0).round().max(0.0) as usize;
        let n = self.values.len();
        let mut prefix = vec![0.0f64; n + 1];
        for (i, v) in self.values.iter().enumerate() {
            prefix[i + 1] = prefix[i] + *v as f64;
        }
        let values = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
                ((prefix[b] - prefix[a]) / (b - a) as f64) as f32
            })
            .collect();
        Envelope {
            rate: self.rate,
            values,
        }
    }
}

/// One blink: it starts closing at `start` and is open again `duration` seconds later.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blink {
    pub start: f64,
    pub duration: f64,
}

impl Blink {
    pub fn end(&self) -> f64 {
        self.start + self.duration
    }

    /// Whether the lids are (at all) lowered at `t`.
    pub fn covers(&self, t: f64) -> bool {
        t >= self.start && t <= self.end()
    }

    /// Eyelid closure at `t`: a smooth fall over the closing phase, closed, a slower rise.
    pub fn closure(&self, t: f64) -> f64 {
        let u = (t - self.start) / self.duration;
        if !(0.0..=1.0).contains(&u) {
            return 0.0;
        }
        let (close, hold) = BLINK_PHASES;
        let ease = |x: f64| 0.5 - 0.5 * (std::f64::consts::PI * x.clamp(0.0, 1.0)).cos();
        if u < close {
            ease(u / close)
        } else if u < close + hold {
            1.0
        } else {
            1.0 - ease((u - close - hold) / (1.0 - close - hold))
        }
    }
}

/// A fixation: from `start` the eyes move (a saccade) to `yaw`, `pitch` degrees off the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fixation {
    pub start: f64,
    pub yaw: f64,
    pub pitch: f64,
}

/// The duration of a saccade of `amplitude` degrees, seconds: the main sequence
/// D = 2.2 ms/° · A + 21 ms (Carpenter, "Movements of the Eyes", 2nd ed., 1988).
pub fn saccade_duration(amplitude: f64) -> f64 {
    (2.2 * amplitude.abs() + 21.0) * 1e-3
}

/// One slow component of the head's drift on one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Wave {
    amplitude: f64,
    /// Hz.
    frequency: f64,
    phase: f64,
}

/// The channels of one utterance.
#[derive(Clone, Debug, PartialEq)]
pub struct Channels {
    pub options: ChannelOptions,
    pub duration: f64,
    blinks: Vec<Blink>,
    fixations: Vec<Fixation>,
    /// Drift components per axis (pitch, yaw, roll).
    drift: [Vec<Wave>; 3],
    /// The smoothed speech envelope the nods follow, and its mean.
    envelope: Option<(Envelope, f64)>,
}

/// Seeds of the three channels' random streams, mixed with the options' seed.
const BLINK_STREAM: u64 = 0x0b11_4b5e_ed00_0001;
const GAZE_STREAM: u64 = 0x06a2_e5ee_d000_0002;
const HEAD_STREAM: u64 = 0x0ead_5eed_0000_0003;

/// Degrees of nod per unit of the smoothed envelope above its mean.
const NOD_DEG: f64 = 2.5;
/// Degrees of yaw per unit of envelope above its mean (the head turns a little with emphasis).
const ENVELOPE_YAW_DEG: f64 = 0.8;

impl Channels {
    /// The channels for an utterance of `duration` seconds whose bilabial closures (the lips'
    /// contact cores, seconds) are `closures`, with the speech `envelope` when there is sound.
    /// They are made a second past `duration`, for frames rounded up.
    pub fn generate(
        options: &ChannelOptions,
        duration: f64,
        closures: &[(f64, f64)],
        envelope: Option<&Envelope>,
    ) -> Channels {
        let span = duration.max(0.0) + 1.0;
        let mut centres: Vec<f64> = closures.iter().map(|(a, b)| 0.5 * (a + b)).collect();
        centres.sort_by(f64::total_cmp);
        let blinks = if options.blink {
            blinks(&mut Rng::new(options.seed ^ BLINK_STREAM), span, &centres)
        } else {
            Vec::new()
        };
        let fixations = if options.gaze {
            fixations(&mut Rng::new(options.seed ^ GAZE_STREAM), span)
        } else {
            Vec::new()
        };
        let mut drift: [Vec<Wave>; 3] = Default::default();
        if options.head_motion {
            let mut rng = Rng::new(options.seed ^ HEAD_STREAM);
            // Amplitudes per axis (degrees): pitch, yaw, roll.
            let amps = [0.8, 1.2, 0.6];
            for (axis, waves) in drift.iter_mut().enumerate() {
                for _ in 0..3 {
                    waves.push(Wave {
                        amplitude: amps[axis] * rng.uniform(0.4, 1.0),
                        frequency: rng.uniform(0.07, 0.45),
                        phase: rng.uniform(0.0, std::f64::consts::TAU),
                    });
                }
            }
        }
        let envelope = match envelope {
            Some(e) if options.head_motion && !e.values.is_empty() => {
                let s = e.smoothed(0.2);
                let mean = s.values.iter().map(|&v| v as f64).sum::<f64>() / s.values.len() as f64;
                Some((s, mean))
            }
            _ => None,
        };
        Channels {
            options: *options,
            duration,
            blinks,
            fixations,
            drift,
            envelope,
        }
    }

    /// The blinks, in time order.
    pub fn blinks(&self) -> &[Blink] {
        &self.blinks
    }

    /// The fixations, in time order.
    pub fn fixations(&self) -> &[Fixation] {
        &self.fixations
    }

    /// The head's rotation at `t`, degrees (pitch, yaw, roll), within [`HEAD_LIMITS_DEG`].
    pub fn head_at(&self, t: f64) -> [f64; 3] {
        if !self.options.head_motion {
            return [0.0; 3];
        }
        let mut out = [0.0; 3];
        for (axis, waves) in self.drift.iter().enumerate() {
            out[axis] = waves
                .iter()
                .map(|w| w.amplitude * (std::f64::consts::TAU * w.frequency * t + w.phase).sin())
                .sum();
        }
        if let Some((e, mean)) = &self.envelope {
            let above = e.at(t) - mean;
            out[0] += NOD_DEG * above;
            out[1] += ENVELOPE_YAW_DEG * above;
        }
        for (v, limit) in out.iter_mut().zip(HEAD_LIMITS_DEG) {
            *v = limit * (*v / limit).tanh();
        }
        out
    }

    /// Where the eyes look at `t`, degrees off the camera (yaw, pitch), in the world.
    pub fn gaze_at(&self, t: f64) -> [f64; 2] {
        let i = self.fixations.partition_point(|f| f.start <= t);
        if i == 0 {
            return [0.0; 2];
        }
        let cur = self.fixations[i - 1];
        let prev = if i >= 2 {
            let p = self.fixations[i - 2];
            [p.yaw, p.pitch]
        } else {
            [0.0; 2]
        };
        let amp = (cur.yaw - prev[0]).hypot(cur.pitch - prev[1]);
        let u = ((t - cur.start) / saccade_duration(amp)).clamp(0.0, 1.0);
        // A saccade's position profile: fast in its middle, smooth at both ends.
        let s = u * u * (3.0 - 2.0 * u);
        [
            prev[0] + (cur.yaw - prev[0]) * s,
            prev[1] + (cur.pitch - prev[1]) * s,
        ]
    }

    /// Eyelid closure at `t` (both eyes blink together).
    pub fn blink_at(&self, t: f64) -> f64 {
        let i = self.blinks.partition_point(|b| b.start <= t);
        if i == 0 {
            return 0.0;
        }
        self.blinks[i - 1].closure(t)
    }

    /// The pose at `t`.
    pub fn at(&self, t: f64) -> Pose {
        let head = self.head_at(t);
        let b = self.blink_at(t) as f32;
        let gaze = if self.options.gaze {
            let g = self.gaze_at(t);
            // The eyes hold the fixation in the world while the head turns: eye = gaze − head.
            let yaw = (g[0] - head[1]).clamp(-GAZE_LIMIT_DEG, GAZE_LIMIT_DEG);
            let pitch = (g[1] - head[0]).clamp(-GAZE_LIMIT_DEG, GAZE_LIMIT_DEG);
            [yaw as f32, pitch as f32]
        } else {
            [0.0; 2]
        };
        Pose {
            blink: [b, b],
            gaze_deg: gaze,
            head_deg: head.map(|v| v as f32),
        }
    }
}

/// Blinks over `[0, span)`: intervals log-normal around the conversation rate, at least
/// [`MIN_BLINK_INTERVAL_S`] apart, each moved later past any bilabial centre it would cover.
fn blinks(rng: &mut Rng, span: f64, centres: &[f64]) -> Vec<Blink> {
    let mean = 60.0 / CONVERSATION_BLINKS_PER_MIN;
    let sigma: f64 = 0.5;
    let mu = mean.ln() - 0.5 * sigma * sigma;
    let interval = |rng: &mut Rng| (mu + sigma * rng.gauss()).exp().max(MIN_BLINK_INTERVAL_S);
    let mut out: Vec<Blink> = Vec::new();
    let mut t = rng.uniform(0.2, mean);
    while t < span {
        let duration = rng.uniform(BLINK_DURATION_S.0, BLINK_DURATION_S.1);
        let mut start = t;
        // Past every centre the blink would cover (centres are sorted).
        for &c in centres {
            if c + BILABIAL_MARGIN_S < start {
                continue;
            }
            if c - BILABIAL_MARGIN_S > start + duration {
                break;
            }
            start = c + BILABIAL_MARGIN_S;
        }
        if start >= span {
            break;
        }
        out.push(Blink { start, duration });
        t = start + interval(rng);
    }
    out
}

/// Fixations over `[0, span)`: mostly on the camera with small saccades (between a viewer's
/// eyes), now and then a short look away, down or to the side, and back.
fn fixations(rng: &mut Rng, span: f64) -> Vec<Fixation> {
    let mut out = Vec::new();
    let mut t = rng.uniform(0.2, 1.0);
    let mut away = false;
    while t < span {
        let (yaw, pitch, hold) = if !away && rng.unit() < 0.15 {
            away = true;
            let yaw = rng.sign() * rng.uniform(3.0, 8.0);
            let pitch = -rng.uniform(0.0, 5.0);
            (yaw, pitch, rng.uniform(0.4, 1.0))
        } else {
            away = false;
            let yaw = 0.8 * rng.gauss();
            let pitch = 0.5 * rng.gauss();
            // Log-normal holds, median 1 s.
            (yaw, pitch, (0.5 * rng.gauss()).exp())
        };
        out.push(Fixation {
            start: t,
            yaw: yaw.clamp(-GAZE_LIMIT_DEG, GAZE_LIMIT_DEG),
            pitch: pitch.clamp(-GAZE_LIMIT_DEG, GAZE_LIMIT_DEG),
        });
        t += hold.max(0.3);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_gives_rest() {
        let c = Channels::generate(&ChannelOptions::OFF, 5.0, &[], None);
        for k in 0..500 {
            assert!(c.at(k as f64 * 0.01).is_rest());
        }
    }

    #[test]
    fn channels_are_independent_streams() {
        let all = Channels::generate(&ChannelOptions::all(7), 20.0, &[], None);
        let blink_only = Channels::generate(
            &ChannelOptions {
                blink: true,
                seed: 7,
                ..ChannelOptions::OFF
            },
            20.0,
            &[],
            None,
        );
        assert_eq!(all.blinks(), blink_only.blinks());
        assert!(!all.fixations().is_empty());
    }

    #[test]
    fn blink_closes_faster_than_it_opens() {
        let b = Blink {
            start: 1.0,
            duration: 0.2,
        };
        assert_eq!(b.closure(0.99), 0.0);
        assert_eq!(b.closure(1.0 + 0.2 * 0.35), 1.0);
        assert_eq!(b.closure(1.21), 0.0);
        // Half closed on the way down sooner than half open on the way up.
        let down = (0..200)
            .map(|i| 1.0 + i as f64 * 1e-3)
            .find(|&t| b.closure(t) >= 0.5);
        let up = (0..200)
            .map(|i| 1.2 - i as f64 * 1e-3)
            .find(|&t| b.closure(t) >= 0.5);
        assert!(down.unwrap() - 1.0 < 1.2 - up.unwrap());
    }

    #[test]
    fn switch_values() {
        assert_eq!(parse_switch("On"), Ok(true));
        assert_eq!(parse_switch("0"), Ok(false));
        assert!(parse_switch("maybe").is_err());
    }
}
