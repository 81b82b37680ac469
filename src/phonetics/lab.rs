//! HTK/HTS label files (`.lab`): `START END LABEL [SCORE] [WORD...]` per line, times as integers
//! in units of 100 ns. HTS full-context labels (`x^sil-b+o=Z@...`) are reduced to their current
//! phone (between `-` and `+`). Times written with a decimal point are taken as seconds (the
//! `.lab` of WaveSurfer and of several aligners). A master label file's `#!MLF!#`, `"file"` and
//! `.` lines are skipped; only the first level of a multi-level label (`///`) is read. Gaps
//! between labels are pauses.

use std::path::Path;

use super::script::{parse_number, script_of, At, LoadOptions, Phone, PhonemeScript, ScriptError};

/// HTK time units per second (100 ns each); dividing keeps 2000000 → 0.2 exact.
const HTK_PER_SECOND: f64 = 1e7;

/// The current phone of an HTS full-context label, or the label itself.
pub fn current_phone(label: &str) -> &str {
    if let (Some(minus), Some(plus)) = (label.find('-'), label.find('+')) {
        if minus < plus && label.contains('^') {
            return &label[minus + 1..plus];
        }
    }
    label
}

/// Parses the text of a .lab file (language and alphabet detected unless forced).
pub fn parse(path: &Path, text: &str, opts: &LoadOptions) -> Result<PhonemeScript, ScriptError> {
    let mut rows: Vec<(&str, &str, &str, usize)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.trim();
        if content.is_empty() || content == "#!MLF!#" || content == "." || content.starts_with('"')
        {
            continue;
        }
        if content == "///" {
            break;
        }
        let fields: Vec<&str> = content.split_whitespace().collect();
        let at = At::new(path, line);
        if fields.len() < 3 {
            if rows.is_empty() {
                return Err(ScriptError::NotFormat {
                    at,
                    expected: "an HTK/HTS .lab file",
                    found: format!(
                        "the line `{}` is not `START END LABEL`",
                        content.chars().take(40).collect::<String>()
                    ),
                });
            }
            return Err(ScriptError::Syntax {
                at,
                message: format!("`{content}` is not `START END LABEL` (times in 100 ns units)"),
            });
        }
        if rows.is_empty()
            && (fields[0].parse::<f64>().is_err() || fields[1].parse::<f64>().is_err())
        {
            // A first line that does not start with two numbers: another format altogether
            // (a broken number further down is reported as such).
            let numeric_start = fields[0]
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_digit() || c == '-' || c == '.');
            if !numeric_start {
                return Err(ScriptError::NotFormat {
                    at,
                    expected: "an HTK/HTS .lab file",
                    found: format!(
                        "the line `{}` does not start with two times",
                        content.chars().take(40).collect::<String>()
                    ),
                });
            }
        }
        rows.push((fields[0], fields[1], fields[2], line));
    }
    let seconds = rows.iter().any(|(a, b, _, _)| {
        a.contains('.') || b.contains('.') || a.contains('e') || b.contains('e')
    });
    let per_second = if seconds { 1.0 } else { HTK_PER_SECOND };
    let expected = if seconds {
        "a time in seconds"
    } else {
        "a time in 100 ns units"
    };
    let mut phones = Vec::with_capacity(rows.len());
    let mut lines = Vec::with_capacity(rows.len());
    for (a, b, label, line) in rows {
        let start = parse_number(a, At::new(path, line), expected)? / per_second;
        let end = parse_number(b, At::new(path, line), expected)? / per_second;
        phones.push(Phone {
            phone: current_phone(label).to_string(),
            start,
            end,
        });
        lines.push(line);
    }
    script_of(path, phones, &lines, opts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn htk_units_extra_columns_and_full_context() {
        let text =
            "0 1000000 sil\n1000000 1700000 b -52.3 bonjour\n1700000 3000000 x^sil-o~+Z=u@1_2\n";
        let s = parse(Path::new("a.lab"), text, &LoadOptions::default()).unwrap();
        let labels: Vec<&str> = s.phones.iter().map(|p| p.phone.as_str()).collect();
        assert_eq!(labels, ["sil", "b", "o~"]);
        assert!((s.phones[1].start - 0.1).abs() < 1e-12);
        assert!((s.duration() - 0.3).abs() < 1e-12);
    }

    #[test]
    fn seconds_and_mlf() {
        let text = "#!MLF!#\n\"*/a.lab\"\n0.0 0.1 sil\n0.1 0.2 a\n.\n";
        let s = parse(Path::new("a.lab"), text, &LoadOptions::default()).unwrap();
        assert_eq!(s.phones.len(), 2);
        assert!((s.phones[1].end - 0.2).abs() < 1e-12);
    }

    #[test]
    fn errors() {
        let p = Path::new("a.lab");
        let o = LoadOptions::default();
        let e = parse(p, "0 100 a\n100 1x0 b\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::BadNumber { .. }), "{e}");
        assert!(e.to_string().starts_with("a.lab:2:"), "{e}");
        let e = parse(p, "0 100 a\n50 150 b\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::Overlap { .. }), "{e}");
        let e = parse(p, "200 300 a\n0 100 b\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::Unsorted { .. }), "{e}");
        let e = parse(p, "0 100 a\n100 100 b\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::NonPositiveDuration { .. }), "{e}");
        let e = parse(p, "_ 100\nb 70\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::NotFormat { .. }), "{e}");
        let e = parse(p, "File type = \"ooTextFile\"\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::NotFormat { .. }), "{e}");
        let e = parse(p, "0 100 a\n100\n", &o).unwrap_err();
        assert!(e.to_string().starts_with("a.lab:2:"), "{e}");
    }
}
