//! Sound for the player: WAV loading (hound), conversion to the output device's rate and channel
//! count, and playback through cpal feeding the audio clock.
//!
//! cpal 0.18 tells the sample format only at run time, so the stream is built for whichever format
//! the device's default configuration has; the samples stay `f32` until the callback converts them.

use std::path::Path;
use std::sync::Arc;

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use cpal::{FromSample, SizedSample};

use super::clock::{AudioClock, Feeder, StreamShared, SystemWall, WallClock};
use crate::sound::Sound;

/// What can go wrong loading or playing sound.
#[derive(Debug, thiserror::Error)]
pub enum AudioError {
    #[error(transparent)]
    Sound(#[from] crate::sound::SoundError),
    #[error("there is no sound output device")]
    NoDevice,
    #[error("the sound device has no usable output configuration: {0}")]
    Config(String),
    #[error("cannot open a sound stream ({format} at {rate} Hz, {channels} channels): {message}")]
    Stream {
        format: String,
        rate: u32,
        channels: u16,
        message: String,
    },
}

/// Reads a WAV file (integer PCM of 8 to 32 bits, or 32-bit float) for playing.
pub fn load_wav(path: &Path) -> Result<Sound, AudioError> {
    Ok(Sound::read_wav(path)?)
}

/// Converts to `rate` and `channels`: linear interpolation in time (enough for speech, whose
/// energy is far below the Nyquist frequency of any device rate), and channels mapped as mono →
/// every channel, many → mono by averaging, otherwise channel `c` from source channel `c mod n`.
pub fn convert(pcm: &Sound, rate: u32, channels: u16) -> Vec<f32> {
    let src_ch = pcm.channels.max(1) as usize;
    let dst_ch = channels.max(1) as usize;
    let n_in = pcm.frames();
    if n_in == 0 || rate == 0 {
        return Vec::new();
    }
    let n_out = ((n_in as u128 * rate as u128) / pcm.rate.max(1) as u128) as usize;
    let step = pcm.rate as f64 / rate as f64;
    let mut out = Vec::with_capacity(n_out * dst_ch);
    let at = |frame: usize, c: usize| pcm.samples[frame.min(n_in - 1) * src_ch + c];
    let source = |frame: usize, c: usize| -> f32 {
        if src_ch == dst_ch || src_ch == 1 {
            at(frame, if src_ch == 1 { 0 } else { c })
        } else if dst_ch == 1 {
            (0..src_ch).map(|k| at(frame, k)).sum::<f32>() / src_ch as f32
        } else {
            at(frame, c % src_ch)
        }
    };
    for k in 0..n_out {
        let x = k as f64 * step;
        let i = x.floor() as usize;
        let frac = (x - i as f64) as f32;
        for c in 0..dst_ch {
            let a = source(i, c);
            let b = source(i + 1, c);
            out.push(a + (b - a) * frac);
        }
    }
    out
}

/// A sound stream playing on the default output device; dropping it stops the sound.
pub struct AudioOutput {
    _stream: cpal::Stream,
    pub shared: Arc<StreamShared>,
    /// The device and its configuration, in words.
    pub device: String,
}

/// Opens the default output device and plays `pcm`, followed by silence up to `duration` seconds
/// (the animation may outlast the sound). Returns the stream and the clock it drives.
pub fn play(pcm: &Sound, duration: f64) -> Result<(AudioOutput, AudioClock), AudioError> {
    let host = cpal::default_host();
    let device = host.default_output_device().ok_or(AudioError::NoDevice)?;
    let supported = device
        .default_output_config()
        .map_err(|e| AudioError::Config(e.to_string()))?;
    let format = supported.sample_format();
    let mut config = supported.config();
    config.buffer_size = buffer_size(supported.buffer_size(), config.sample_rate);
    let name = device
        .description()
        .map(|d| d.to_string())
        .unwrap_or_else(|_| "default device".to_string());
    let samples: Arc<[f32]> = convert(pcm, config.sample_rate, config.channels).into();
    let frames = samples.len() as u64 / config.channels.max(1) as u64;
    let total = frames.max((duration.max(0.0) * config.sample_rate as f64).ceil() as u64);
    let shared = StreamShared::new(config.sample_rate, total);
    let wall: Arc<dyn WallClock> = Arc::new(SystemWall::new());
    let feeder = Feeder::new(shared.clone(), samples, config.channels as usize);
    let errors = shared.clone();
    let stream = match format {
        cpal::SampleFormat::F32 => build::<f32>(&device, &config, feeder, wall.clone(), errors),
        cpal::SampleFormat::I16 => build::<i16>(&device, &config, feeder, wall.clone(), errors),
        cpal::SampleFormat::U16 => build::<u16>(&device, &config, feeder, wall.clone(), errors),
        cpal::SampleFormat::I32 => build::<i32>(&device, &config, feeder, wall.clone(), errors),
        cpal::SampleFormat::I8 => build::<i8>(&device, &config, feeder, wall.clone(), errors),
        cpal::SampleFormat::U8 => build::<u8>(&device, &config, feeder, wall.clone(), errors),
        cpal::SampleFormat::F64 => build::<f64>(&device, &config, feeder, wall.clone(), errors),
        cpal::SampleFormat::I24 => {
            build::<cpal::I24>(&device, &config, feeder, wall.clone(), errors)
        }
        other => Err(format!("sample format {other} is not handled")),
    }
    .map_err(|message| AudioError::Stream {
        format: format.to_string(),
        rate: config.sample_rate,
        channels: config.channels,
        message,
    })?;
    stream.play().map_err(|e| AudioError::Stream {
        format: format.to_string(),
        rate: config.sample_rate,
        channels: config.channels,
        message: e.to_string(),
    })?;
    let device = format!(
        "{name}, {} Hz, {} channels, {format}",
        config.sample_rate, config.channels
    );
    let clock = AudioClock::new(
        shared.clone(),
        wall,
        format!("clock: audio ({device}), frames played corrected by the output latency"),
    );
    Ok((
        AudioOutput {
            _stream: stream,
            shared,
            device,
        },
        clock,
    ))
}

/// Frames per callback: about 10 ms, within what the device supports. Left to the device, some
/// (ALSA's null output, which CI and headless renders play into) call back for every single
/// frame, a million times a second, which takes a whole core from the renderer.
fn buffer_size(supported: &cpal::SupportedBufferSize, rate: u32) -> cpal::BufferSize {
    match *supported {
        cpal::SupportedBufferSize::Range { min, max } if min <= max => {
            cpal::BufferSize::Fixed((rate / 100).clamp(min.max(1), max.max(1)))
        }
        _ => cpal::BufferSize::Default,
    }
}

fn build<T>(
    device: &cpal::Device,
    config: &cpal::StreamConfig,
    mut feeder: Feeder,
    wall: Arc<dyn WallClock>,
    shared: Arc<StreamShared>,
) -> Result<cpal::Stream, String>
where
    T: SizedSample + FromSample<f32> + Send + 'static,
{
    device
        .build_output_stream::<T, _, _>(
            *config,
            move |data: &mut [T], info: &cpal::OutputCallbackInfo| {
                let ts = info.timestamp();
                let latency = ts.playback.duration_since(ts.callback).as_nanos() as u64;
                feeder.fill(data, wall.now_ns(), latency, T::from_sample);
                if let Some(wait) = feeder.hold(wall.now_ns()) {
                    std::thread::sleep(wait);
                }
            },
            move |e| stream_error(&shared, &e),
            None,
        )
        .map_err(|e| e.to_string())
}

/// What the host reports beside the sound: underruns are counted (the window's report gives
/// them), anything else is logged.
fn stream_error(shared: &StreamShared, e: &cpal::Error) {
    if e.kind() == cpal::ErrorKind::Xrun {
        shared
            .underruns
            .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        log::debug!("sound stream: {e}");
    } else {
        log::warn!("sound stream: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn underruns_are_counted_and_other_errors_are_not() {
        let shared = StreamShared::new(48000, 48000);
        stream_error(&shared, &cpal::Error::new(cpal::ErrorKind::Xrun));
        stream_error(&shared, &cpal::Error::new(cpal::ErrorKind::Xrun));
        stream_error(&shared, &cpal::Error::new(cpal::ErrorKind::DeviceBusy));
        let n = shared.underruns.load(std::sync::atomic::Ordering::SeqCst);
        assert_eq!(n, 2);
    }

    #[test]
    fn wav_round_trip_keeps_rate_channels_and_samples() {
        let dir = std::env::temp_dir().join(format!("th-audio-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.wav");
        let pcm = Sound {
            rate: 22050,
            channels: 2,
            samples: (0..200).map(|k| ((k as f32) * 0.01).sin() * 0.5).collect(),
            bits: 16,
            float: false,
        };
        pcm.write_wav(&path).unwrap();
        let back = load_wav(&path).unwrap();
        assert_eq!((back.rate, back.channels, back.frames()), (22050, 2, 100));
        for (a, b) in pcm.samples.iter().zip(&back.samples) {
            assert!((a - b).abs() < 1.0 / 16000.0, "{a} vs {b}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn callbacks_ask_for_about_ten_milliseconds() {
        use cpal::{BufferSize, SupportedBufferSize};
        let range = |min, max| SupportedBufferSize::Range { min, max };
        assert_eq!(
            buffer_size(&range(1, 1 << 20), 48_000),
            BufferSize::Fixed(480)
        );
        assert_eq!(
            buffer_size(&range(1024, 4096), 48_000),
            BufferSize::Fixed(1024)
        );
        assert_eq!(buffer_size(&range(16, 256), 44_100), BufferSize::Fixed(256));
        assert_eq!(
            buffer_size(&SupportedBufferSize::Unknown, 48_000),
            BufferSize::Default
        );
    }

    #[test]
    fn missing_wav_names_the_file() {
        let e = load_wav(Path::new("/nonexistent/x.wav")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/x.wav"), "{e}");
    }

    #[test]
    fn convert_keeps_duration_and_pitch() {
        // 440 Hz at 22050 Hz mono → 48000 Hz stereo: same length, same zero-crossing rate.
        let rate_in = 22050;
        let pcm = Sound {
            rate: rate_in,
            channels: 1,
            samples: (0..rate_in)
                .map(|k| (2.0 * std::f32::consts::PI * 440.0 * k as f32 / rate_in as f32).sin())
                .collect(),
            bits: 16,
            float: false,
        };
        let out = convert(&pcm, 48000, 2);
        assert_eq!(out.len(), 48000 * 2);
        let left: Vec<f32> = out.iter().step_by(2).copied().collect();
        let right: Vec<f32> = out.iter().skip(1).step_by(2).copied().collect();
        assert_eq!(left, right);
        let crossings = left
            .windows(2)
            .filter(|w| w[0] < 0.0 && w[1] >= 0.0)
            .count();
        assert!((crossings as i64 - 440).abs() <= 1, "{crossings} crossings");
        // Stereo → mono averages.
        let st = Sound {
            rate: 100,
            channels: 2,
            samples: vec![1.0, 0.0, 1.0, 0.0],
            bits: 16,
            float: false,
        };
        assert_eq!(convert(&st, 100, 1), vec![0.5, 0.5]);
    }

    /// Opens the default output device (ALSA's null device under scripts/env.sh, which has no
    /// clock) and checks that callbacks come and frames are counted.
    #[test]
    fn null_device_smoke() {
        // Under CI a missing device configuration fails; outside CI the test says it skipped.
        // (Unit tests cannot reach the integration tests' shared helper, tests/common.)
        if std::env::var_os("ALSA_CONFIG_PATH").is_none() {
            let what = "ALSA_CONFIG_PATH is not set (source scripts/env.sh for the null device)";
            assert!(std::env::var_os("CI").is_none(), "{what} (CI is set)");
            println!("skipped: {what}");
            return;
        }
        let pcm = Sound {
            rate: 22050,
            channels: 1,
            samples: vec![0.0; 22050],
            bits: 16,
            float: false,
        };
        let (out, clock) = play(&pcm, 1.0).expect("the null device opens");
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while out
            .shared
            .callbacks
            .load(std::sync::atomic::Ordering::SeqCst)
            < 3
        {
            assert!(
                std::time::Instant::now() < deadline,
                "no callbacks from {}",
                out.device
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let frames = out
            .shared
            .frames_played
            .load(std::sync::atomic::Ordering::SeqCst);
        assert!(frames > 0);
        use super::super::clock::Clock;
        let t = clock.now();
        assert!((0.0..=1.0).contains(&t), "{t}");
        eprintln!(
            "null device: {} — {frames} frames in 3+ callbacks",
            out.device
        );
    }
}
