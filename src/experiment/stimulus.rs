//! Rendering one stimulus: frame k at t = k/fps of the (gain-scaled) trajectory, drawn by a
//! [`FrameSource`], blurred and masked, into an mp4 or a directory of PNGs, with its sound shifted,
//! noised and fitted to exactly the frames' duration.

use std::path::{Path, PathBuf};

use super::audio::NoiseKind;
use super::conditions::{apply_mask, blur, foreground_bbox, foreground_mean, FaceLayout, Mask};
use super::stimuli::Modality;
use super::video::{write_png_frame, EncodeTimes, Mp4Writer};
use super::{ExperimentError, Fps, FrameSource, Gained, ParamSource, Still};
use crate::channels::{ChannelOptions, Channels, Envelope, Pose};
use crate::render::StageTimes;
use crate::sound::Sound;

/// The conditions under which a stimulus is made.
#[derive(Clone, Debug, PartialEq)]
pub struct Conditions {
    pub modality: Modality,
    pub articulation_gain: f64,
    pub mask: Mask,
    /// Gaussian σ in pixels; 0: none.
    pub blur: f64,
    /// Positive: the sound comes later than the face.
    pub av_offset_ms: f64,
    /// SNR in dB, noise kind, seed.
    pub noise: Option<(f64, NoiseKind, u64)>,
    /// The renderer's background, also the fill of masks.
    pub background: [u8; 3],
    /// Blinks, gaze and head motion (all off by default). The six parameters are the same with
    /// them on or off; an `audio-only` stimulus keeps its still face.
    pub channels: ChannelOptions,
}

impl Default for Conditions {
    fn default() -> Self {
        Conditions {
            modality: Modality::Av,
            articulation_gain: 1.0,
            mask: Mask::None,
            blur: 0.0,
            av_offset_ms: 0.0,
            noise: None,
            background: super::stimuli::DEFAULT_BACKGROUND,
            channels: ChannelOptions::OFF,
        }
    }
}

/// Where a stimulus goes.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// An H.264/AAC mp4.
    Mp4(PathBuf),
    /// A directory of `frame_00000.png` … and `audio.wav`.
    Dir(PathBuf),
}

impl Output {
    /// `.mp4` (any case) → a video; anything else → a directory.
    pub fn from_path(p: &Path) -> Output {
        match p.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("mp4") => Output::Mp4(p.to_path_buf()),
            _ => Output::Dir(p.to_path_buf()),
        }
    }
    pub fn path(&self) -> &Path {
        match self {
            Output::Mp4(p) | Output::Dir(p) => p,
        }
    }
}

/// What was made.
#[derive(Clone, Debug, PartialEq)]
pub struct Rendered {
    pub frames: u64,
    /// frames / fps, in seconds: the length of both streams.
    pub duration: f64,
    /// SHA-256 of every frame's RGBA bytes in order, as sent to the encoder (after the
    /// conditions): equal for equal stimuli whatever the encoder or the number of jobs.
    pub frames_sha256: String,
    /// Rate and channels of the sound put in, when there is one.
    pub audio: Option<(u32, u16)>,
    /// True when the stimulus has sound but neither the script nor the list gave one (silence).
    pub silent: bool,
    /// The files written (the mp4, or the PNGs and the WAV).
    pub files: Vec<PathBuf>,
    /// Where the time went.
    pub times: StimulusTimes,
}

/// Where the time of one stimulus went (seconds, summed over its frames).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StimulusTimes {
    /// The renderer's stages, when it keeps count (deform, draw, readback …).
    pub render: Option<StageTimes>,
    /// Blur, mask and the frame hash.
    pub conditions: f64,
    /// Handing the frames to the encoder's queue (or writing the PNGs).
    pub output: f64,
    /// The encoder, for an mp4.
    pub encode: Option<EncodeTimes>,
    /// From the first frame asked for to the file in place.
    pub total: f64,
}

/// The sample rate of the silence given to an `av` stimulus that has no sound of its own.
pub const SILENCE_RATE: u32 = 48_000;

/// Renders one stimulus. `sound` is the script's sound or the dubbed WAV; `progress` is called
/// with the number of frames done after each frame.
pub fn render_stimulus(
    source: &mut dyn FrameSource,
    track: &dyn ParamSource,
    sound: Option<Sound>,
    fps: Fps,
    cond: &Conditions,
    out: &Output,
    progress: &mut dyn FnMut(u64),
) -> Result<Rendered, ExperimentError> {
    let frames = fps.frame_count(track.duration());
    if frames == 0 {
        return Err(ExperimentError::Invalid(format!(
            "the script lasts {} s: no frame to render",
            track.duration()
        )));
    }
    let duration = fps.duration_of(frames);

    // The channels follow the speech as it was made (before any offset or noise).
    let drawn = cond.modality != Modality::AudioOnly;
    if drawn {
        source.check_channels(&cond.channels)?;
    }
    let channels = (cond.channels.any() && drawn).then(|| {
        let envelope = sound
            .as_ref()
            .map(|a| Envelope::from_samples(&a.samples, a.channels, a.rate));
        Channels::generate(
            &cond.channels,
            track.duration(),
            &track.lip_closures(),
            envelope.as_ref(),
        )
    });

    // The sound, fitted to the frames.
    let mut silent = false;
    let audio = match cond.modality {
        Modality::VideoOnly => None,
        m => {
            let mut a = match sound {
                Some(a) => a,
                None if m == Modality::AudioOnly => {
                    return Err(ExperimentError::Invalid(
                        "an audio-only stimulus needs a sound: the script has none and no `audio` is given".into(),
                    ))
                }
                None => {
                    silent = true;
                    Sound::silence(SILENCE_RATE, 1, 0)
                }
            };
            let reference = a.clone();
            let power = a.power();
            let n = fps.samples_for(frames, a.rate) as usize;
            a.shift_and_fit(cond.av_offset_ms, n);
            if let Some((snr, kind, seed)) = cond.noise {
                a.add_noise(kind, snr, power, &reference, seed)
                    .map_err(ExperimentError::Invalid)?;
            }
            Some(a)
        }
    };

    let gained = Gained {
        inner: track,
        gain: cond.articulation_gain,
    };
    let still = Still {
        duration: track.duration(),
    };
    let motion: &dyn ParamSource = if cond.modality == Modality::AudioOnly {
        &still
    } else {
        &gained
    };

    let layout = if cond.mask != Mask::None {
        // Placed once, on the neutral face, so the mask does not move with the articulators.
        let neutral = crate::params::NEUTRAL;
        let img = source.frame(&neutral)?;
        let bbox = foreground_bbox(&img, cond.background);
        let skin = foreground_mean(&img, cond.background);
        Some(match source.feature_points(&neutral) {
            Some(pts) if !pts.is_empty() => FaceLayout::from_points(bbox, skin, &pts),
            _ => FaceLayout::from_bbox(bbox, skin),
        })
    } else {
        None
    };

    let mut files = Vec::new();
    let mut writer = None;
    let mut tmp_wav = None;
    match out {
        Output::Mp4(p) => {
            if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| ExperimentError::io(dir, e))?;
            }
            if let Some(a) = &audio {
                let mut s = p.as_os_str().to_os_string();
                s.push(".audio.wav");
                let w = PathBuf::from(s);
                a.write_wav(&w)?;
                tmp_wav = Some(w);
            }
            let started = Mp4Writer::start(p, source.size(), fps, tmp_wav.as_deref());
            match started {
                Ok(w) => writer = Some(w),
                Err(e) => {
                    if let Some(w) = &tmp_wav {
                        let _ = std::fs::remove_file(w);
                    }
                    return Err(e);
                }
            }
        }
        Output::Dir(d) => {
            std::fs::create_dir_all(d).map_err(|e| ExperimentError::io(d, e))?;
            clear_frames(d)?;
            if let Some(a) = &audio {
                let w = d.join("audio.wav");
                a.write_wav(&w)?;
                files.push(w);
            }
        }
    }

    let started = std::time::Instant::now();
    let render_before = source.stage_times();
    let mut times = StimulusTimes::default();
    let result: Result<String, ExperimentError> = (|| {
        use sha2::{Digest, Sha256};
        let mut hash = Sha256::new();
        let mut k = 0;
        let mut params = (0..frames).map(|k| {
            let t = fps.time_of(k);
            let pose = channels.as_ref().map_or(Pose::REST, |c| c.at(t));
            (motion.at(t), pose)
        });
        // The renderer may keep a few frames in flight; the frames come back in order, and the
        // encoder takes them from a queue of its own, so drawing does not wait for ffmpeg.
        source.frames(&mut params, &mut |mut img| {
            let t0 = std::time::Instant::now();
            if cond.blur > 0.0 {
                blur(&mut img, cond.blur as f32);
            }
            if let Some(l) = &layout {
                apply_mask(&mut img, cond.mask, l, cond.background);
            }
            hash.update(img.as_raw());
            times.conditions += t0.elapsed().as_secs_f64();
            let t1 = std::time::Instant::now();
            match (&mut writer, out) {
                (Some(w), _) => w.write_image(img)?,
                (None, Output::Dir(d)) => files.push(write_png_frame(d, k, &img)?),
                (None, Output::Mp4(_)) => unreachable!("an mp4 output always has a writer"),
            }
            times.output += t1.elapsed().as_secs_f64();
            k += 1;
            progress(k);
            Ok(())
        })?;
        if let Some(w) = writer.take() {
            let (path, enc) = w.finish_timed()?;
            files.push(path);
            times.encode = Some(enc);
        }
        Ok(super::hex(&hash.finalize()))
    })();
    times.total = started.elapsed().as_secs_f64();
    times.render = match (render_before, source.stage_times()) {
        (Some(a), Some(b)) => Some(b.since(&a)),
        _ => None,
    };
    if let Some(w) = &tmp_wav {
        let _ = std::fs::remove_file(w);
    }
    let frames_sha256 = result?;
    Ok(Rendered {
        frames,
        duration,
        frames_sha256,
        audio: audio.as_ref().map(|a| (a.rate, a.channels)),
        silent,
        files,
        times,
    })
}

/// Removes the frames a previous, longer render left in a directory.
fn clear_frames(dir: &Path) -> Result<(), ExperimentError> {
    let rd = std::fs::read_dir(dir).map_err(|e| ExperimentError::io(dir, e))?;
    for e in rd.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with("frame_") && name.ends_with(".png") {
            std::fs::remove_file(e.path()).map_err(|err| ExperimentError::io(e.path(), err))?;
        }
    }
    Ok(())
}
