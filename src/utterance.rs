//! One utterance, from what is said to what is drawn: the one path that the window (`play`,
//! `say`), `render`, `experiment` and a library user all take.
//!
//! 1. A speaker: [`load_speaker`] (the clone, for drawing) or [`speaker_dir`] (the directory,
//!    when only its articulation is needed).
//! 2. What is said: [`Utterance::load`] reads a phoneme script (any format the phonetics module
//!    reads: RON, TextGrid, .pho, .lab) and builds its trajectory with the speaker's targets,
//!    coarticulation model and lip contacts, or reads a trajectory CSV as it is;
//!    [`Utterance::from_script`] takes a script already in memory (`say`'s, from espeak-ng).
//! 3. The non-articulatory channels: [`Utterance::channels`] draws blinks, gaze and head motion
//!    from a seed, with no blink on a bilabial closure's centre and the head following the
//!    sound's envelope ([`crate::channels`]); [`face_units`] gives the speaker's eyelid and eye
//!    Face Units that the renderer adds to the six parameters.
//! 4. Frames: [`Animation::at`] gives the six parameters and the channels' pose at a time,
//!    which the window draws as it plays and `render::FrameRenderer::frame_posed` draws offscreen.
//!
//! The six parameters come from the trajectory alone: the channels never change them.

use std::path::{Path, PathBuf};

use crate::channels::{ChannelOptions, Channels, Envelope, Pose};
use crate::interop::arkit;
use crate::model::{assets_dir, resolve_speaker, CloneError, SpeakerClone};
use crate::params::Params;
use crate::phonetics::{
    load_script, read_csv, CsvError, LoadOptions, ParamSource, PhonemeScript, ScriptError,
    SourceError, SpeakerModel,
};
use crate::player::track::{phones_of_labels, TimedPhone};
use crate::render::FaceUnits;

/// Why an utterance or its speaker cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum UtteranceError {
    #[error(transparent)]
    Clone(#[from] CloneError),
    #[error("speaker directory {} does not exist", .0.display())]
    NoSpeaker(PathBuf),
    #[error("speaker {}: {source}", dir.display())]
    Speaker {
        dir: PathBuf,
        #[source]
        source: Box<SourceError>,
    },
    #[error(transparent)]
    Script(#[from] ScriptError),
    #[error(transparent)]
    Csv(#[from] CsvError),
    #[error("{}: {source}", path.display())]
    Trajectory {
        path: PathBuf,
        #[source]
        source: crate::phonetics::BuildError,
    },
    #[error("speaker {}: no Face Units for blinks and gaze ({why})", dir.display())]
    Units { dir: PathBuf, why: String },
}

/// The clone `arg` names (a directory or a bundled name; none: the default speaker).
pub fn load_speaker(arg: Option<&str>) -> Result<SpeakerClone, UtteranceError> {
    let dir = resolve_speaker(arg)?;
    Ok(SpeakerClone::load(&dir)?)
}

/// The directory of the speaker `arg` names, which must exist.
pub fn speaker_dir(arg: Option<&str>) -> Result<PathBuf, UtteranceError> {
    let dir = resolve_speaker(arg)?;
    if !dir.is_dir() {
        return Err(UtteranceError::NoSpeaker(dir));
    }
    Ok(dir)
}

/// The speaker an utterance is articulated by: a loaded clone, or a directory whose
/// `speaker.ron` and `clone.glb` are read when a script needs them.
#[derive(Clone, Copy)]
pub enum Speaker<'a> {
    Clone(&'a SpeakerClone),
    Dir(&'a Path),
}

impl Speaker<'_> {
    /// Its targets, coarticulation model and lip contacts.
    pub fn model(&self) -> Result<SpeakerModel, UtteranceError> {
        match self {
            Speaker::Clone(c) => {
                SpeakerModel::of_clone(&c.file, &c.mesh).map_err(|source| UtteranceError::Speaker {
                    dir: c.dir.clone(),
                    source: Box::new(source),
                })
            }
            Speaker::Dir(d) => SpeakerModel::load(d).map_err(|source| UtteranceError::Speaker {
                dir: d.to_path_buf(),
                source: Box::new(source),
            }),
        }
    }
}

/// What is said, as parameters over time.
pub struct Utterance {
    /// The six articulatory parameters over time.
    pub track: Box<dyn ParamSource + Send + Sync>,
    /// The phones the trajectory was built from (by the SAMPA symbol whose target it used);
    /// empty for a CSV.
    pub phones: Vec<TimedPhone>,
    /// The sound the script names (resolved); none for a CSV.
    pub audio: Option<PathBuf>,
    /// One line per unknown symbol mapped by class under `lenient`, for the caller to show.
    pub warnings: Vec<String>,
}

impl Utterance {
    /// A trajectory CSV (`.csv`, read as it is) or a phoneme script (.ron, .TextGrid, .pho,
    /// .lab), whose trajectory is built with the speaker's targets and coarticulation model.
    /// Under `lenient`, a phoneme the speaker has no target for takes one of its class.
    pub fn load(path: &Path, speaker: Speaker, lenient: bool) -> Result<Utterance, UtteranceError> {
        let is_csv = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
        if is_csv {
            return Ok(Utterance {
                track: Box::new(read_csv(path)?),
                phones: Vec::new(),
                audio: None,
                warnings: Vec::new(),
            });
        }
        let script = load_script(path, &LoadOptions::default())?;
        let model = speaker.model()?;
        Utterance::build(&script, &model, lenient).map_err(|source| UtteranceError::Trajectory {
            path: path.to_path_buf(),
            source,
        })
    }

    /// The trajectory of a script in memory, with the speaker's targets and coarticulation model.
    pub fn from_script(
        script: &PhonemeScript,
        speaker: Speaker,
        lenient: bool,
    ) -> Result<Utterance, UtteranceError> {
        let model = speaker.model()?;
        Utterance::build(script, &model, lenient).map_err(|source| UtteranceError::Trajectory {
            path: PathBuf::from("the script"),
            source,
        })
    }

    fn build(
        script: &PhonemeScript,
        model: &SpeakerModel,
        lenient: bool,
    ) -> Result<Utterance, crate::phonetics::BuildError> {
        let traj = model.trajectory(script, lenient)?;
        Ok(Utterance {
            phones: phones_of_labels(traj.labels()),
            warnings: traj.warnings().to_vec(),
            track: Box::new(traj),
            audio: script.audio.clone(),
        })
    }

    /// The end of the trajectory, seconds.
    pub fn duration(&self) -> f64 {
        self.track.duration()
    }

    /// The cores of the bilabial closures, seconds (none for a CSV).
    pub fn lip_closures(&self) -> Vec<(f64, f64)> {
        self.track.lip_closures()
    }

    /// The channels `options` ask for over this utterance (and a little past its end), the head
    /// following `envelope` when there is sound.
    pub fn channels(&self, options: &ChannelOptions, envelope: Option<&Envelope>) -> Channels {
        Channels::generate(options, self.duration(), &self.lip_closures(), envelope)
    }

    /// The utterance with the channels `options` ask for: what is drawn at each time.
    pub fn animate(self, options: &ChannelOptions, envelope: Option<&Envelope>) -> Animation {
        let channels = options.any().then(|| self.channels(options, envelope));
        Animation {
            utterance: self,
            channels,
        }
    }
}

/// An utterance and its channels: the six parameters and the pose at each time.
pub struct Animation {
    pub utterance: Utterance,
    /// None: every channel off.
    pub channels: Option<Channels>,
}

impl Animation {
    /// The six parameters (the trajectory's, untouched) and the channels' pose at `t`.
    pub fn at(&self, t: f64) -> (Params, Pose) {
        let pose = self.channels.as_ref().map_or(Pose::REST, |c| c.at(t));
        (self.utterance.track.at(t), pose)
    }

    /// The end of the trajectory, seconds.
    pub fn duration(&self) -> f64 {
        self.utterance.duration()
    }
}

/// The speaker's eyelid and eye Face Units for the channels, from the `arkit.glb` beside its
/// `clone.glb` (which `fit` and `rig` write).
pub fn face_units(clone: &SpeakerClone) -> Result<FaceUnits, UtteranceError> {
    let fail = |why: String| UtteranceError::Units {
        dir: clone.dir.clone(),
        why,
    };
    if !clone.dir.join(arkit::FILE).is_file() {
        return Err(fail(format!(
            "it has no {} beside clone.glb; `talkinghead rig` and `fit` write one",
            arkit::FILE
        )));
    }
    let rig = arkit::load(clone, &assets_dir().join("generic")).map_err(|e| fail(e.to_string()))?;
    FaceUnits::from_rig(&rig.mesh, &clone.mesh).map_err(fail)
}

/// The Face Units when `options` need them (blinks or gaze on), checked: gaze needs a rig that
/// turns the eyeballs.
pub fn face_units_for(
    clone: &SpeakerClone,
    options: &ChannelOptions,
) -> Result<Option<FaceUnits>, UtteranceError> {
    if !options.needs_units() {
        return Ok(None);
    }
    let units = face_units(clone)?;
    if options.gaze && !units.has_gaze() {
        return Err(UtteranceError::Units {
            dir: clone.dir.clone(),
            why: "its rig has no eyeLook units on an `eyes` part".into(),
        });
    }
    Ok(Some(units))
}
