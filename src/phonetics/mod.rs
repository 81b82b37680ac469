//! Phoneme scripts to articulatory trajectories, with no GPU: the readers of the timed phoneme
//! scripts people have (native RON, Praat TextGrid, MBROLA .pho, HTK/HTS .lab), the SAMPA/IPA
//! alphabets of French and English, each speaker's per-phoneme targets, the coarticulation model
//! that blends them (Cohen–Massaro with its flaws fixed) and the trajectory CSV and plot.
//!
//! ```no_run
//! use talkinghead::phonetics::{load_script, BuildOptions, CoarticulationModel, LoadOptions,
//!     ParamSource, TargetTable, Trajectory};
//! let script = load_script("bonjour.TextGrid".as_ref(), &LoadOptions::default())?;
//! let traj = Trajectory::new(&script, &TargetTable::default_speaker(),
//!     &CoarticulationModel::default(), &BuildOptions::default())?;
//! let jaw_at_half_a_second = traj.at(0.5)[0];
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod alphabet;
pub mod articulation;
pub mod coarticulation;
pub mod csv;
pub mod inventory;
pub mod lab;
pub mod pho;
pub mod plot;
pub mod ron_script;
pub mod script;
pub mod source;
pub mod targets;
pub mod textgrid;
pub mod trajectory;

pub use alphabet::Alphabet;
pub use coarticulation::{CoarticulationModel, ModelError};
pub use csv::{read_csv, write_csv, write_csv_file, CsvError, CsvTrajectory};
pub use script::{load_script, LoadOptions, Phone, PhonemeScript, ScriptError, ScriptFormat};
pub use source::{open, Source, SourceError, SpeakerModel};
pub use targets::{default_table, TargetError, TargetTable};
pub use trajectory::{frame_count, BuildError, BuildOptions, ParamSource, Trajectory};
