//! Offscreen rendering for perception experiments: a phoneme script or trajectory becomes a video
//! with sound (or numbered PNGs and a WAV), under controlled conditions (dubbing, audio–visual
//! offset, articulation gain, masks, blur, noise), reproducibly, for one stimulus or a whole list;
//! each file's A/V offset measured from what it decodes to; the list split by Latin square; and
//! the finished list exported as a PsychoPy or jsPsych experiment.
//!
//! The pieces that draw and that move the face are reached through two small traits, so the batch
//! logic here is tested with fakes and the GPU renderer and the phonetics plug in from outside:
//! [`FrameSource`] gives an image for a set of parameters, [`ParamSource`] parameters at a time.

pub mod audio;
pub mod backend;
pub mod batch;
pub mod conditions;
/// The CSV of lists and manifests is the crate's one CSV.
pub use crate::csv;
pub mod export;
pub mod guard;
pub mod latin;
pub mod manifest;
pub mod merge;
pub mod stimuli;
pub mod stimulus;
pub mod sync;
pub mod timing;
pub mod video;

use std::path::PathBuf;

use image::RgbaImage;

use crate::channels::{ChannelOptions, Pose};
use crate::params::Params;

pub use crate::sound::Sound;
pub use audio::NoiseKind;
pub use conditions::{FaceLayout, Mask, Rect};
pub use timing::Fps;

/// Something that draws the face for a set of parameters, at a fixed size and view.
pub trait FrameSource {
    /// The image size, in pixels.
    fn size(&self) -> (u32, u32);
    /// The face at `params`.
    fn frame(&mut self, params: &Params) -> Result<RgbaImage, ExperimentError>;
    /// Projected MPEG-4 feature points (FDP name → pixel position, origin top-left) for `params`,
    /// when the renderer knows them; masks are then placed on the face's own landmarks.
    fn feature_points(&mut self, _params: &Params) -> Option<Vec<(String, [f32; 2])>> {
        None
    }
    /// Whether the renderer can draw the channels `options` ask for (before any frame is made).
    fn check_channels(&self, options: &ChannelOptions) -> Result<(), ExperimentError> {
        if options.any() {
            Err(ExperimentError::Invalid(
                "this renderer draws no blinks, gaze or head motion".into(),
            ))
        } else {
            Ok(())
        }
    }
    /// The face at `params` with the non-articulatory channels' `pose` (blinks, gaze, head
    /// motion). A renderer that cannot draw them takes only a pose at rest.
    fn frame_posed(&mut self, params: &Params, pose: &Pose) -> Result<RgbaImage, ExperimentError> {
        if pose.is_rest() {
            self.frame(params)
        } else {
            Err(ExperimentError::Invalid(
                "this renderer draws no blinks, gaze or head motion".into(),
            ))
        }
    }
    /// The faces for `frames` (parameters and pose), in order, each handed to `sink` as soon as
    /// it is ready. A renderer that can draw one frame while it reads back the previous ones
    /// overrides this; the frames are the same as [`FrameSource::frame_posed`] gives.
    fn frames(
        &mut self,
        frames: &mut dyn Iterator<Item = (Params, Pose)>,
        sink: &mut dyn FnMut(RgbaImage) -> Result<(), ExperimentError>,
    ) -> Result<(), ExperimentError> {
        for (p, pose) in frames {
            sink(self.frame_posed(&p, &pose)?)?;
        }
        Ok(())
    }
    /// Where the renderer's time has gone so far, when it keeps count.
    fn stage_times(&self) -> Option<crate::render::StageTimes> {
        None
    }
}

/// Something that gives the six parameters at a time: a trajectory built from a script, or one
/// read from a CSV (the phonetics module's trait).
pub use crate::phonetics::ParamSource;

/// A track scaled around rest (a = 0): `articulation_gain` < 1 hypo-, > 1 hyper-articulation.
pub struct Gained<'a> {
    pub inner: &'a dyn ParamSource,
    pub gain: f64,
}

impl ParamSource for Gained<'_> {
    fn at(&self, t: f64) -> Params {
        self.inner.at(t).map(|v| v * self.gain)
    }
    fn duration(&self) -> f64 {
        self.inner.duration()
    }
    fn lip_closures(&self) -> Vec<(f64, f64)> {
        self.inner.lip_closures()
    }
}

/// The still neutral face for `duration` seconds (the `audio-only` modality).
pub struct Still {
    pub duration: f64,
}

impl ParamSource for Still {
    fn at(&self, _t: f64) -> Params {
        crate::params::NEUTRAL
    }
    fn duration(&self) -> f64 {
        self.duration
    }
}

/// What can go wrong while making stimuli.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Sound(#[from] crate::sound::SoundError),
    #[error("{path}: cannot write the PNG: {source}")]
    Png {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("cannot run `{program}` (is it installed? `scripts/setup` installs ffmpeg): {source}")]
    Spawn {
        program: String,
        #[source]
        source: std::io::Error,
    },
    #[error("`{program}` failed on {path}: {stderr}")]
    Tool {
        program: String,
        path: PathBuf,
        stderr: String,
    },
    #[error("{path}, line {line}: {reason}")]
    Csv {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{0}")]
    Invalid(String),
    #[error("rendering failed: {0}")]
    Render(String),
    #[error("{path}: {reason}")]
    Manifest { path: PathBuf, reason: String },
}

impl ExperimentError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ExperimentError::Io {
            path: path.into(),
            source,
        }
    }
}

/// Hex SHA-256 of some bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    hex(&Sha256::digest(bytes))
}

/// Hex SHA-256 of a file's contents.
pub fn sha256_file(path: &std::path::Path) -> Result<String, ExperimentError> {
    use sha2::{Digest, Sha256};
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| ExperimentError::io(path, e))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf).map_err(|e| ExperimentError::io(path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex(&h.finalize()))
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        let _ = write!(s, "{b:02x}");
    }
    s
}

/// The tool's version, recorded in every manifest.
pub const TOOL_VERSION: &str = concat!("talkinghead ", env!("CARGO_PKG_VERSION"));
