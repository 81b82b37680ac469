//! MBROLA `.pho` files: one phone per line, `PHONE DURATION_MS [POSITION_% PITCH_HZ]...`, `;`
//! starting a comment (whole line or the rest of one), `_` for a pause. A line that is only `#`
//! is MBROLA's flush command and carries no time. Phones follow each other from time 0.

use std::path::Path;

use super::script::{parse_number, script_of, At, LoadOptions, Phone, PhonemeScript, ScriptError};

/// Parses the text of a .pho file (language and alphabet detected unless forced).
pub fn parse(path: &Path, text: &str, opts: &LoadOptions) -> Result<PhonemeScript, ScriptError> {
    let mut phones = Vec::new();
    let mut lines = Vec::new();
    let mut t = 0.0f64;
    let mut seen_content = false;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split(';').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let mut fields = content.split_whitespace();
        let phone = fields.next().unwrap_or_default();
        let duration_text = fields.next();
        if phone == "#" && duration_text.is_none() {
            continue;
        }
        let first = !seen_content;
        seen_content = true;
        let at = || At::new(path, line);
        let not_pho = |found: String| ScriptError::NotFormat {
            at: at(),
            expected: "an MBROLA .pho file",
            found,
        };
        let Some(duration_text) = duration_text else {
            if first {
                return Err(not_pho(format!("the line `{content}` has no duration")));
            }
            return Err(ScriptError::Syntax {
                at: at(),
                message: format!("phone `{phone}` has no duration (expected `PHONE DURATION_MS [POSITION PITCH]...`)"),
            });
        };
        let ms = match parse_number(duration_text, at(), "a duration in milliseconds") {
            Ok(v) => v,
            Err(e) if first => {
                return Err(not_pho(format!(
                    "the line `{}` does not read as `PHONE DURATION_MS [POSITION PITCH]...` ({e})",
                    content.chars().take(40).collect::<String>()
                )))
            }
            Err(e) => return Err(e),
        };
        let pitch: Vec<&str> = fields.collect();
        if !pitch.len().is_multiple_of(2) {
            if first && phone.parse::<f64>().is_ok() {
                return Err(not_pho(format!(
                    "the line `{content}` reads as `START END LABEL`, a label file's line"
                )));
            }
            return Err(ScriptError::Syntax {
                at: at(),
                message: format!(
                    "phone `{phone}`: pitch targets come in pairs (position in %, pitch in Hz); found {} numbers",
                    pitch.len()
                ),
            });
        }
        for pair in pitch.chunks(2) {
            let pos = parse_number(pair[0], at(), "a pitch position in % (0 to 100)")?;
            let hz = parse_number(pair[1], at(), "a pitch in Hz")?;
            if !(0.0..=100.0).contains(&pos) {
                return Err(ScriptError::BadNumber {
                    at: at(),
                    text: pair[0].to_string(),
                    expected: "a pitch position in % (0 to 100)",
                });
            }
            if hz < 0.0 {
                return Err(ScriptError::BadNumber {
                    at: at(),
                    text: pair[1].to_string(),
                    expected: "a pitch in Hz (not negative)",
                });
            }
        }
        let end = t + ms / 1000.0;
        phones.push(Phone {
            phone: phone.to_string(),
            start: t,
            end,
        });
        lines.push(line);
        t = end;
    }
    script_of(path, phones, &lines, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_phones_pitch_and_comments() {
        let text = "; bonjour\n_ 100\nb 70 0 120 50 125\no~ 130 ; nasal\n#\nZ 80\nu 120 100 110\n";
        let s = parse(Path::new("b.pho"), text, &LoadOptions::default()).unwrap();
        let labels: Vec<&str> = s.phones.iter().map(|p| p.phone.as_str()).collect();
        assert_eq!(labels, ["_", "b", "o~", "Z", "u"]);
        assert!((s.phones[1].start - 0.1).abs() < 1e-12);
        assert!((s.duration() - 0.5).abs() < 1e-12);
        assert_eq!(s.language, "fr");
    }

    #[test]
    fn errors() {
        let p = Path::new("b.pho");
        let o = LoadOptions::default();
        let e = parse(p, "_ 100\nb 7O\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::BadNumber { .. }), "{e}");
        assert!(e.to_string().starts_with("b.pho:2:"), "{e}");
        let e = parse(p, "_ 100\nb 0\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::NonPositiveDuration { .. }), "{e}");
        let e = parse(p, "_ 100\nb -20\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::NonPositiveDuration { .. }), "{e}");
        let e = parse(p, "_ 100\nb 20 50\n", &o).unwrap_err();
        assert!(e.to_string().starts_with("b.pho:2:"), "{e}");
        let e = parse(p, "File type = \"ooTextFile\"\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::NotFormat { .. }), "{e}");
        let e = parse(p, "0 1000000 a\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::NotFormat { .. }), "{e}");
        let e = parse(p, "_ 100\na 100 50\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::Syntax { .. }), "{e}");
    }
}
