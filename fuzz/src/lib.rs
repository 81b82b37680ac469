//! The phoneme-script readers of `talkinghead::phonetics`, compiled on their own for fuzzing:
//! the library itself pulls in wgpu, winit and cpal, which would make every instrumented build
//! take many minutes, while the readers only need serde, ron, thiserror and log. The modules are
//! the library's own files (they refer to each other through `super::`).

#[path = "../../src/phonetics/alphabet.rs"]
pub mod alphabet;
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
