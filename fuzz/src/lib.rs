//! The readers of files a user can feed `talkinghead`, compiled on their own for fuzzing: the
//! library itself pulls in wgpu, winit and cpal, which would make every instrumented build take
//! many minutes, while the readers only need serde, ron, thiserror, log, and for the stimulus
//! list hound, image and sha2. The modules are the library's own files (`#[path]`), laid out
//! under the same module names so that their `super::` and `crate::` paths resolve: the
//! phoneme-script readers and the marker readers (`c3d`, `trc`, `session`) at the root, as their
//! `super::` paths expect, and `params`, `model`, `phonetics` and `experiment` as in the library.
//! Where a reader's file names an item of a module too heavy to compile here (the coarticulation
//! code behind `phonetics::trajectory`, the renderer-facing half of `experiment`), the item is
//! declared in this file with the library's signature, and says so.

#[path = "../../src/phonetics/alphabet.rs"]
pub mod alphabet;
#[path = "../../src/phonetics/inventory.rs"]
pub mod inventory;
#[path = "../../src/phonetics/lab.rs"]
pub mod lab;
#[path = "../../src/phonetics/pho.rs"]
pub mod pho;
#[path = "../../src/phonetics/ron_script.rs"]
pub mod ron_script;
#[path = "../../src/phonetics/script.rs"]
pub mod script;
#[path = "../../src/phonetics/textgrid.rs"]
pub mod textgrid;

use script::{parse_bytes, LoadOptions, ScriptFormat};
use std::path::Path;

/// Parses `data` as `format`; whatever comes out must be a valid script, and a script written
/// back as RON must read back the same.
pub fn check(format: ScriptFormat, data: &[u8]) {
    let path = Path::new("fuzz-input");
    let Ok(s) = parse_bytes(format, path, data, &LoadOptions::default()) else {
        return;
    };
    assert!(!s.phones.is_empty());
    let lines: Vec<usize> = (1..=s.phones.len()).collect();
    script::validate(path, &s.phones, &lines).expect("a parsed script is valid");
    let text = ron_script::to_string(&s, None);
    let back = ron_script::parse(path, &text, &LoadOptions::default())
        .unwrap_or_else(|e| panic!("written RON does not read back: {e}\n{text}"));
    assert_eq!(back.phones, s.phones);
    assert_eq!(back.alphabet, s.alphabet);
    assert_eq!(back.language, s.language);
}

#[path = "../../src/session/c3d.rs"]
pub mod c3d;

/// Reads `data` as a C3D file; whatever comes out must be consistent (every frame holds every
/// label), and, written back as an Intel float file, must read back the same.
pub fn check_c3d(data: &[u8]) {
    let path = Path::new("fuzz-input.c3d");
    let Ok(file) = c3d::read_c3d_file(data, path) else {
        return;
    };
    let m = &file.markers;
    let n = m.labels.len();
    assert!(n > 0 && !m.frames.is_empty());
    assert_eq!(file.residuals.len(), m.frames.len());
    for (f, frame) in m.frames.iter().enumerate() {
        assert_eq!(frame.len(), n);
        assert_eq!(file.residuals[f].len(), n);
        assert_eq!(file.cameras[f].len(), n);
        for (p, r) in frame.iter().zip(&file.residuals[f]) {
            assert_eq!(p[0].is_nan(), *r < 0.0, "an invalid point has residual −1");
        }
    }
    // Values read from float32 (or int16 × scale, rounded to float32) write back exactly.
    let rounded = c3d::MarkerData {
        frames: m
            .frames
            .iter()
            .map(|fr| fr.iter().map(|p| p.map(|c| c as f32 as f64)).collect())
            .collect(),
        ..m.clone()
    };
    let Ok(bytes) = c3d::c3d_bytes(&rounded) else {
        return;
    };
    let back = c3d::read_c3d_bytes(&bytes, path).expect("a written file reads back");
    assert_eq!(back.labels, rounded.labels);
    assert_eq!(back.frames.len(), rounded.frames.len());
    for (a, b) in rounded.frames.iter().zip(&back.frames) {
        for (p, q) in a.iter().zip(b) {
            for k in 0..3 {
                let finite = p.iter().all(|c| c.is_finite());
                if finite && (p[k] as f32).is_finite() {
                    assert_eq!(p[k], q[k]);
                } else if !finite {
                    assert!(q[k].is_nan());
                }
            }
        }
    }
}

#[path = "../../src/params.rs"]
pub mod params;
#[path = "../../src/rng.rs"]
pub mod rng;
#[path = "../../src/csv.rs"]
pub mod csv;
#[path = "../../src/sound.rs"]
pub mod sound;
#[path = "../../src/channels.rs"]
pub mod channels;

/// `crate::render` as far as the stimulus list needs it: sizes and colours.
#[path = "../../src/render"]
pub mod render {
    #[path = "text.rs"]
    mod text;
    pub use text::{format_color, parse_color, parse_size};
}
#[path = "../../src/session/session.rs"]
pub mod session;
#[path = "../../src/session/trc.rs"]
pub mod trc;

/// `crate::model` as far as `speaker.ron` and the RON error need it.
#[path = "../../src/model"]
pub mod model {
    #[path = "ron_error.rs"]
    pub mod ron_error;
    #[path = "speaker.rs"]
    pub mod speaker;
}

/// `crate::mpeg4` as far as the `.fap` reader needs it.
#[path = "../../src/mpeg4"]
pub mod mpeg4 {
    #[path = "file.rs"]
    pub mod file;
}

/// `crate::phonetics` as far as the trajectory CSV and the session's label check need it.
#[path = "../../src/phonetics"]
pub mod phonetics {
    #[path = "coarticulation.rs"]
    pub mod coarticulation;
    #[path = "csv.rs"]
    pub mod csv;
    #[path = "inventory.rs"]
    pub mod inventory;

    /// The library's `phonetics::trajectory::ParamSource`, declared again (the library's module
    /// holds the coarticulation model): the CSV reader implements it.
    pub mod trajectory {
        use crate::params::Params;
        pub trait ParamSource {
            fn at(&self, t: f64) -> Params;
            fn duration(&self) -> f64;
        }
    }

    /// The library's `phonetics::frame_count` (in `trajectory`), which `experiment::timing`
    /// calls: ⌈duration·fps⌉, forgiving the rounding of a whole product.
    pub fn frame_count(duration: f64, fps: f64) -> usize {
        if !(duration > 0.0 && fps > 0.0 && duration.is_finite() && fps.is_finite()) {
            return 0;
        }
        let x = duration * fps;
        let r = x.round();
        if (x - r).abs() <= 1e-9 * x.max(1.0) {
            r as usize
        } else {
            x.ceil() as usize
        }
    }
}

/// `crate::experiment` as far as the stimulus list needs it.
#[path = "../../src/experiment"]
pub mod experiment {
    #[path = "audio.rs"]
    pub mod audio;
    #[path = "conditions.rs"]
    pub mod conditions;
    pub use crate::csv;
    #[path = "stimuli.rs"]
    pub mod stimuli;
    #[path = "timing.rs"]
    pub mod timing;

    use std::path::PathBuf;

    /// The variants of the library's `experiment::ExperimentError` that the files above build
    /// (the library's enum also wraps the renderer's and ffmpeg's failures).
    #[derive(Debug, thiserror::Error)]
    pub enum ExperimentError {
        #[error("{path}: {source}")]
        Io {
            path: PathBuf,
            #[source]
            source: std::io::Error,
        },
        #[error("{path}: cannot read the WAV file: {source}")]
        Wav {
            path: PathBuf,
            #[source]
            source: hound::Error,
        },
        #[error("{path}: {reason}")]
        BadWav { path: PathBuf, reason: String },
        #[error("{path}, line {line}: {reason}")]
        Csv {
            path: PathBuf,
            line: usize,
            reason: String,
        },
    }

    impl ExperimentError {
        pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
            ExperimentError::Io {
                path: path.into(),
                source,
            }
        }
    }

    /// Hex SHA-256 of some bytes, as the library's `experiment::sha256_hex`.
    pub fn sha256_hex(bytes: &[u8]) -> String {
        use sha2::{Digest, Sha256};
        Sha256::digest(bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }
}

/// Reads `data` as a TRC file; whatever comes out holds every label in every frame, and, written
/// back, reads back the same (a non-finite coordinate is a gap, NaN).
pub fn check_trc(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz-input.trc");
    let Ok(m) = trc::parse_trc(text, path) else {
        return;
    };
    assert!(m.rate.is_finite() && m.rate > 0.0, "rate {}", m.rate);
    for frame in &m.frames {
        assert_eq!(frame.len(), m.labels.len());
    }
    let text = trc::trc_string(&m, "fuzz-input.trc");
    let back = trc::parse_trc(&text, path)
        .unwrap_or_else(|e| panic!("a written TRC does not read back: {e}\n{text}"));
    assert_eq!(back.labels, m.labels);
    assert_eq!(back.units, m.units.trim());
    assert_eq!(back.rate, m.rate);
    assert_eq!(back.frames.len(), m.frames.len());
    for (a, b) in m.frames.iter().zip(&back.frames) {
        for (p, q) in a.iter().zip(b) {
            for k in 0..3 {
                if p[k].is_finite() {
                    assert_eq!(p[k], q[k]);
                } else {
                    assert!(q[k].is_nan());
                }
            }
        }
    }
}

/// Reads `data` as `session.ron` and checks it as `Session::load` does; a valid session writes
/// back to RON that reads back the same, and its names resolve against marker labels without a
/// panic (every resolved name on its own column).
pub fn check_session(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("session.ron");
    let Ok(s) = model::ron_error::from_ron_str::<session::Session>(path, text) else {
        return;
    };
    if s.validate(path).is_err() {
        return;
    }
    let ron = s.to_ron().expect("a valid session writes as RON");
    let back: session::Session = model::ron_error::from_ron_str(path, &ron)
        .unwrap_or_else(|e| panic!("written session.ron does not read back: {e}\n{ron}"));
    back.validate(path).expect("a written session validates");
    assert_eq!(back.to_ron().unwrap(), ron);
    // Marker labels as Vicon writes them (`Subject:name`), and one aliased label.
    let mut labels: Vec<String> = s
        .named_markers()
        .iter()
        .map(|(_, m)| format!("Subject:{m}"))
        .collect();
    labels.extend(s.aliases.iter().map(|(_, l)| l.clone()));
    if let Ok(map) = s.resolve(&labels) {
        let columns: std::collections::BTreeSet<usize> = map.values().copied().collect();
        assert_eq!(columns.len(), map.len(), "two names on one column");
        assert!(columns.iter().all(|&c| c < labels.len()));
    }
    for (_, m) in s.named_markers() {
        let r = s.radius_of(m);
        assert!(r.is_finite() && (0.0..=10.0).contains(&r), "radius {r}");
    }
    if let Some(cam) = &s.camera {
        let _ = cam.project([1.0, 2.0, 3.0]);
    }
}

/// Reads `data` as `speaker.ron` (the file, then its coarticulation overrides, as loading a
/// speaker does); what reads writes back to RON that reads back the same.
pub fn check_speaker(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("speaker.ron");
    let Ok(file) = model::ron_error::from_ron_str::<model::speaker::SpeakerFile>(path, text) else {
        return;
    };
    let ron = ron::to_string(&file).expect("a speaker file writes as RON");
    let back: model::speaker::SpeakerFile = model::ron_error::from_ron_str(path, &ron)
        .unwrap_or_else(|e| panic!("written speaker.ron does not read back: {e}\n{ron}"));
    assert_eq!(ron::to_string(&back).unwrap(), ron);
    if let Ok(model) =
        phonetics::coarticulation::CoarticulationModel::with_overrides(file.coarticulation.as_ref())
    {
        model
            .check()
            .expect("a model built from overrides passes its own check");
    }
}

/// Reads `data` as a `.fap` file; every frame is inside the header's count and after the one
/// before, and the file written back (values rounded) reads back the same frames.
pub fn check_fap(data: &[u8]) {
    use mpeg4::file::{FapFile, N_FAPS};
    let path = Path::new("fuzz-input.fap");
    let Ok(f) = FapFile::parse(path, &String::from_utf8_lossy(data)) else {
        return;
    };
    assert!(f.fps.is_finite() && f.fps > 0.0);
    for (i, fr) in f.frames.iter().enumerate() {
        assert!(
            fr.number < f.n_frames,
            "frame {} of {}",
            fr.number,
            f.n_frames
        );
        if i > 0 {
            assert!(fr.number > f.frames[i - 1].number);
        }
        assert!(fr.values.keys().all(|&k| (3..=N_FAPS as u8).contains(&k)));
        assert!(fr.values.values().all(|v| v.is_finite()));
    }
    let text = f.to_text();
    let back = FapFile::parse(path, &text)
        .unwrap_or_else(|e| panic!("a written .fap does not read back: {e}\n{text}"));
    assert_eq!(back.fps, f.fps);
    assert_eq!(back.n_frames, f.n_frames);
    assert_eq!(back.frames.len(), f.frames.len());
    let round = |v: f64| v.round() as i64 as f64;
    for (a, b) in f.frames.iter().zip(&back.frames) {
        assert_eq!(a.number, b.number);
        assert_eq!(a.mask(), b.mask());
        let rounded: Vec<(u8, f64)> = a.values.iter().map(|(&k, &v)| (k, round(v))).collect();
        let got: Vec<(u8, f64)> = b.values.iter().map(|(&k, &v)| (k, v)).collect();
        assert_eq!(rounded, got);
        assert_eq!(a.viseme.map(|v| v.map(round)), b.viseme);
        assert_eq!(a.expression.map(|v| v.map(round)), b.expression);
    }
}

/// Reads `data` as a trajectory CSV; the rows' times increase, every number is finite, and the
/// interpolated parameters stay finite and within each column's range.
pub fn check_trajectory_csv(data: &[u8]) {
    use phonetics::csv::read_csv_from;
    use phonetics::trajectory::ParamSource;
    let Ok(tr) = read_csv_from(Path::new("fuzz-input.csv"), data) else {
        return;
    };
    assert!(!tr.times.is_empty() && tr.times.len() == tr.values.len());
    assert!(tr.times.windows(2).all(|w| w[0] < w[1]));
    assert!(tr.values.iter().flatten().all(|v| v.is_finite()));
    let d = tr.duration();
    assert!(d.is_finite(), "duration {d}");
    let (t0, t1) = (tr.times[0], *tr.times.last().unwrap());
    for k in 0..=16 {
        let t = t0 + (t1 - t0) * (k as f64 / 16.0);
        let p = tr.at(t);
        for (j, v) in p.iter().enumerate() {
            let lo = tr.values.iter().map(|r| r[j]).fold(f64::INFINITY, f64::min);
            let hi = tr
                .values
                .iter()
                .map(|r| r[j])
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                v.is_finite()
                    && *v >= lo - 1e-9 * lo.abs().max(1.0)
                    && *v <= hi + 1e-9 * hi.abs().max(1.0),
                "parameter {j} at t = {t}: {v} outside [{lo}, {hi}]"
            );
        }
    }
}

/// A scratch folder beside the stimulus lists the target writes: one script, one WAV and one
/// speaker folder, so that rows naming them get past the existence checks.
fn stimulus_dir() -> &'static Path {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("th-fuzz-stimuli-{}", std::process::id()));
        std::fs::create_dir_all(d.join("spk")).unwrap();
        std::fs::write(d.join("s.ron"), "").unwrap();
        std::fs::write(d.join("a.wav"), "").unwrap();
        d
    })
}

/// Reads `data` as a stimulus list. Every record of the CSV layer writes back (one
/// `format_row` per record) to text that parses to the same records; every stimulus of the list,
/// written back as the cells a manifest records, parses to the same stimulus.
pub fn check_stimuli(data: &[u8]) {
    use experiment::{csv, stimuli};
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(records) = csv::parse(text) {
            let written: String = records.iter().map(|r| csv::format_row(&r.cells)).collect();
            let back = csv::parse(&written).unwrap_or_else(|(l, e)| {
                panic!("written CSV does not read back: line {l}: {e}\n{written:?}")
            });
            let cells = |r: &[csv::Record]| r.iter().map(|r| r.cells.clone()).collect::<Vec<_>>();
            assert_eq!(cells(&back), cells(&records), "{written:?}");
        }
    }
    let dir = stimulus_dir();
    let list = dir.join("list.csv");
    std::fs::write(&list, data).unwrap();
    let defaults = stimuli::Defaults::default();
    let Ok(l) = stimuli::read_list(&list, &defaults) else {
        return;
    };
    for s in l.rows.iter().flatten() {
        let script = s.script.to_string_lossy().into_owned();
        let audio = s.audio.as_ref().map(|a| a.to_string_lossy().into_owned());
        let mut cells: std::collections::BTreeMap<&str, &str> = std::collections::BTreeMap::new();
        cells.insert("id", &s.id);
        cells.insert("script", &script);
        if let Some(a) = &audio {
            cells.insert("audio", a);
        }
        if let Some(sp) = &s.speaker {
            cells.insert("speaker", sp);
        }
        let conditions = s.condition_cells();
        for (c, v) in &conditions {
            cells.insert(c, v);
        }
        let again = stimuli::parse_row(s.index, s.line, &cells, dir, &defaults)
            .unwrap_or_else(|e| panic!("a stimulus's own cells do not parse: {e}\n{cells:?}"));
        assert_eq!(&again, s);
    }
}
