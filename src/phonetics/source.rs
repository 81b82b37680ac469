//! What `play`, `render` and `frame --at` need from the file they are given: a phoneme script
//! (any format `load_script` reads) turned into a trajectory with a speaker's targets and
//! coarticulation constants, or a trajectory CSV read back — both as a [`ParamSource`], with the
//! phones (for titles and labels) and the sound file when the script names one.

use std::path::{Path, PathBuf};

use crate::model::speaker::SpeakerFile;

use super::coarticulation::{CoarticulationModel, ModelError};
use super::csv::{read_csv, CsvError};
use super::script::{load_script, LoadOptions, Phone, ScriptError};
use super::targets::{TargetError, TargetTable};
use super::trajectory::{BuildError, BuildOptions, ParamSource, Trajectory};

/// Why a source cannot be opened.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error(transparent)]
    Script(#[from] ScriptError),
    #[error("{}: {source}", path.display())]
    Build {
        path: PathBuf,
        #[source]
        source: BuildError,
    },
    #[error(transparent)]
    Csv(#[from] CsvError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Target(#[from] TargetError),
}

/// The parameters over time, and what came with them.
pub struct Source {
    pub params: Box<dyn ParamSource + Send + Sync>,
    /// The script's phones as written (empty for a CSV).
    pub phones: Vec<Phone>,
    /// The sound named by the script (resolved), or the `.wav` beside the file.
    pub audio: Option<PathBuf>,
    /// One line per unknown symbol mapped by class under `lenient`.
    pub warnings: Vec<String>,
}

/// A speaker's targets (completed by class) and coarticulation constants (the defaults with
/// the speaker's overrides); the default table and constants without a speaker.
pub fn speaker_model(
    speaker: Option<&SpeakerFile>,
) -> Result<(TargetTable, CoarticulationModel), SourceError> {
    match speaker {
        None => Ok((
            TargetTable::default_speaker(),
            CoarticulationModel::default(),
        )),
        Some(s) => {
            let table = TargetTable::from_speaker(s);
            table.check()?;
            let model = CoarticulationModel::with_overrides(s.coarticulation.as_ref())?;
            Ok((table, model))
        }
    }
}

/// Opens a script or a trajectory CSV (by extension, `.csv`).
pub fn open(
    path: &Path,
    load: &LoadOptions,
    speaker: Option<&SpeakerFile>,
    lenient: bool,
) -> Result<Source, SourceError> {
    let is_csv = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    if is_csv {
        let csv = read_csv(path)?;
        let wav = path.with_extension("wav");
        return Ok(Source {
            params: Box::new(csv),
            phones: Vec::new(),
            audio: wav.is_file().then_some(wav),
            warnings: Vec::new(),
        });
    }
    let script = load_script(path, load)?;
    let (table, model) = speaker_model(speaker)?;
    let traj =
        Trajectory::new(&script, &table, &model, &BuildOptions { lenient }).map_err(|source| {
            SourceError::Build {
                path: path.to_path_buf(),
                source,
            }
        })?;
    let warnings = traj.warnings().to_vec();
    Ok(Source {
        params: Box::new(traj),
        phones: script.phones,
        audio: script.audio,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn script_and_its_csv_give_the_same_frames() {
        let dir = std::env::temp_dir().join(format!("th-source-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let script = dir.join("s.pho");
        std::fs::write(&script, "_ 100\nb 70\na 130\nm 60\ni 120\n_ 100\n").unwrap();
        let a = open(&script, &LoadOptions::default(), None, false).unwrap();
        assert_eq!(a.phones.len(), 6);
        let rows = a.params.sample(50.0);
        let csv = dir.join("s.csv");
        super::super::csv::write_csv_file(&rows, &csv).unwrap();
        let b = open(&csv, &LoadOptions::default(), None, false).unwrap();
        let back = b.params.sample(50.0);
        assert_eq!(rows.len(), back.len());
        for ((t, p), (u, q)) in rows.iter().zip(&back) {
            assert!((t - u).abs() < 1e-9);
            for i in 0..6 {
                assert!((p[i] - q[i]).abs() < 1e-6);
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
