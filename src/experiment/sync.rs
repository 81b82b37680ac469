//! Sound–visual synchrony measured in an encoded stimulus, not taken from what was asked: ffprobe
//! gives the presentation time of the first decoded video frame and of the first decoded audio
//! frame (after the encoder's priming samples, which the mp4 edit list skips), and the decoded
//! sound is cross-correlated with the sound that went in (before its shift) to find where that
//! sound starts in the file. The offset is then
//!
//! ```text
//! offset = (first audio PTS + lag / rate) − first video PTS
//! ```
//!
//! positive when the sound comes later than the face, as `av_offset_ms`. The lag is searched over
//! every shift the clip allows, coarse to fine (10 ms, then 1 ms energy envelopes, then single
//! samples within ±3 ms of each of the envelopes' best few, the samples' correlation choosing),
//! so a wrong request cannot steer it.

use std::path::Path;
use std::process::Command;

use super::video::Decoded;
use super::ExperimentError;
use crate::sound::Sound;

/// What was measured in one file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SyncReport {
    /// Presentation time of the first video frame, seconds.
    pub video_first_pts: f64,
    /// Presentation time of the first audio sample, seconds (`None`: no audio stream).
    pub audio_first_pts: Option<f64>,
    /// Where the given sound starts against the first frame, milliseconds (`None`: no audio
    /// stream, or nothing of the sound is left in the clip to find).
    pub av_offset_ms: Option<f64>,
}

/// The presentation time (seconds) of the first frame the decoder gives for `stream` (`v:0`,
/// `a:0`); `None` when the file has no such stream.
pub fn first_frame_pts(path: &Path, stream: &str) -> Result<Option<f64>, ExperimentError> {
    let mut cmd = Command::new("ffprobe");
    cmd.args(["-v", "error", "-select_streams", stream, "-show_frames"])
        // A few packets: the first audio one holds only the encoder's priming, which is skipped.
        .args(["-read_intervals", "%+#8", "-show_entries"])
        .args(["frame=best_effort_timestamp_time", "-of", "csv=p=0"])
        .arg(path);
    let out = super::video::tool_output(cmd, "ffprobe", path)?;
    let text = String::from_utf8_lossy(&out);
    let Some(first) = text.lines().map(str::trim).find(|l| !l.is_empty()) else {
        return Ok(None);
    };
    // The value, then any side data the frame carries (`0.000000,H.26[45] User Data …`).
    let v = first.split(',').next().unwrap_or_default().trim();
    v.parse::<f64>()
        .map(Some)
        .map_err(|_| ExperimentError::Tool {
            program: "ffprobe".into(),
            path: path.to_path_buf(),
            stderr: format!("the first frame's timestamp `{v}` is not a number"),
        })
}

/// The first audio stream decoded to mono f32 at `rate` Hz (ffmpeg mixes and resamples).
fn decode_mono(path: &Path, rate: u32) -> Result<Vec<f32>, ExperimentError> {
    super::video::decode_f32(path, &["-ac", "1", "-ar", &rate.to_string()])
}

/// Measures `path`: the first frames' PTS, and where `reference` (the sound as given, before
/// any shift or noise; `None` when there was none) starts in the decoded audio. ffprobe reads the
/// timestamps and ffmpeg decodes the sound, in separate runs: the independent check of
/// [`measure_decoded`].
pub fn measure(path: &Path, reference: Option<&Sound>) -> Result<SyncReport, ExperimentError> {
    let video_first_pts = first_frame_pts(path, "v:0")?.ok_or_else(|| ExperimentError::Tool {
        program: "ffprobe".into(),
        path: path.to_path_buf(),
        stderr: "the file has no video frame".into(),
    })?;
    let audio_first_pts = first_frame_pts(path, "a:0")?;
    report(video_first_pts, audio_first_pts, reference, |rate| {
        decode_mono(path, rate)
    })
}

/// As [`measure`], from one decoding pass ([`super::video::decode_once`]) of `path`. The sound
/// is mixed to mono here; only when its rate is not the reference's is `path` decoded again,
/// resampled by ffmpeg.
pub fn measure_decoded(
    path: &Path,
    decoded: &Decoded,
    reference: Option<&Sound>,
) -> Result<SyncReport, ExperimentError> {
    let audio = decoded.audio.as_ref();
    report(
        decoded.video_first_pts,
        audio.map(|a| a.first_pts),
        reference,
        |rate| match audio {
            Some(a) if a.sound.rate == rate => {
                Ok(a.sound.mono().iter().map(|&v| v as f32).collect())
            }
            _ => decode_mono(path, rate),
        },
    )
}

/// The report for these first frames' PTS. Where there are both an audio stream and a
/// reference, `mono(rate)` gives the decoded sound as mono at the reference's rate, and the
/// offset is where the reference starts in it.
fn report(
    video_first_pts: f64,
    audio_first_pts: Option<f64>,
    reference: Option<&Sound>,
    mono: impl FnOnce(u32) -> Result<Vec<f32>, ExperimentError>,
) -> Result<SyncReport, ExperimentError> {
    let av_offset_ms = match (audio_first_pts, reference) {
        (Some(a0), Some(r)) if r.rate > 0 => {
            let x: Vec<f32> = r.mono().iter().map(|&v| v as f32).collect();
            best_lag(&mono(r.rate)?, &x)
                .map(|lag| ((a0 + lag as f64 / r.rate as f64) - video_first_pts) * 1000.0)
        }
        _ => None,
    };
    Ok(SyncReport {
        video_first_pts,
        audio_first_pts,
        av_offset_ms,
    })
}

/// The lag `L` (samples) that best explains `y[t] ≈ g·x[t − L]`: the maximum of the
/// cross-correlation Σ y\[t\]·x[t − L], normalised by x's energy in the overlap, over every lag at
/// which the two overlap. `None` when either signal is silent.
pub fn best_lag(y: &[f32], x: &[f32]) -> Option<i64> {
    let energy = |s: &[f32]| s.iter().map(|&v| (v as f64) * (v as f64)).sum::<f64>();
    if y.is_empty() || x.is_empty() || energy(y) <= 1e-12 || energy(x) <= 1e-12 {
        return None;
    }
    // Lags from −(len x − 1) to len y − 1 overlap.
    let (lo, hi) = (-(x.len() as i64 - 1), y.len() as i64 - 1);
    // Coarse: energy envelopes in 10 ms-ish bins over the whole range. Envelopes cannot tell
    // one burst of sound from another, so the best few envelope lags are each refined (1 ms
    // bins, then single samples) and the samples' correlation chooses between them.
    let refine = |window: (i64, i64)| -> Option<(i64, f64)> {
        let mut window = window;
        let bin = 16usize;
        if x.len() >= 4 * bin && y.len() >= 4 * bin {
            let (ey, ex) = (envelope(y, bin), envelope(x, bin));
            let (blo, bhi) = (
                window.0.div_euclid(bin as i64),
                window.1.div_euclid(bin as i64) + 1,
            );
            if let Some(best) = argmax((blo..=bhi).map(|l| (l, correlate(&ey, &ex, l)))) {
                window = (
                    ((best - 3) * bin as i64).max(lo),
                    ((best + 3) * bin as i64).min(hi),
                );
            }
        }
        let lag = argmax((window.0..=window.1).map(|l| (l, correlate(y, x, l))))?;
        Some((lag, correlate(y, x, lag)))
    };
    let bin = 160usize;
    if x.len() < 4 * bin || y.len() < 4 * bin {
        return refine((lo, hi)).map(|(l, _)| l);
    }
    let (ey, ex) = (envelope(y, bin), envelope(x, bin));
    let (blo, bhi) = (lo.div_euclid(bin as i64), hi.div_euclid(bin as i64) + 1);
    let mut coarse: Vec<(i64, f64)> = (blo..=bhi).map(|l| (l, correlate(&ey, &ex, l))).collect();
    coarse.sort_by(|a, b| b.1.total_cmp(&a.1));
    coarse
        .iter()
        .take(8)
        .filter(|(_, v)| *v > 0.0)
        .filter_map(|&(best, _)| {
            refine((
                ((best - 3) * bin as i64).max(lo),
                ((best + 3) * bin as i64).min(hi),
            ))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(l, _)| l)
}

/// How well `x` delayed by `lag`, at its best gain, explains `y`: Σ y\[t\]·x[t − lag] over the
/// overlap, divided by the root of x's energy there. Fitting `y ≈ g·x[t − lag]` leaves a residual
/// of Σ y² − score², so the largest score is the best fit. A raw sum would favour lags that
/// overlap more of `x`: a sound whose end the clip cuts would be found a pitch period or more
/// early, where more of it overlaps an almost periodic copy. Normalised, a longer overlap gains
/// only where `y` really holds it.
fn correlate(y: &[f32], x: &[f32], lag: i64) -> f64 {
    let start = lag.max(0) as usize;
    let end = (x.len() as i64 + lag).min(y.len() as i64);
    if end <= start as i64 {
        return 0.0;
    }
    let (mut sum, mut energy) = (0.0f64, 0.0f64);
    for (&a, &b) in y[start..end as usize]
        .iter()
        .zip(&x[(start as i64 - lag) as usize..])
    {
        sum += a as f64 * b as f64;
        energy += b as f64 * b as f64;
    }
    if energy <= 0.0 {
        0.0
    } else {
        sum / energy.sqrt()
    }
}

/// Energy per bin of `bin` samples, less its 10th percentile (a noise floor, so that steady
/// noise does not pull the coarse search toward the widest overlap).
fn envelope(s: &[f32], bin: usize) -> Vec<f32> {
    let mut e: Vec<f32> = s
        .chunks(bin)
        .map(|c| c.iter().map(|v| v * v).sum::<f32>())
        .collect();
    let mut sorted = e.clone();
    sorted.sort_by(f32::total_cmp);
    let floor = sorted[sorted.len() / 10];
    for v in &mut e {
        *v = (*v - floor).max(0.0);
    }
    e
}

/// The key of the largest value; the first on ties.
fn argmax(it: impl Iterator<Item = (i64, f64)>) -> Option<i64> {
    let mut best: Option<(i64, f64)> = None;
    for (k, v) in it {
        if best.is_none_or(|(_, b)| v > b) {
            best = Some((k, v));
        }
    }
    best.filter(|(_, v)| *v > 0.0).map(|(k, _)| k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn burst(n: usize, seed: u64) -> Vec<f32> {
        let mut r = Rng::from_state(seed);
        (0..n)
            .map(|i| {
                let env = if (n / 4..n / 2).contains(&i) || (3 * n / 5..4 * n / 5).contains(&i) {
                    0.5
                } else {
                    0.0
                };
                env * r.gauss_nonzero() as f32
            })
            .collect()
    }

    #[test]
    fn lags_are_found_whichever_way_the_sound_moved() {
        let x = burst(16000, 7);
        for lag in [0i64, 1, 3200, -1600, -37, 5000] {
            let y: Vec<f32> = (0..x.len() as i64)
                .map(|t| {
                    let s = t - lag;
                    if (0..x.len() as i64).contains(&s) {
                        x[s as usize]
                    } else {
                        0.0
                    }
                })
                .collect();
            assert_eq!(best_lag(&y, &x), Some(lag), "lag {lag}");
        }
        assert_eq!(best_lag(&vec![0.0; 100], &x), None);
    }

    /// A voiced vowel–consonant–vowel: harmonics of a 110 Hz voice under an envelope, so that
    /// shifting it by a pitch period nearly matches it again.
    fn vowels(rate: u32, secs: f64) -> Vec<f32> {
        let n = (rate as f64 * secs) as usize;
        (0..n)
            .map(|i| {
                let t = i as f64 / rate as f64;
                let u = t / secs;
                let env = if (0.4..0.55).contains(&u) { 0.05 } else { 1.0 };
                let v: f64 = (1..=20)
                    .map(|k| {
                        (2.0 * std::f64::consts::PI * 110.0 * k as f64 * t + k as f64).sin()
                            / k as f64
                    })
                    .sum();
                (0.3 * env * v) as f32
            })
            .collect()
    }

    #[test]
    fn a_sound_cut_at_the_clip_end_is_found_at_its_own_lag_not_a_pitch_period_off() {
        // The clip is as long as the sound, so a shifted sound loses its end. A lag one or more
        // pitch periods earlier overlaps more of the sound, which must not make it win.
        let rate = 22050;
        let x = vowels(rate, 0.32);
        for ms in [40.0, 120.0, 200.0, -60.0, -150.0] {
            let lag = (ms * rate as f64 / 1000.0_f64).round() as i64;
            let y: Vec<f32> = (0..x.len() as i64)
                .map(|t| {
                    x.get((t - lag) as usize)
                        .copied()
                        .filter(|_| t >= lag)
                        .unwrap_or(0.0)
                })
                .collect();
            assert_eq!(best_lag(&y, &x), Some(lag), "{ms} ms");
        }
    }

    #[test]
    fn noise_does_not_move_the_peak() {
        let x = burst(16000, 3);
        let mut r = Rng::from_state(99);
        let y: Vec<f32> = (0..x.len())
            .map(|t| {
                let s = if t >= 800 { x[t - 800] } else { 0.0 };
                s + 0.3 * r.gauss_nonzero() as f32
            })
            .collect();
        assert_eq!(best_lag(&y, &x), Some(800));
    }
}
