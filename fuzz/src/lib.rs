//! The phoneme-script readers of `talkinghead::phonetics`, compiled on their own for fuzzing:
//! the library itself pulls in wgpu, winit and cpal, which would make every instrumented build
//! take many minutes, while the readers only need serde, ron, thiserror and log. The modules are
//! the library's own files (they refer to each other through `super::`).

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
