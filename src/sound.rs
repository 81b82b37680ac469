//! Sound in memory and WAV files: the crate's one sound buffer, which the window plays, espeak-ng
//! fills, and the experiments shift, noise and encode. Samples are interleaved `f32` in −1..1 and
//! keep the format they were read in, so that an untouched 16-bit WAV is written back bit for bit.

use std::path::{Path, PathBuf};

/// A WAV file that cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum SoundError {
    #[error("{path}: cannot read or write the WAV file: {source}")]
    Wav {
        path: PathBuf,
        #[source]
        source: hound::Error,
    },
    #[error("{path}: {reason}")]
    Bad { path: PathBuf, reason: String },
}

/// Interleaved samples in [-1, 1] with the format they came in, so that an untouched 16-bit WAV
/// goes out bit for bit.
#[derive(Clone, Debug, PartialEq)]
pub struct Sound {
    pub rate: u32,
    pub channels: u16,
    /// Interleaved, `channels` values per sample frame.
    pub samples: Vec<f32>,
    /// Bits per sample and integer/float, as read (new audio: 16-bit integer).
    pub bits: u16,
    pub float: bool,
}

impl Sound {
    /// Mono 16-bit samples (as espeak-ng gives them) at `rate`.
    pub fn from_i16_mono(rate: u32, samples: &[i16]) -> Sound {
        Sound {
            rate,
            channels: 1,
            samples: samples.iter().map(|&s| s as f32 / 32768.0).collect(),
            bits: 16,
            float: false,
        }
    }

    /// Silence of `frames` sample frames.
    pub fn silence(rate: u32, channels: u16, frames: usize) -> Sound {
        Sound {
            rate,
            channels,
            samples: vec![0.0; frames * channels as usize],
            bits: 16,
            float: false,
        }
    }

    /// Number of sample frames (samples per channel).
    pub fn frames(&self) -> usize {
        self.samples.len() / self.channels.max(1) as usize
    }

    pub fn duration(&self) -> f64 {
        self.frames() as f64 / self.rate as f64
    }

    /// Reads a PCM (8–32-bit integer) or 32-bit float WAV.
    pub fn read_wav(path: &Path) -> Result<Sound, SoundError> {
        let wav_err = |source| SoundError::Wav {
            path: path.to_path_buf(),
            source,
        };
        let mut r = hound::WavReader::open(path).map_err(wav_err)?;
        let spec = r.spec();
        if spec.channels == 0 || spec.sample_rate == 0 {
            return Err(SoundError::Bad {
                path: path.to_path_buf(),
                reason: "the header says 0 channels or 0 Hz".into(),
            });
        }
        let samples: Vec<f32> = match spec.sample_format {
            hound::SampleFormat::Float => r
                .samples::<f32>()
                .collect::<Result<_, _>>()
                .map_err(wav_err)?,
            hound::SampleFormat::Int => {
                let scale = 1.0 / (1u64 << (spec.bits_per_sample - 1)) as f64;
                r.samples::<i32>()
                    .map(|s| s.map(|v| (v as f64 * scale) as f32))
                    .collect::<Result<_, _>>()
                    .map_err(wav_err)?
            }
        };
        Ok(Sound {
            rate: spec.sample_rate,
            channels: spec.channels,
            samples,
            bits: spec.bits_per_sample,
            float: spec.sample_format == hound::SampleFormat::Float,
        })
    }

    /// Writes in the format the audio was read in (integers clipped to their range).
    pub fn write_wav(&self, path: &Path) -> Result<(), SoundError> {
        let wav_err = |source| SoundError::Wav {
            path: path.to_path_buf(),
            source,
        };
        let spec = hound::WavSpec {
            channels: self.channels,
            sample_rate: self.rate,
            bits_per_sample: if self.float { 32 } else { self.bits },
            sample_format: if self.float {
                hound::SampleFormat::Float
            } else {
                hound::SampleFormat::Int
            },
        };
        let mut w = hound::WavWriter::create(path, spec).map_err(wav_err)?;
        if self.float {
            for &s in &self.samples {
                w.write_sample(s).map_err(wav_err)?;
            }
        } else {
            let full = (1u64 << (self.bits - 1)) as f64;
            for &s in &self.samples {
                let v = (s as f64 * full).round().clamp(-full, full - 1.0) as i32;
                w.write_sample(v).map_err(wav_err)?;
            }
        }
        w.finalize().map_err(wav_err)
    }
}
