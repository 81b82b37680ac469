//! `manifest.json` and `manifest.csv`: what an experiment directory holds, with every parameter of
//! every stimulus, the tool version, the encoder settings, and the SHA-256 of its inputs, its
//! output file, its frames and its decoded frames and samples — enough to reproduce the stimuli
//! and to check them. The JSON is the reference (it also lists the rows that failed and which rows
//! of which list this directory was given); the CSV has one line per stimulus for spreadsheets.
//! While a run goes, each finished stimulus is appended to a journal beside them, so that a run
//! that is killed loses nothing it finished.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{csv, ExperimentError};

/// One stimulus made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// 1-based data row of the list, and the CSV line it was on.
    pub row: usize,
    pub line: usize,
    pub id: String,
    /// The output file, relative to the experiment directory.
    pub output: String,
    /// The script, relative to the list's folder.
    pub script: String,
    pub script_sha256: String,
    /// The sound used: `list` (the `audio` column: dubbing), `script` (the script's own), `none`.
    pub audio_source: String,
    pub audio: String,
    pub audio_sha256: String,
    /// The speaker directory and a hash over its files.
    pub speaker: String,
    pub speaker_sha256: String,
    pub view: String,
    pub size: String,
    pub fps: String,
    pub av_offset_ms: String,
    pub modality: String,
    pub articulation_gain: String,
    pub mask: String,
    pub blur: String,
    pub audio_snr_db: String,
    pub noise: String,
    pub noise_seed: String,
    pub background: String,
    /// The non-articulatory channels: `on` or `off` each, and the seed they were drawn from
    /// (empty in manifests written before they existed, which had them off).
    #[serde(default)]
    pub blink: String,
    #[serde(default)]
    pub gaze: String,
    #[serde(default)]
    pub head_motion: String,
    #[serde(default)]
    pub seed: String,
    pub frames: u64,
    pub duration_s: f64,
    /// Sample rate and channels of the audio stream (0 when there is none).
    pub audio_rate: u32,
    pub audio_channels: u16,
    pub encoder: String,
    /// How the frames were antialiased (`fxaa`, `msaa4`, `off`); "" in manifests written
    /// before the choice existed (4× MSAA).
    #[serde(default)]
    pub antialias: String,
    pub tool_version: String,
    pub file_sha256: String,
    /// The RGBA frames as rendered (after masks and blur), before encoding.
    pub frames_sha256: String,
    /// What ffmpeg decodes: the video as raw yuv420p, the audio as f32le ("" when absent).
    pub decoded_frames_sha256: String,
    pub decoded_audio_sha256: String,
    /// `ffmpeg -version` of the encoder that made the file (it decides the bytes).
    #[serde(default)]
    pub ffmpeg_version: String,
    /// Measured in the file: the first video frame's presentation time (s), the first audio
    /// sample's (s; none without an audio stream), and where the sound that went in starts
    /// against the first frame (ms, positive: later; none when there is no sound to find).
    #[serde(default)]
    pub first_frame_pts_s: f64,
    #[serde(default)]
    pub audio_first_pts_s: Option<f64>,
    #[serde(default)]
    pub measured_av_offset_ms: Option<f64>,
}

impl Entry {
    /// The entry with everything the render produces blanked: two entries with equal keys
    /// describe the same stimulus made from the same inputs by the same tool.
    pub fn key(&self) -> Entry {
        Entry {
            row: 0,
            line: 0,
            frames: 0,
            duration_s: 0.0,
            audio_rate: 0,
            audio_channels: 0,
            file_sha256: String::new(),
            frames_sha256: String::new(),
            decoded_frames_sha256: String::new(),
            decoded_audio_sha256: String::new(),
            first_frame_pts_s: 0.0,
            audio_first_pts_s: None,
            measured_av_offset_ms: None,
            ..self.clone()
        }
    }

    /// The manifest.csv columns, in order, with their values.
    pub fn cells(&self) -> Vec<(&'static str, String)> {
        vec![
            ("row", self.row.to_string()),
            ("line", self.line.to_string()),
            ("id", self.id.clone()),
            ("output", self.output.clone()),
            ("script", self.script.clone()),
            ("script_sha256", self.script_sha256.clone()),
            ("audio_source", self.audio_source.clone()),
            ("audio", self.audio.clone()),
            ("audio_sha256", self.audio_sha256.clone()),
            ("speaker", self.speaker.clone()),
            ("speaker_sha256", self.speaker_sha256.clone()),
            ("view", self.view.clone()),
            ("size", self.size.clone()),
            ("fps", self.fps.clone()),
            ("av_offset_ms", self.av_offset_ms.clone()),
            ("modality", self.modality.clone()),
            ("articulation_gain", self.articulation_gain.clone()),
            ("mask", self.mask.clone()),
            ("blur", self.blur.clone()),
            ("audio_snr_db", self.audio_snr_db.clone()),
            ("noise", self.noise.clone()),
            ("noise_seed", self.noise_seed.clone()),
            ("background", self.background.clone()),
            ("blink", self.blink.clone()),
            ("gaze", self.gaze.clone()),
            ("head_motion", self.head_motion.clone()),
            ("seed", self.seed.clone()),
            ("frames", self.frames.to_string()),
            ("duration_s", format!("{}", self.duration_s)),
            ("audio_rate", self.audio_rate.to_string()),
            ("audio_channels", self.audio_channels.to_string()),
            ("encoder", self.encoder.clone()),
            ("antialias", self.antialias.clone()),
            ("tool_version", self.tool_version.clone()),
            ("file_sha256", self.file_sha256.clone()),
            ("frames_sha256", self.frames_sha256.clone()),
            ("decoded_frames_sha256", self.decoded_frames_sha256.clone()),
            ("decoded_audio_sha256", self.decoded_audio_sha256.clone()),
            ("ffmpeg_version", self.ffmpeg_version.clone()),
            ("first_frame_pts_s", format!("{}", self.first_frame_pts_s)),
            ("audio_first_pts_s", opt(self.audio_first_pts_s)),
            ("measured_av_offset_ms", opt(self.measured_av_offset_ms)),
        ]
    }
}

/// A row that produced nothing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    pub row: usize,
    pub line: usize,
    pub id: String,
    pub reason: String,
}

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub tool_version: String,
    /// `ffmpeg -version` of the run that wrote this manifest.
    #[serde(default)]
    pub ffmpeg_version: String,
    /// The list's file name and hash: shards of one experiment share them.
    pub stimuli: String,
    pub stimuli_sha256: String,
    /// Number of data rows in the list.
    pub total_rows: usize,
    /// `K/N` when this directory holds one shard, else empty.
    pub shard: String,
    /// The 1-based rows this directory was given (all rows, or the shard's share).
    pub rows: Vec<usize>,
    pub entries: Vec<Entry>,
    pub failed: Vec<Failure>,
}

pub const JSON_NAME: &str = "manifest.json";
pub const CSV_NAME: &str = "manifest.csv";
/// One JSON line per stimulus finished, appended as each is made: what a run that was killed
/// (or lost its GPU) had done, so that the next run skips it. Folded into `manifest.json` and
/// removed when a run ends.
pub const JOURNAL_NAME: &str = "manifest.journal.jsonl";

/// The journal of a run in progress.
pub struct Journal {
    path: std::path::PathBuf,
    file: std::fs::File,
}

impl Journal {
    /// Opens `dir`'s journal for appending (what earlier, killed runs wrote stays).
    pub fn open(dir: &Path) -> Result<Journal, ExperimentError> {
        let path = dir.join(JOURNAL_NAME);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| ExperimentError::io(&path, e))?;
        Ok(Journal { path, file })
    }

    /// Appends one finished stimulus, on disk (synced) before it returns.
    pub fn append(&mut self, entry: &Entry) -> Result<(), ExperimentError> {
        use std::io::Write;
        let line = serde_json::to_string(entry).map_err(|e| ExperimentError::Manifest {
            path: self.path.clone(),
            reason: e.to_string(),
        })?;
        self.file
            .write_all(format!("{line}\n").as_bytes())
            .and_then(|_| self.file.sync_data())
            .map_err(|e| ExperimentError::io(&self.path, e))
    }

    /// The entries in `dir`'s journal, oldest first; none when there is no journal. A last line
    /// cut short by a kill is left out (with a warning); a bad line elsewhere is an error.
    pub fn read(dir: &Path) -> Result<Vec<Entry>, ExperimentError> {
        let path = dir.join(JOURNAL_NAME);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(ExperimentError::io(&path, e)),
        };
        let lines: Vec<&str> = text.lines().collect();
        let mut out = Vec::new();
        for (i, l) in lines.iter().enumerate() {
            if l.trim().is_empty() {
                continue;
            }
            match serde_json::from_str::<Entry>(l) {
                Ok(e) => out.push(e),
                Err(_) if i + 1 == lines.len() && !text.ends_with('\n') => {
                    log::warn!(
                        "{}, line {}: cut short (the run was killed while writing it); ignored",
                        path.display(),
                        i + 1
                    );
                }
                Err(e) => {
                    return Err(ExperimentError::Manifest {
                        path,
                        reason: format!("line {}: {e}", i + 1),
                    })
                }
            }
        }
        Ok(out)
    }

    /// Removes `dir`'s journal (once `manifest.json` holds what it said).
    pub fn remove(dir: &Path) -> Result<(), ExperimentError> {
        let path = dir.join(JOURNAL_NAME);
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(ExperimentError::io(&path, e))
            }
            _ => Ok(()),
        }
    }
}

impl Manifest {
    /// Reads `dir/manifest.json`; `Ok(None)` when there is none.
    pub fn read(dir: &Path) -> Result<Option<Manifest>, ExperimentError> {
        let p = dir.join(JSON_NAME);
        let text = match std::fs::read_to_string(&p) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(ExperimentError::io(&p, e)),
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| ExperimentError::Manifest {
                path: p,
                reason: format!("line {}: {e}", e.line()),
            })
    }

    /// Writes `manifest.json` and `manifest.csv` into `dir` (through temporary names, so that a
    /// killed run leaves the previous manifest whole).
    pub fn write(&self, dir: &Path) -> Result<(), ExperimentError> {
        let json = serde_json::to_string_pretty(self).map_err(|e| ExperimentError::Manifest {
            path: dir.join(JSON_NAME),
            reason: e.to_string(),
        })?;
        write_atomic(&dir.join(JSON_NAME), format!("{json}\n").as_bytes())?;
        let mut text = String::new();
        let header: Vec<&str> = match self.entries.first() {
            Some(e) => e.cells().iter().map(|(k, _)| *k).collect(),
            None => blank_header(),
        };
        text.push_str(&csv::format_row(&header));
        for e in &self.entries {
            let cells: Vec<String> = e.cells().into_iter().map(|(_, v)| v).collect();
            text.push_str(&csv::format_row(&cells));
        }
        write_atomic(&dir.join(CSV_NAME), text.as_bytes())
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v}")).unwrap_or_default()
}

fn blank_header() -> Vec<&'static str> {
    let e = Entry {
        row: 0,
        line: 0,
        id: String::new(),
        output: String::new(),
        script: String::new(),
        script_sha256: String::new(),
        audio_source: String::new(),
        audio: String::new(),
        audio_sha256: String::new(),
        speaker: String::new(),
        speaker_sha256: String::new(),
        view: String::new(),
        size: String::new(),
        fps: String::new(),
        av_offset_ms: String::new(),
        modality: String::new(),
        articulation_gain: String::new(),
        mask: String::new(),
        blur: String::new(),
        audio_snr_db: String::new(),
        noise: String::new(),
        noise_seed: String::new(),
        background: String::new(),
        blink: String::new(),
        gaze: String::new(),
        head_motion: String::new(),
        seed: String::new(),
        frames: 0,
        duration_s: 0.0,
        audio_rate: 0,
        audio_channels: 0,
        encoder: String::new(),
        antialias: String::new(),
        tool_version: String::new(),
        file_sha256: String::new(),
        frames_sha256: String::new(),
        decoded_frames_sha256: String::new(),
        decoded_audio_sha256: String::new(),
        ffmpeg_version: String::new(),
        first_frame_pts_s: 0.0,
        audio_first_pts_s: None,
        measured_av_offset_ms: None,
    };
    e.cells().into_iter().map(|(k, _)| k).collect()
}

pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ExperimentError> {
    let mut tmp = path.as_os_str().to_os_string();
    tmp.push(".tmp");
    std::fs::write(&tmp, bytes).map_err(|e| ExperimentError::io(path, e))?;
    std::fs::rename(&tmp, path).map_err(|e| ExperimentError::io(path, e))
}

/// SHA-256 over a directory's files (relative path and contents of each, sorted), to fingerprint a
/// speaker clone.
pub fn dir_sha256(dir: &Path) -> Result<String, ExperimentError> {
    use sha2::{Digest, Sha256};
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let rd = std::fs::read_dir(&d).map_err(|e| ExperimentError::io(&d, e))?;
        for e in rd {
            let e = e.map_err(|err| ExperimentError::io(&d, err))?;
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                files.push(p);
            }
        }
    }
    files.sort();
    let mut h = Sha256::new();
    for f in files {
        let rel = f
            .strip_prefix(dir)
            .unwrap_or(&f)
            .to_string_lossy()
            .replace('\\', "/");
        h.update(rel.as_bytes());
        h.update([0]);
        h.update(super::sha256_file(&f)?.as_bytes());
        h.update([b'\n']);
    }
    Ok(super::hex(&h.finalize()))
}
