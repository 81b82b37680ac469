//! Praat TextGrid files, long ("ooTextFile" with `name = value` lines) and short (bare values)
//! text forms, UTF-8 or UTF-16: the phones are read from one interval tier.
//!
//! Both forms are the same sequence of values — strings in double quotes (`""` inside is a
//! quote), numbers and the flags `<exists>`/`<absent>` — with the long form adding keys (`xmin =`),
//! indices (`item [1]:`) and `!` comments around them, which is how Praat itself reads them. So
//! the reader turns the text into those values, each with its line, and walks the grammar:
//! header strings, xmin, xmax, `<exists>`, tier count, then per tier its class, name, xmin, xmax,
//! count and `(xmin, xmax, text)` intervals or `(time, mark)` points.

use std::path::Path;

use super::script::{is_pause, script_of, At, LoadOptions, Phone, PhonemeScript, ScriptError};

#[derive(Clone, Debug, PartialEq)]
enum Value {
    Str(String),
    /// The number as written (parsed where a number is expected, so that a broken one is
    /// reported with what was expected).
    Num(String),
    Flag(bool),
}

#[derive(Clone, Debug)]
struct Token {
    value: Value,
    line: usize,
}

fn tokenize(path: &Path, text: &str) -> Result<Vec<Token>, ScriptError> {
    let mut tokens = Vec::new();
    let mut chars = text.char_indices().peekable();
    let mut line = 1;
    while let Some(&(i, c)) = chars.peek() {
        match c {
            '\n' => {
                line += 1;
                chars.next();
            }
            '"' => {
                let start_line = line;
                chars.next();
                let mut s = String::new();
                loop {
                    match chars.next() {
                        Some((_, '"')) => {
                            if matches!(chars.peek(), Some((_, '"'))) {
                                s.push('"');
                                chars.next();
                            } else {
                                break;
                            }
                        }
                        Some((_, ch)) => {
                            if ch == '\n' {
                                line += 1;
                            }
                            s.push(ch);
                        }
                        None => {
                            return Err(ScriptError::Syntax {
                                at: At::new(path, start_line),
                                message: "a string is not closed (missing `\"`)".into(),
                            })
                        }
                    }
                }
                tokens.push(Token {
                    value: Value::Str(s),
                    line: start_line,
                });
            }
            '!' => {
                // comment to the end of the line
                while let Some(&(_, ch)) = chars.peek() {
                    if ch == '\n' {
                        break;
                    }
                    chars.next();
                }
            }
            '[' => {
                // an index such as `item [1]:`
                for (_, ch) in chars.by_ref() {
                    if ch == ']' {
                        break;
                    }
                    if ch == '\n' {
                        line += 1;
                        break;
                    }
                }
            }
            '<' => {
                let rest = &text[i..];
                let end = rest.find('>').unwrap_or(rest.len());
                let word = &rest[..(end + 1).min(rest.len())];
                let flag = match word {
                    "<exists>" => true,
                    "<absent>" => false,
                    _ => {
                        return Err(ScriptError::Syntax {
                            at: At::new(path, line),
                            message: format!("unexpected `{word}` (expected <exists> or <absent>)"),
                        })
                    }
                };
                for _ in 0..word.chars().count() {
                    chars.next();
                }
                tokens.push(Token {
                    value: Value::Flag(flag),
                    line,
                });
            }
            c if c.is_ascii_digit() || c == '-' || c == '+' || c == '.' => {
                let mut s = String::new();
                while let Some(&(_, ch)) = chars.peek() {
                    if ch.is_whitespace() {
                        break;
                    }
                    s.push(ch);
                    chars.next();
                }
                tokens.push(Token {
                    value: Value::Num(s),
                    line,
                });
            }
            c if c.is_alphabetic() || c == '_' => {
                // a key such as `xmin`, `intervals:`, `tiers?`
                while let Some(&(_, ch)) = chars.peek() {
                    if ch.is_alphanumeric() || ch == '_' || ch == '?' || ch == ':' {
                        chars.next();
                    } else {
                        break;
                    }
                }
            }
            _ => {
                chars.next();
            }
        }
    }
    Ok(tokens)
}

struct Cursor<'a> {
    path: &'a Path,
    tokens: &'a [Token],
    pos: usize,
    last_line: usize,
}

impl<'a> Cursor<'a> {
    fn next(&mut self, what: &'static str) -> Result<&'a Token, ScriptError> {
        match self.tokens.get(self.pos) {
            Some(t) => {
                self.pos += 1;
                Ok(t)
            }
            None => Err(ScriptError::Syntax {
                at: At::new(self.path, self.last_line),
                message: format!("the file ends where {what} was expected"),
            }),
        }
    }

    fn number(&mut self, what: &'static str) -> Result<(f64, usize), ScriptError> {
        let t = self.next(what)?;
        match &t.value {
            Value::Num(s) => {
                let v = super::script::parse_number(s, At::new(self.path, t.line), what)?;
                Ok((v, t.line))
            }
            other => Err(ScriptError::Syntax {
                at: At::new(self.path, t.line),
                message: format!("expected {what}, found {}", describe(other)),
            }),
        }
    }

    fn count(&mut self, what: &'static str) -> Result<(usize, usize), ScriptError> {
        let (v, line) = self.number(what)?;
        if v < 0.0 || v.fract() != 0.0 || v > 1e8 {
            return Err(ScriptError::BadNumber {
                at: At::new(self.path, line),
                text: v.to_string(),
                expected: what,
            });
        }
        Ok((v as usize, line))
    }

    fn string(&mut self, what: &'static str) -> Result<(&'a str, usize), ScriptError> {
        let t = self.next(what)?;
        match &t.value {
            Value::Str(s) => Ok((s.as_str(), t.line)),
            other => Err(ScriptError::Syntax {
                at: At::new(self.path, t.line),
                message: format!("expected {what}, found {}", describe(other)),
            }),
        }
    }
}

fn describe(v: &Value) -> String {
    match v {
        Value::Str(s) => format!("the string \"{s}\""),
        Value::Num(s) => format!("the number {s}"),
        Value::Flag(true) => "<exists>".into(),
        Value::Flag(false) => "<absent>".into(),
    }
}

/// One tier of a TextGrid.
#[derive(Clone, Debug)]
pub struct Tier {
    pub name: String,
    /// True for an IntervalTier, false for a TextTier (points).
    pub intervals: bool,
    /// Line of the tier's class string.
    pub line: usize,
    /// Intervals (start, end, text, line); for a point tier (time, time, mark, line).
    pub items: Vec<(f64, f64, String, usize)>,
}

/// Reads every tier of a TextGrid's text.
pub fn read_tiers(path: &Path, text: &str) -> Result<Vec<Tier>, ScriptError> {
    let tokens = tokenize(path, text)?;
    let not_textgrid = |line: usize, found: String| ScriptError::NotFormat {
        at: At::new(path, line),
        expected: "a Praat TextGrid",
        found,
    };
    let first = tokens
        .first()
        .ok_or_else(|| not_textgrid(1, "the file has no values".into()))?;
    match &first.value {
        Value::Str(s) if s.starts_with("ooTextFile") => {}
        Value::Str(s) if s.starts_with("ooBinaryFile") => {
            return Err(not_textgrid(
                first.line,
                "it is a binary Praat file; save it as a text file".into(),
            ))
        }
        _ => {
            let (line, content) = text
                .lines()
                .enumerate()
                .find(|(_, l)| !l.trim().is_empty())
                .map_or((1, ""), |(i, l)| (i + 1, l.trim()));
            return Err(not_textgrid(
                line,
                format!(
                    "it starts with `{}` instead of File type = \"ooTextFile\"",
                    content.chars().take(40).collect::<String>()
                ),
            ));
        }
    }
    let mut cur = Cursor {
        path,
        tokens: &tokens,
        pos: 1,
        last_line: tokens.last().map_or(1, |t| t.line),
    };
    let (class, line) = cur.string("the object class \"TextGrid\"")?;
    if class != "TextGrid" {
        return Err(not_textgrid(
            line,
            format!("its object class is \"{class}\""),
        ));
    }
    cur.number("the TextGrid's xmin")?;
    cur.number("the TextGrid's xmax")?;
    let t = cur.next("<exists> or <absent>")?;
    let has_tiers = match t.value {
        Value::Flag(f) => f,
        ref other => {
            return Err(ScriptError::Syntax {
                at: At::new(path, t.line),
                message: format!("expected <exists> or <absent>, found {}", describe(other)),
            })
        }
    };
    if !has_tiers {
        return Ok(Vec::new());
    }
    let (n_tiers, _) = cur.count("the number of tiers")?;
    let mut tiers = Vec::new();
    for _ in 0..n_tiers {
        let (class, line) = cur.string("a tier class (\"IntervalTier\" or \"TextTier\")")?;
        let intervals = match class {
            "IntervalTier" => true,
            "TextTier" => false,
            other => {
                return Err(ScriptError::Syntax {
                    at: At::new(path, line),
                    message: format!(
                        "unknown tier class \"{other}\" (expected \"IntervalTier\" or \"TextTier\")"
                    ),
                })
            }
        };
        let (name, _) = cur.string("the tier name")?;
        cur.number("the tier's xmin")?;
        cur.number("the tier's xmax")?;
        let (n, _) = cur.count(if intervals {
            "the number of intervals"
        } else {
            "the number of points"
        })?;
        let mut items = Vec::with_capacity(n.min(100_000));
        for _ in 0..n {
            if intervals {
                let (a, line) = cur.number("an interval's xmin")?;
                let (b, _) = cur.number("an interval's xmax")?;
                let (s, _) = cur.string("an interval's text")?;
                items.push((a, b, s.to_string(), line));
            } else {
                let (a, line) = cur.number("a point's time")?;
                let (s, _) = cur.string("a point's mark")?;
                items.push((a, a, s.to_string(), line));
            }
        }
        tiers.push(Tier {
            name: name.to_string(),
            intervals,
            line,
            items,
        });
    }
    Ok(tiers)
}

/// Names a phone tier goes by in the tools that write TextGrids (Praat users, MAUS, the
/// Montreal Forced Aligner, EasyAlign, SPPAS).
fn is_phone_tier_name(name: &str) -> bool {
    let n = name.trim().to_lowercase();
    [
        "phones",
        "phone",
        "phonemes",
        "phoneme",
        "segments",
        "segment",
        "phon",
        "phonetic",
        "mau",
        "phonalign",
        "phonetisation",
        "phonetization",
    ]
    .contains(&n.as_str())
        || n.starts_with("phon")
        || n.starts_with("segment")
}

/// Chooses the tier: `wanted` by name (exact, then ignoring case), else the first named like
/// phones, else the only interval tier.
fn choose<'t>(
    path: &Path,
    tiers: &'t [Tier],
    wanted: Option<&str>,
) -> Result<&'t Tier, ScriptError> {
    let list = || {
        if tiers.is_empty() {
            "none".to_string()
        } else {
            tiers
                .iter()
                .map(|t| {
                    format!(
                        "\"{}\" ({})",
                        t.name,
                        if t.intervals { "intervals" } else { "points" }
                    )
                })
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    if let Some(name) = wanted {
        let tier = tiers
            .iter()
            .find(|t| t.name == name)
            .or_else(|| tiers.iter().find(|t| t.name.eq_ignore_ascii_case(name)))
            .ok_or_else(|| ScriptError::TierNotFound {
                path: path.to_path_buf(),
                name: name.to_string(),
                tiers: list(),
            })?;
        if !tier.intervals {
            return Err(ScriptError::NotIntervalTier {
                at: At::new(path, tier.line),
                name: tier.name.clone(),
            });
        }
        return Ok(tier);
    }
    let interval_tiers: Vec<&Tier> = tiers.iter().filter(|t| t.intervals).collect();
    if let Some(t) = interval_tiers.iter().find(|t| is_phone_tier_name(&t.name)) {
        return Ok(t);
    }
    match interval_tiers.len() {
        0 => Err(ScriptError::NoIntervalTier {
            path: path.to_path_buf(),
            tiers: list(),
        }),
        1 => Ok(interval_tiers[0]),
        _ => Err(ScriptError::AmbiguousTier {
            path: path.to_path_buf(),
            tiers: list(),
        }),
    }
}

/// Parses a TextGrid's text into a script (language and alphabet detected unless forced).
pub fn parse(path: &Path, text: &str, opts: &LoadOptions) -> Result<PhonemeScript, ScriptError> {
    let tiers = read_tiers(path, text)?;
    let tier = choose(path, &tiers, opts.tier.as_deref())?;
    if tier.items.iter().all(|(_, _, s, _)| is_pause(s)) {
        return Err(ScriptError::EmptyTier {
            at: At::new(path, tier.line),
            tier: tier.name.clone(),
        });
    }
    let mut phones = Vec::with_capacity(tier.items.len());
    let mut lines = Vec::with_capacity(tier.items.len());
    for (start, end, text, line) in &tier.items {
        let label = text.trim();
        phones.push(Phone {
            phone: if label.is_empty() {
                "_".to_string()
            } else {
                label.to_string()
            },
            start: *start,
            end: *end,
        });
        lines.push(*line);
    }
    script_of(path, phones, &lines, opts)
}

#[cfg(test)]
mod tests {
    use super::super::alphabet::Alphabet;
    use super::*;

    const LONG: &str = r#"File type = "ooTextFile"
Object class = "TextGrid"

xmin = 0 
xmax = 0.5 
tiers? <exists> 
size = 2 
item []: 
    item [1]:
        class = "IntervalTier" 
        name = "words" 
        xmin = 0 
        xmax = 0.5 
        intervals: size = 1 
        intervals [1]:
            xmin = 0 
            xmax = 0.5 
            text = "chou" 
    item [2]:
        class = "IntervalTier" 
        name = "phones" 
        xmin = 0 
        xmax = 0.5 
        intervals: size = 3 
        intervals [1]:
            xmin = 0 
            xmax = 0.1 
            text = "" 
        intervals [2]:
            xmin = 0.1 
            xmax = 0.25 
            text = "ʃ" 
        intervals [3]:
            xmin = 0.25 
            xmax = 0.5 
            text = "u" 
"#;

    const SHORT: &str = "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\n0\n0.5\n<exists>\n1\n\"IntervalTier\"\n\"seg\"\n0\n0.5\n3\n0\n0.1\n\"\"\n0.1\n0.25\n\"S\"\n0.25\n0.5\n\"u\"\n";

    #[test]
    fn long_and_short_forms_agree() {
        let o = LoadOptions::default();
        let a = parse(Path::new("l.TextGrid"), LONG, &o).unwrap();
        let b = parse(Path::new("s.TextGrid"), SHORT, &o).unwrap();
        assert_eq!(a.alphabet, Alphabet::Ipa);
        assert_eq!(b.alphabet, Alphabet::Sampa);
        assert_eq!(a.phones.len(), 3);
        assert_eq!(a.phones[0].phone, "_");
        assert_eq!(a.phones[1].phone, "ʃ");
        for (p, q) in a.phones.iter().zip(&b.phones) {
            assert_eq!((p.start, p.end), (q.start, q.end));
        }
    }

    #[test]
    fn tier_by_name() {
        let o = LoadOptions {
            tier: Some("WORDS".into()),
            ..Default::default()
        };
        let a = parse(Path::new("l.TextGrid"), LONG, &o).unwrap();
        assert_eq!(a.phones[0].phone, "chou");
        let o = LoadOptions {
            tier: Some("syllables".into()),
            ..Default::default()
        };
        let e = parse(Path::new("l.TextGrid"), LONG, &o).unwrap_err();
        assert!(matches!(e, ScriptError::TierNotFound { .. }), "{e}");
        assert!(e.to_string().contains("\"phones\""), "{e}");
    }

    #[test]
    fn bad_files_are_reported_with_lines() {
        let o = LoadOptions::default();
        let p = Path::new("g.TextGrid");
        let e = parse(p, &LONG.replace("xmax = 0.25", "xmax = 0.2x5"), &o).unwrap_err();
        assert!(matches!(e, ScriptError::BadNumber { .. }), "{e}");
        assert!(e.to_string().starts_with("g.TextGrid:31:"), "{e}");
        let e = parse(p, &LONG.replace("xmin = 0.25", "xmin = 0.2"), &o).unwrap_err();
        assert!(matches!(e, ScriptError::Overlap { .. }), "{e}");
        assert!(e.to_string().starts_with("g.TextGrid:34:"), "{e}");
        let e = parse(p, "0\n1\n2\n", &o).unwrap_err();
        assert!(matches!(e, ScriptError::NotFormat { .. }), "{e}");
        let e = parse(
            p,
            &SHORT.replace("\"S\"", "\"\"").replace("\"u\"", "\"\""),
            &o,
        )
        .unwrap_err();
        assert!(matches!(e, ScriptError::EmptyTier { .. }), "{e}");
        assert!(e.to_string().starts_with("g.TextGrid:8:"), "{e}");
        let points = "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n0\n1\n<exists>\n1\n\"TextTier\"\n\"events\"\n0\n1\n1\n0.5\n\"x\"\n";
        let e = parse(p, points, &o).unwrap_err();
        assert!(matches!(e, ScriptError::NoIntervalTier { .. }), "{e}");
        let e = parse(p, &SHORT[..SHORT.len() - 10], &o).unwrap_err();
        assert!(matches!(e, ScriptError::Syntax { .. }), "{e}");
    }
}

#[cfg(test)]
mod mfa_tests {
    use super::*;
    use crate::phonetics::alphabet::to_sampa;
    use crate::phonetics::Alphabet;

    /// What the Montreal Forced Aligner writes for English with its ARPABET models: a `words`
    /// tier and a `phones` tier, stress digits on the vowels, empty intervals for silence.
    const MFA_ARPABET: &str = "File type = \"ooTextFile\"\nObject class = \"TextGrid\"\n\nxmin = 0 \nxmax = 0.9 \ntiers? <exists> \nsize = 2 \nitem []: \n    item [1]:\n        class = \"IntervalTier\" \n        name = \"words\" \n        xmin = 0 \n        xmax = 0.9 \n        intervals: size = 2 \n        intervals [1]:\n            xmin = 0 \n            xmax = 0.5 \n            text = \"bob\" \n        intervals [2]:\n            xmin = 0.5 \n            xmax = 0.9 \n            text = \"\" \n    item [2]:\n        class = \"IntervalTier\" \n        name = \"phones\" \n        xmin = 0 \n        xmax = 0.9 \n        intervals: size = 5 \n        intervals [1]:\n            xmin = 0 \n            xmax = 0.1 \n            text = \"sil\" \n        intervals [2]:\n            xmin = 0.1 \n            xmax = 0.2 \n            text = \"B\" \n        intervals [3]:\n            xmin = 0.2 \n            xmax = 0.4 \n            text = \"AA1\" \n        intervals [4]:\n            xmin = 0.4 \n            xmax = 0.5 \n            text = \"B\" \n        intervals [5]:\n            xmin = 0.5 \n            xmax = 0.9 \n            text = \"sp\" \n";

    #[test]
    fn mfa_arpabet_textgrids_read_as_they_come() {
        let s = parse(
            Path::new("mfa.TextGrid"),
            MFA_ARPABET,
            &LoadOptions::default(),
        )
        .unwrap();
        assert_eq!(s.alphabet, Alphabet::Arpabet);
        assert_eq!(s.language, "en");
        let sampa: Vec<String> = s
            .phones
            .iter()
            .map(|p| to_sampa(&p.phone, s.alphabet, &s.language))
            .collect();
        assert!(sampa.contains(&"A:".to_string()), "{sampa:?}");
        assert_eq!(sampa.iter().filter(|p| *p == "b").count(), 2, "{sampa:?}");
    }

    #[test]
    fn mfa_ipa_phones_map_to_targets() {
        // The English MFA IPA set, as its dictionaries spell it.
        for (ipa, sampa) in [
            ("tʰ", "t"),
            ("aj", "aI"),
            ("ow", "@U"),
            ("ɾ", "4"),
            ("ʔ", "?"),
            ("ɚ", "@"),
            ("ɫ", "l"),
            ("ç", "C"),
        ] {
            assert_eq!(to_sampa(ipa, Alphabet::Ipa, "en"), sampa, "{ipa}");
        }
        let table = crate::phonetics::TargetTable::default_speaker();
        for s in ["4", "?", "C", "x"] {
            assert!(table.map.contains_key(s), "{s}");
        }
    }
}
