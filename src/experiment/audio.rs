//! The sound of a stimulus (a [`Sound`]) under the audio conditions — replacing the
//! script's sound (dubbing), shifting it against the face (`av_offset_ms`, positive: the sound
//! comes later), fitting it to the clip's length, and adding white or speech-shaped noise at a
//! signal-to-noise ratio with a fixed seed.

use crate::sound::Sound;

/// The noise added under `audio_snr_db`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NoiseKind {
    /// Flat spectrum.
    White,
    /// White noise shaped by the long-term spectral envelope of the signal itself (an all-pole
    /// filter fitted on the whole signal's average autocorrelation, order 20).
    Speech,
}

impl NoiseKind {
    pub fn name(self) -> &'static str {
        match self {
            NoiseKind::White => "white",
            NoiseKind::Speech => "speech",
        }
    }
    pub fn parse(s: &str) -> Result<NoiseKind, String> {
        match s.trim() {
            "white" => Ok(NoiseKind::White),
            "speech" | "speech-shaped" | "ssn" => Ok(NoiseKind::Speech),
            o => Err(format!("noise `{o}` is not `white` or `speech`")),
        }
    }
}

impl Sound {
    /// Moves the sound by `offset_ms` against the picture (positive: later, silence in front;
    /// negative: the first samples are dropped), then pads with silence or trims so that it lasts
    /// exactly `frames` sample frames.
    pub fn shift_and_fit(&mut self, offset_ms: f64, frames: usize) {
        let ch = self.channels as usize;
        let shift = (offset_ms * self.rate as f64 / 1000.0).round() as i64;
        if shift > 0 {
            let mut v = vec![0.0; shift as usize * ch];
            v.extend_from_slice(&self.samples);
            self.samples = v;
        } else if shift < 0 {
            let drop = ((-shift) as usize * ch).min(self.samples.len());
            self.samples.drain(..drop);
        }
        self.samples.resize(frames * ch, 0.0);
    }

    /// Mean square over every sample (the reference for the SNR).
    pub fn power(&self) -> f64 {
        if self.samples.is_empty() {
            return 0.0;
        }
        self.samples
            .iter()
            .map(|&s| (s as f64).powi(2))
            .sum::<f64>()
            / self.samples.len() as f64
    }

    /// Adds noise of `kind` at `snr_db` relative to `signal_power` (the mean square of the sound
    /// before it was shifted and padded, so padding does not change the level); the same noise
    /// goes to every channel. `shape` is the signal whose spectrum shapes speech-shaped noise.
    pub fn add_noise(
        &mut self,
        kind: NoiseKind,
        snr_db: f64,
        signal_power: f64,
        shape: &Sound,
        seed: u64,
    ) -> Result<(), String> {
        if signal_power <= 0.0 {
            return Err("the sound is silent, so a signal-to-noise ratio means nothing".into());
        }
        let n = self.frames();
        let mut rng = crate::rng::Rng::from_state(seed);
        let mut noise: Vec<f64> = (0..n).map(|_| rng.gauss_nonzero()).collect();
        if kind == NoiseKind::Speech {
            let a = lpc(&shape.mono(), 20);
            // All-pole filter 1/A(z): y[n] = x[n] - Σ a_k y[n-k].
            for i in 0..n {
                let mut y = noise[i];
                for (k, &ak) in a.iter().enumerate().skip(1) {
                    if i >= k {
                        y -= ak * noise[i - k];
                    }
                }
                noise[i] = y;
            }
        }
        let np = noise.iter().map(|v| v * v).sum::<f64>() / n.max(1) as f64;
        if np <= 0.0 {
            return Ok(());
        }
        let gain = (signal_power / 10f64.powf(snr_db / 10.0) / np).sqrt();
        let ch = self.channels as usize;
        for (i, v) in noise.iter().enumerate() {
            for c in 0..ch {
                let s = &mut self.samples[i * ch + c];
                *s = (*s as f64 + v * gain) as f32;
            }
        }
        Ok(())
    }

    /// Channels averaged.
    pub fn mono(&self) -> Vec<f64> {
        let ch = self.channels.max(1) as usize;
        self.samples
            .chunks(ch)
            .map(|c| c.iter().map(|&s| s as f64).sum::<f64>() / ch as f64)
            .collect()
    }
}

/// Linear-prediction coefficients a[0] = 1, a[1..=order] of the long-term average spectrum:
/// autocorrelation averaged over Hann-windowed 32 ms frames (hop 16 ms at 16 kHz-ish), then
/// Levinson–Durbin.
fn lpc(x: &[f64], order: usize) -> Vec<f64> {
    let win = 512.min(x.len().max(1));
    let hop = (win / 2).max(1);
    let hann: Vec<f64> = (0..win)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / win as f64).cos())
        .collect();
    let mut r = vec![0.0; order + 1];
    let mut start = 0;
    let mut frame = vec![0.0; win];
    while start + win <= x.len() {
        for i in 0..win {
            frame[i] = x[start + i] * hann[i];
        }
        for (k, rk) in r.iter_mut().enumerate() {
            *rk += (k..win).map(|i| frame[i] * frame[i - k]).sum::<f64>();
        }
        start += hop;
    }
    let mut a = vec![0.0; order + 1];
    a[0] = 1.0;
    if r[0] <= 0.0 {
        return a;
    }
    r[0] *= 1.0 + 1e-9; // white-noise correction keeps the recursion stable
    let mut err = r[0];
    for i in 1..=order {
        let acc: f64 = (1..i).map(|j| a[j] * r[i - j]).sum::<f64>() + r[i];
        let k = -acc / err;
        let prev = a.clone();
        for j in 1..i {
            a[j] = prev[j] + k * prev[i - j];
        }
        a[i] = k;
        err *= 1.0 - k * k;
        if err <= 0.0 {
            break;
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(rate: u32, secs: f64, hz: f64) -> Sound {
        let n = (rate as f64 * secs) as usize;
        Sound {
            rate,
            channels: 1,
            samples: (0..n)
                .map(|i| {
                    (0.5 * (2.0 * std::f64::consts::PI * hz * i as f64 / rate as f64).sin()) as f32
                })
                .collect(),
            bits: 16,
            float: false,
        }
    }

    #[test]
    fn offset_moves_an_impulse_and_keeps_the_length() {
        let mut a = Sound::silence(1000, 2, 100);
        a.samples[20] = 1.0; // frame 10, left
        let mut later = a.clone();
        later.shift_and_fit(30.0, 100);
        assert_eq!(later.frames(), 100);
        assert_eq!(later.samples[2 * 40], 1.0);
        let mut earlier = a.clone();
        earlier.shift_and_fit(-5.0, 80);
        assert_eq!(earlier.frames(), 80);
        assert_eq!(earlier.samples[2 * 5], 1.0);
        let mut gone = a;
        gone.shift_and_fit(-500.0, 10);
        assert!(gone.samples.iter().all(|&s| s == 0.0));
    }

    #[test]
    fn noise_lands_at_the_asked_snr_and_repeats_with_the_seed() {
        let clean = tone(16000, 1.0, 220.0);
        let p = clean.power();
        for kind in [NoiseKind::White, NoiseKind::Speech] {
            let mut a = clean.clone();
            a.add_noise(kind, 6.0, p, &clean, 7).unwrap();
            let np: f64 = a
                .samples
                .iter()
                .zip(&clean.samples)
                .map(|(x, y)| ((x - y) as f64).powi(2))
                .sum::<f64>()
                / a.samples.len() as f64;
            let snr = 10.0 * (p / np).log10();
            assert!((snr - 6.0).abs() < 0.01, "{kind:?}: {snr}");
            let mut b = clean.clone();
            b.add_noise(kind, 6.0, p, &clean, 7).unwrap();
            assert_eq!(a, b);
            let mut c = clean.clone();
            c.add_noise(kind, 6.0, p, &clean, 8).unwrap();
            assert_ne!(a, c);
        }
        let s = Sound::silence(16000, 1, 10);
        assert!(s
            .clone()
            .add_noise(NoiseKind::White, 0.0, s.power(), &s, 1)
            .is_err());
    }

    #[test]
    fn speech_shaped_noise_follows_the_spectrum() {
        // A low tone shapes the noise towards low frequencies: the noise's lag-1 correlation is
        // high, where white noise's is near 0.
        let clean = tone(16000, 1.0, 200.0);
        let mut a = Sound::silence(16000, 1, 16000);
        a.add_noise(NoiseKind::Speech, 0.0, clean.power(), &clean, 3)
            .unwrap();
        let x = a.mono();
        let r1: f64 =
            x.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / x.iter().map(|v| v * v).sum::<f64>();
        assert!(r1 > 0.8, "{r1}");
    }

    #[test]
    fn sixteen_bit_wavs_round_trip_exactly() {
        let dir = std::env::temp_dir().join(format!("th-audio-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.wav");
        let spec = hound::WavSpec {
            channels: 1,
            sample_rate: 8000,
            bits_per_sample: 16,
            sample_format: hound::SampleFormat::Int,
        };
        let mut w = hound::WavWriter::create(&p, spec).unwrap();
        for v in [-32768i16, -1, 0, 1, 12345, 32767] {
            w.write_sample(v).unwrap();
        }
        w.finalize().unwrap();
        let a = Sound::read_wav(&p).unwrap();
        let q = dir.join("b.wav");
        a.write_wav(&q).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), std::fs::read(&q).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
