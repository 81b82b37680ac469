//! The native RON form of a phoneme script (docs/ARCHITECTURE.md, "Phoneme script"), read and written:
//!
//! ```text
//! PhonemeScript(language: "fr", alphabet: Sampa, audio: Some("bonjour.wav"),
//!   phones: [(phone: "_", start: 0.0, end: 0.10), (phone: "b", start: 0.10, end: 0.17)])
//! ```
//! The audio path is written relative to the script file when it lies beside or below it.

use std::path::{Path, PathBuf};

use super::script::{validate, At, LoadOptions, PhonemeScript, ScriptError};

/// Parses the text of a RON script. `opts.alphabet`/`opts.language`, when given, override what
/// the file says.
pub fn parse(path: &Path, text: &str, opts: &LoadOptions) -> Result<PhonemeScript, ScriptError> {
    let mut script: PhonemeScript = ron::Options::default()
        .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
        .from_str(text)
        .map_err(|e| {
            let line = e.span.start.line;
            let message = e.code.to_string();
            let at = At::new(path, line);
            let head = text.trim_start();
            if !(head.starts_with("PhonemeScript") || head.starts_with('(')) {
                ScriptError::NotFormat {
                    at,
                    expected: "a RON phoneme script",
                    found: format!(
                        "it starts with `{}`",
                        head.chars().take(30).collect::<String>()
                    ),
                }
            } else {
                ScriptError::Syntax {
                    at,
                    message: format!("{message} (expected PhonemeScript(language: \"fr\", alphabet: Sampa, phones: [(phone: \"a\", start: 0.0, end: 0.1), ...]))"),
                }
            }
        })?;
    let lines = phone_lines(text);
    validate(path, &script.phones, &lines)?;
    if let Some(a) = opts.alphabet {
        script.alphabet = a;
    }
    if let Some(l) = &opts.language {
        script.language = l.clone();
    }
    Ok(script)
}

/// The line of each `phone:` field, in order, skipping strings and comments: the line each phone
/// came from, for messages about its times.
fn phone_lines(text: &str) -> Vec<usize> {
    let bytes = text.as_bytes();
    let mut lines = Vec::new();
    let mut line = 1;
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'\n' => line += 1,
            b'"' => {
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' {
                    if bytes[i] == b'\\' {
                        i += 1;
                    } else if bytes[i] == b'\n' {
                        line += 1;
                    }
                    i += 1;
                }
            }
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
                continue;
            }
            b'/' if bytes.get(i + 1) == Some(&b'*') => {
                i += 2;
                while i + 1 < bytes.len() && !(bytes[i] == b'*' && bytes[i + 1] == b'/') {
                    if bytes[i] == b'\n' {
                        line += 1;
                    }
                    i += 1;
                }
                i += 1;
            }
            b'p' if text[i..].starts_with("phone")
                && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric() && bytes[i - 1] != b'_') =>
            {
                let rest = text[i + 5..].trim_start();
                if rest.starts_with(':') && !text[i + 5..].starts_with('s') {
                    lines.push(line);
                }
            }
            _ => {}
        }
        i += 1;
    }
    lines
}

/// The RON text of a script; the audio path is written relative to `dir` when it lies below it.
pub fn to_string(script: &PhonemeScript, dir: Option<&Path>) -> String {
    let mut s = script.clone();
    if let (Some(audio), Some(dir)) = (&script.audio, dir) {
        if let Ok(rel) = audio.strip_prefix(dir) {
            s.audio = Some(PathBuf::from(rel));
        }
    }
    let mut out = String::new();
    out.push_str(&format!(
        "PhonemeScript(\n    language: {},\n    alphabet: {:?},\n    audio: {},\n    phones: [\n",
        ron_string(&s.language),
        s.alphabet,
        match &s.audio {
            Some(a) => format!("Some({})", ron_string(&a.to_string_lossy())),
            None => "None".to_string(),
        }
    ));
    for p in &s.phones {
        out.push_str(&format!(
            "        (phone: {}, start: {:?}, end: {:?}),\n",
            ron_string(&p.phone),
            p.start,
            p.end
        ));
    }
    out.push_str("    ],\n)\n");
    out
}

fn ron_string(s: &str) -> String {
    ron::to_string(s).unwrap_or_else(|_| format!("{s:?}"))
}

/// Writes a script as RON to `path` (audio relative to the file's directory).
pub fn write(script: &PhonemeScript, path: &Path) -> Result<(), ScriptError> {
    let dir = path.parent().map(|d| {
        if d.as_os_str().is_empty() {
            Path::new(".")
        } else {
            d
        }
    });
    std::fs::write(path, to_string(script, dir)).map_err(|source| ScriptError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::super::alphabet::Alphabet;
    use super::super::script::Phone;
    use super::*;

    const TEXT: &str = r#"// a comment with phone: inside
PhonemeScript(language: "fr", alphabet: Sampa, audio: Some("bonjour.wav"),
  phones: [(phone: "_", start: 0.0, end: 0.10),
           (phone: "b", start: 0.10, end: 0.17),
           (phone: "o~", start: 0.17, end: 0.30)])
"#;

    #[test]
    fn reads_the_design_example() {
        let s = parse(Path::new("s.ron"), TEXT, &LoadOptions::default()).unwrap();
        assert_eq!(s.language, "fr");
        assert_eq!(s.alphabet, Alphabet::Sampa);
        assert_eq!(s.audio, Some(PathBuf::from("bonjour.wav")));
        assert_eq!(s.phones.len(), 3);
        assert_eq!(s.phones[2].phone, "o~");
        assert_eq!(phone_lines(TEXT), vec![3, 4, 5]);
    }

    #[test]
    fn round_trip() {
        let s = PhonemeScript {
            language: "en".into(),
            alphabet: Alphabet::Ipa,
            audio: Some(PathBuf::from("/data/x/a \"q\".wav")),
            phones: vec![
                Phone {
                    phone: "ʃ".into(),
                    start: 0.0,
                    end: 0.1 + 0.2,
                },
                Phone {
                    phone: "\\".into(),
                    start: 0.30000000000000004,
                    end: 1.0 / 3.0,
                },
            ],
        };
        let text = to_string(&s, Some(Path::new("/data")));
        let back = parse(Path::new("r.ron"), &text, &LoadOptions::default()).unwrap();
        assert_eq!(back.audio, Some(PathBuf::from("x/a \"q\".wav")));
        assert_eq!(back.phones, s.phones);
        assert_eq!(back.alphabet, s.alphabet);
    }

    #[test]
    fn errors_name_the_line() {
        let overlapping = TEXT.replace("start: 0.17", "start: 0.15");
        let e = parse(Path::new("s.ron"), &overlapping, &LoadOptions::default()).unwrap_err();
        assert!(matches!(e, ScriptError::Overlap { .. }), "{e}");
        assert!(e.to_string().starts_with("s.ron:5:"), "{e}");
        let broken = TEXT.replace("end: 0.17", "end: 0.1.7");
        let e = parse(Path::new("s.ron"), &broken, &LoadOptions::default()).unwrap_err();
        assert!(e.to_string().starts_with("s.ron:4:"), "{e}");
        let e = parse(
            Path::new("s.ron"),
            "File type = \"ooTextFile\"\n",
            &LoadOptions::default(),
        )
        .unwrap_err();
        assert!(matches!(e, ScriptError::NotFormat { .. }), "{e}");
    }
}
