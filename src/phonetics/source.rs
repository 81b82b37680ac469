//! What `play`, `render` and `frame --at` need from the file they are given: a phoneme script
//! (any format `load_script` reads) turned into a trajectory with a speaker's targets and
//! coarticulation constants, or a trajectory CSV read back — both as a [`ParamSource`], with the
//! phones (for titles and labels) and the sound file when the script names one.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::model::clone::read_speaker_file;
use crate::model::mouth::ContactModel;
use crate::model::speaker::SpeakerFile;
use crate::model::{read_glb, CloneError, GlbError, MeshSet};

use super::coarticulation::{CoarticulationModel, ModelError};
use super::csv::{read_csv, CsvError};
use super::script::{load_script, LoadOptions, Phone, PhonemeScript, ScriptError};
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
    #[error(transparent)]
    Clone(#[from] CloneError),
    #[error(transparent)]
    Glb(#[from] GlbError),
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

/// What a speaker brings to a trajectory: its targets (completed from its own measured
/// phonemes), its coarticulation constants (the defaults with its overrides) and, for a clone
/// with a mesh, its contacts solved on its own geometry.
#[derive(Clone, Debug)]
pub struct SpeakerModel {
    pub table: TargetTable,
    pub model: CoarticulationModel,
    pub contacts: Option<Arc<ContactModel>>,
}

impl SpeakerModel {
    /// The hand-written table and default constants, with no geometry (so no contacts).
    pub fn default_table() -> SpeakerModel {
        SpeakerModel {
            table: TargetTable::default_speaker(),
            model: CoarticulationModel::default(),
            contacts: None,
        }
    }

    /// A speaker's table and constants from `speaker.ron` alone (no contacts).
    pub fn of_file(file: &SpeakerFile) -> Result<SpeakerModel, SourceError> {
        let table = TargetTable::from_speaker(file);
        table.check()?;
        let model = CoarticulationModel::with_overrides(file.coarticulation.as_ref())?;
        Ok(SpeakerModel {
            table,
            model,
            contacts: None,
        })
    }

    /// A clone's table, constants and contacts (from its `speaker.ron` and mesh).
    /// A clone whose mesh has no mouth to solve contacts on (no teeth, or not the generic
    /// head's feature points) gets no contacts, and a warning saying why.
    pub fn of_clone(file: &SpeakerFile, mesh: &MeshSet) -> Result<SpeakerModel, SourceError> {
        let mut m = SpeakerModel::of_file(file)?;
        match ContactModel::new(mesh, &file.feature_points) {
            Ok(c) => m.contacts = Some(Arc::new(c)),
            Err(e) => log::warn!(
                "speaker `{}`: no lip contacts ({e}); its phonemes play as their targets",
                file.name
            ),
        }
        Ok(m)
    }

    /// The clone in `dir` (its `speaker.ron` and `clone.glb`, not its textures).
    pub fn load(dir: &Path) -> Result<SpeakerModel, SourceError> {
        let file = read_speaker_file(&dir.join("speaker.ron"))?;
        let glb = dir.join("clone.glb");
        if !glb.is_file() {
            log::warn!(
                "{}: no clone.glb, so no lip contacts; the phonemes play as their targets",
                dir.display()
            );
            return SpeakerModel::of_file(&file);
        }
        let mesh = read_glb(&glb)?;
        SpeakerModel::of_clone(&file, &mesh)
    }

    /// The trajectory of `script` for this speaker.
    pub fn trajectory(
        &self,
        script: &PhonemeScript,
        lenient: bool,
    ) -> Result<Trajectory, BuildError> {
        let traj = Trajectory::new(script, &self.table, &self.model, &BuildOptions { lenient })?;
        Ok(match &self.contacts {
            Some(c) => traj.with_contacts(c.clone()),
            None => traj,
        })
    }
}

/// Opens a script or a trajectory CSV (by extension, `.csv`); a script is timed with `speaker`
/// (the hand table without one).
pub fn open(
    path: &Path,
    load: &LoadOptions,
    speaker: Option<&SpeakerModel>,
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
    let fallback;
    let speaker = match speaker {
        Some(s) => s,
        None => {
            fallback = SpeakerModel::default_table();
            &fallback
        }
    };
    let traj = speaker
        .trajectory(&script, lenient)
        .map_err(|source| SourceError::Build {
            path: path.to_path_buf(),
            source,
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
