//! The stimulus list: a CSV with one row per stimulus. An empty cell takes the default; paths are
//! relative to the CSV's folder; a column the tool does not know stops the run before anything
//! renders, naming it; a row whose cells do not make sense is reported with its row number, id and
//! reason while the other rows go on.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::audio::NoiseKind;
use super::conditions::Mask;
use super::timing::Fps;
use super::{csv, sha256_hex, ExperimentError};
use crate::channels::{parse_switch, ChannelOptions};
use crate::render::{format_color, parse_color, parse_size};

/// The columns a stimulus list may have, in the order manifests list them. `id` and `script` are
/// required; `noise` (`white` or `speech`, default white) and `noise_seed` refine `audio_snr_db`;
/// `blink`, `gaze` and `head_motion` (`on` or `off`, default off) switch the non-articulatory
/// channels, drawn from `seed` (default: one derived from the id). `item` and `condition` are
/// labels that change nothing in the render: they say which rows are one item in several
/// conditions, for `--latin-square`, and go into the exports.
pub const COLUMNS: [&str; 22] = [
    "id",
    "script",
    "audio",
    "speaker",
    "view",
    "size",
    "fps",
    "av_offset_ms",
    "modality",
    "articulation_gain",
    "mask",
    "blur",
    "audio_snr_db",
    "noise",
    "noise_seed",
    "background",
    "blink",
    "gaze",
    "head_motion",
    "seed",
    "item",
    "condition",
];

/// What is shown and heard.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Modality {
    /// Face and sound.
    Av,
    /// The moving face, no audio stream.
    VideoOnly,
    /// The sound with the still neutral face.
    AudioOnly,
}

impl Modality {
    pub fn name(self) -> &'static str {
        match self {
            Modality::Av => "av",
            Modality::VideoOnly => "video-only",
            Modality::AudioOnly => "audio-only",
        }
    }
    pub fn parse(s: &str) -> Result<Modality, String> {
        match s.trim() {
            "av" => Ok(Modality::Av),
            "video-only" | "video_only" | "v" => Ok(Modality::VideoOnly),
            "audio-only" | "audio_only" | "a" => Ok(Modality::AudioOnly),
            o => Err(format!(
                "modality `{o}` is not av, video-only or audio-only"
            )),
        }
    }
}

/// Values for empty cells.
#[derive(Clone, Debug, PartialEq)]
pub struct Defaults {
    /// A speaker directory or bundled name; `None`: the default speaker.
    pub speaker: Option<String>,
    pub view: String,
    pub size: (u32, u32),
    pub fps: Fps,
    pub background: [u8; 3],
    /// The channels of rows whose cells do not say (all off unless the command line turns them
    /// on); the seed is used only when given on the command line, else each id has its own.
    pub channels: ChannelOptions,
    pub seed: Option<u64>,
}

impl Default for Defaults {
    fn default() -> Self {
        Defaults {
            speaker: None,
            view: "front".into(),
            size: (640, 480),
            fps: Fps::new(50),
            background: DEFAULT_BACKGROUND,
            channels: ChannelOptions::OFF,
            seed: None,
        }
    }
}

/// The background of `talkinghead frame` (#303338), also the fill of masks.
pub const DEFAULT_BACKGROUND: [u8; 3] = [0x30, 0x33, 0x38];

/// One stimulus, every cell resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct Stimulus {
    /// 0-based index among the list's data rows (what `--shard` divides).
    pub index: usize,
    /// The line of the CSV it was on.
    pub line: usize,
    pub id: String,
    /// Resolved against the CSV's folder.
    pub script: PathBuf,
    /// A WAV that replaces the script's own sound.
    pub audio: Option<PathBuf>,
    /// A speaker directory (resolved when it exists beside the CSV) or a bundled name.
    pub speaker: Option<String>,
    pub view: String,
    pub size: (u32, u32),
    pub fps: Fps,
    pub av_offset_ms: f64,
    pub modality: Modality,
    pub articulation_gain: f64,
    pub mask: Mask,
    pub blur: f64,
    pub audio_snr_db: Option<f64>,
    pub noise: NoiseKind,
    pub noise_seed: u64,
    pub background: [u8; 3],
    /// Blinks, gaze, head motion and their seed.
    pub channels: ChannelOptions,
}

impl Stimulus {
    /// 1-based row number, as people count data rows.
    pub fn row(&self) -> usize {
        self.index + 1
    }

    /// The conditions as `(name, value)` cells, in manifest order.
    pub fn condition_cells(&self) -> Vec<(&'static str, String)> {
        vec![
            ("view", self.view.clone()),
            ("size", format!("{}x{}", self.size.0, self.size.1)),
            ("fps", self.fps.to_string()),
            ("av_offset_ms", fmt_num(self.av_offset_ms)),
            ("modality", self.modality.name().into()),
            ("articulation_gain", fmt_num(self.articulation_gain)),
            ("mask", self.mask.name().into()),
            ("blur", fmt_num(self.blur)),
            (
                "audio_snr_db",
                self.audio_snr_db.map(fmt_num).unwrap_or_default(),
            ),
            ("noise", self.noise.name().into()),
            ("noise_seed", self.noise_seed.to_string()),
            ("background", format_color(self.background)),
            ("blink", on_off(self.channels.blink)),
            ("gaze", on_off(self.channels.gaze)),
            ("head_motion", on_off(self.channels.head_motion)),
            ("seed", self.channels.seed.to_string()),
        ]
    }
}

fn on_off(b: bool) -> String {
    let s = if b { "on" } else { "off" };
    s.to_string()
}

/// Shortest decimal that reads back the same.
pub fn fmt_num(v: f64) -> String {
    format!("{v}")
}

/// A row that could not become a stimulus.
#[derive(Clone, Debug, PartialEq)]
pub struct RowError {
    pub index: usize,
    pub line: usize,
    /// The id cell, possibly empty.
    pub id: String,
    pub reason: String,
}

impl RowError {
    pub fn row(&self) -> usize {
        self.index + 1
    }
}

impl std::fmt::Display for RowError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let id = if self.id.is_empty() {
            "(no id)"
        } else {
            &self.id
        };
        write!(
            f,
            "row {} (line {}), id {id}: {}",
            self.row(),
            self.line,
            self.reason
        )
    }
}

/// A parsed stimulus list.
#[derive(Clone, Debug)]
pub struct StimulusList {
    pub path: PathBuf,
    /// SHA-256 of the file, so that shards can check they share one list.
    pub sha256: String,
    /// Every data row, in order: a stimulus or the reason it is not one.
    pub rows: Vec<Result<Stimulus, RowError>>,
}

/// Reads a stimulus list. Errors here stop the run: an unreadable file, no header, a column that
/// is unknown or given twice, no `id` or `script` column.
pub fn read_list(path: &Path, defaults: &Defaults) -> Result<StimulusList, ExperimentError> {
    let bytes = std::fs::read(path).map_err(|e| ExperimentError::io(path, e))?;
    let text = String::from_utf8(bytes.clone()).map_err(|_| ExperimentError::Csv {
        path: path.into(),
        line: 1,
        reason: "the file is not UTF-8 text".into(),
    })?;
    let csv_err = |line, reason: String| ExperimentError::Csv {
        path: path.into(),
        line,
        reason,
    };
    let records = csv::parse(&text).map_err(|(l, r)| csv_err(l, r))?;
    let Some((header, data)) = records.split_first() else {
        return Err(csv_err(
            1,
            "the list is empty: expected a header row `id,script,...`".into(),
        ));
    };
    let mut cols: Vec<&'static str> = Vec::new();
    for name in &header.cells {
        let Some(known) = COLUMNS.iter().find(|c| **c == name.as_str()) else {
            return Err(csv_err(
                header.line,
                format!(
                    "unknown column `{name}`; the columns are {}",
                    COLUMNS.join(", ")
                ),
            ));
        };
        if cols.contains(known) {
            return Err(csv_err(
                header.line,
                format!("column `{name}` is given twice"),
            ));
        }
        cols.push(known);
    }
    for req in ["id", "script"] {
        if !cols.contains(&req) {
            return Err(csv_err(
                header.line,
                format!("the header has no `{req}` column"),
            ));
        }
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let rows = data
        .iter()
        .enumerate()
        .map(|(index, rec)| {
            let mut cells = BTreeMap::new();
            let id = cols
                .iter()
                .position(|c| *c == "id")
                .and_then(|i| rec.cells.get(i))
                .cloned()
                .unwrap_or_default();
            let err = |reason: String| RowError {
                index,
                line: rec.line,
                id: id.clone(),
                reason,
            };
            if rec.cells.len() > cols.len() {
                return Err(err(format!(
                    "{} cells for {} columns",
                    rec.cells.len(),
                    cols.len()
                )));
            }
            for (c, v) in cols.iter().zip(&rec.cells) {
                cells.insert(*c, v.as_str());
            }
            parse_row(index, rec.line, &cells, base, defaults).map_err(err)
        })
        .collect();
    Ok(StimulusList {
        path: path.to_path_buf(),
        sha256: sha256_hex(&bytes),
        rows,
    })
}

/// One row's cells (column → text; missing or empty: the default) to a stimulus.
pub fn parse_row(
    index: usize,
    line: usize,
    cells: &BTreeMap<&str, &str>,
    base: &Path,
    d: &Defaults,
) -> Result<Stimulus, String> {
    let get = |c: &str| cells.get(c).map(|s| s.trim()).filter(|s| !s.is_empty());
    let id = get("id").ok_or("the id is empty")?.to_string();
    check_id(&id)?;
    let script_cell = get("script").ok_or("the script is empty")?;
    let script = base.join(script_cell);
    if !script.is_file() {
        return Err(format!("script {} does not exist", script.display()));
    }
    let audio = match get("audio") {
        Some(a) => {
            let p = base.join(a);
            if !p.is_file() {
                return Err(format!("audio {} does not exist", p.display()));
            }
            Some(p)
        }
        None => None,
    };
    let speaker = match get("speaker") {
        // A directory beside the list, or a bundled speaker's name (resolved later).
        Some(s) if base.join(s).is_dir() => Some(base.join(s).to_string_lossy().into_owned()),
        Some(s) => Some(s.to_string()),
        None => d.speaker.clone(),
    };
    let num = |c: &str, default: f64| -> Result<f64, String> {
        match get(c) {
            None => Ok(default),
            Some(v) => v
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("{c} `{v}` is not a number")),
        }
    };
    let size = get("size").map(parse_size).transpose()?.unwrap_or(d.size);
    let fps = get("fps")
        .map(|s| s.parse::<Fps>())
        .transpose()?
        .unwrap_or(d.fps);
    let av_offset_ms = num("av_offset_ms", 0.0)?;
    if av_offset_ms.abs() > 10_000.0 {
        return Err(format!("av_offset_ms {av_offset_ms} is beyond ±10 s"));
    }
    let modality = get("modality")
        .map(Modality::parse)
        .transpose()?
        .unwrap_or(Modality::Av);
    let articulation_gain = num("articulation_gain", 1.0)?;
    if !(0.0..=10.0).contains(&articulation_gain) {
        return Err(format!(
            "articulation_gain {articulation_gain} is outside 0..10"
        ));
    }
    let mask = get("mask")
        .map(Mask::parse)
        .transpose()?
        .unwrap_or(Mask::None);
    let blur = num("blur", 0.0)?;
    if !(0.0..=100.0).contains(&blur) {
        return Err(format!(
            "blur {blur} is not a σ in pixels between 0 and 100"
        ));
    }
    let audio_snr_db = match get("audio_snr_db") {
        None => None,
        Some(_) => Some(num("audio_snr_db", 0.0)?),
    };
    let noise = get("noise")
        .map(NoiseKind::parse)
        .transpose()?
        .unwrap_or(NoiseKind::White);
    let noise_seed = match get("noise_seed") {
        Some(v) => v
            .parse::<u64>()
            .map_err(|_| format!("noise_seed `{v}` is not a non-negative integer"))?,
        None => seed_of(&id),
    };
    let background = get("background")
        .map(parse_color)
        .transpose()?
        .unwrap_or(d.background);
    let switch = |c: &str, default: bool| -> Result<bool, String> {
        get(c)
            .map(|v| parse_switch(v).map_err(|e| format!("{c}: {e}")))
            .transpose()
            .map(|v| v.unwrap_or(default))
    };
    let seed = match get("seed") {
        Some(v) => v
            .parse::<u64>()
            .map_err(|_| format!("seed `{v}` is not a non-negative integer"))?,
        None => d.seed.unwrap_or_else(|| seed_of(&id)),
    };
    let channels = ChannelOptions {
        blink: switch("blink", d.channels.blink)?,
        gaze: switch("gaze", d.channels.gaze)?,
        head_motion: switch("head_motion", d.channels.head_motion)?,
        seed,
    };
    if modality == Modality::VideoOnly && audio_snr_db.is_some() {
        return Err("audio_snr_db is given for a video-only stimulus".into());
    }
    Ok(Stimulus {
        index,
        line,
        id,
        script,
        audio,
        speaker,
        view: get("view").unwrap_or(&d.view).to_string(),
        size,
        fps,
        av_offset_ms,
        modality,
        articulation_gain,
        mask,
        blur,
        audio_snr_db,
        noise,
        noise_seed,
        background,
        channels,
    })
}

/// An id names files: letters, digits, `.`, `_`, `-`, not starting with `.`.
fn check_id(id: &str) -> Result<(), String> {
    if id.starts_with('.')
        || !id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
    {
        return Err(format!(
            "id `{id}` names a file: use letters, digits, `.`, `_` and `-` (not first `.`)"
        ));
    }
    Ok(())
}

/// The default noise seed: from the id, so every stimulus has its own noise, the same every run.
pub fn seed_of(id: &str) -> u64 {
    let h = sha256_hex(id.as_bytes());
    u64::from_str_radix(&h[..16], 16).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir_with(files: &[&str]) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("th-stimuli-{}-{}", std::process::id(), files.len()));
        std::fs::create_dir_all(&d).unwrap();
        for f in files {
            std::fs::write(d.join(f), b"x").unwrap();
        }
        d
    }

    #[test]
    fn rows_resolve_defaults_and_report_bad_cells() {
        let d = dir_with(&["ba.ron", "ga.ron", "ba.wav"]);
        let list = "id,script,audio,size,fps,av_offset_ms,mask,background,modality,audio_snr_db\n\
            ok,ba.ron,,,,,,,,\n\
            dub,ga.ron,ba.wav,64x64,25,120,mouth,#102030,av,6\n\
            nofile,missing.ron,,,,,,,,\n\
            badfps,ba.ron,,,-25,,,,,\n\
            badsize,ba.ron,,64,,,,,,\n\
            ,ba.ron,,,,,,,,\n\
            badmask,ba.ron,,,,,eyes,,,\n";
        let p = d.join("list.csv");
        std::fs::write(&p, list).unwrap();
        let l = read_list(&p, &Defaults::default()).unwrap();
        assert_eq!(l.rows.len(), 7);
        let ok = l.rows[0].as_ref().unwrap();
        assert_eq!(
            (ok.size, ok.fps, ok.mask),
            ((640, 480), Fps::new(50), Mask::None)
        );
        assert_eq!(ok.background, DEFAULT_BACKGROUND);
        assert_eq!(ok.script, d.join("ba.ron"));
        let dub = l.rows[1].as_ref().unwrap();
        assert_eq!(dub.audio.as_deref(), Some(d.join("ba.wav").as_path()));
        assert_eq!(
            (dub.size, dub.fps, dub.av_offset_ms),
            ((64, 64), Fps::new(25), 120.0)
        );
        assert_eq!(
            (dub.mask, dub.background, dub.audio_snr_db),
            (Mask::Mouth, [16, 32, 48], Some(6.0))
        );
        let errs: Vec<String> = l.rows[2..]
            .iter()
            .map(|r| r.clone().unwrap_err().to_string())
            .collect();
        assert!(
            errs[0].starts_with("row 3 (line 4), id nofile: script"),
            "{}",
            errs[0]
        );
        assert!(
            errs[1].contains("id badfps") && errs[1].contains("frame rate `-25`"),
            "{}",
            errs[1]
        );
        assert!(errs[2].contains("`64` is not a size"), "{}", errs[2]);
        assert!(errs[3].contains("(no id)"), "{}", errs[3]);
        assert!(errs[4].contains("mask `eyes`"), "{}", errs[4]);
    }

    #[test]
    fn unknown_and_missing_columns_stop_the_list() {
        let d = dir_with(&[]);
        let p = d.join("bad.csv");
        std::fs::write(&p, "id,script,colour\na,b,c\n").unwrap();
        let e = read_list(&p, &Defaults::default()).unwrap_err().to_string();
        assert!(
            e.contains("line 1") && e.contains("unknown column `colour`"),
            "{e}"
        );
        std::fs::write(&p, "id,audio\n").unwrap();
        let e = read_list(&p, &Defaults::default()).unwrap_err().to_string();
        assert!(e.contains("no `script` column"), "{e}");
        std::fs::write(&p, "id,script,id\n").unwrap();
        assert!(read_list(&p, &Defaults::default()).is_err());
    }

    #[test]
    fn seeds_follow_the_id() {
        assert_eq!(seed_of("a"), seed_of("a"));
        assert_ne!(seed_of("a"), seed_of("b"));
    }
}
