//! The timed phoneme script every reader produces ([`PhonemeScript`]), the errors they report
//! ([`ScriptError`], always with the file and, where there is one, the line), the checks every
//! format shares (sorted, non-overlapping intervals of positive duration) and [`load_script`],
//! which picks the reader from the file's extension.
//!
//! This module and the readers only use `serde`, `ron`, `thiserror` and `log`, and refer to each
//! other through `super::`, so that `fuzz/` can compile them on their own (without the renderer's
//! dependencies).

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::alphabet::{self, Alphabet};

/// One timed phone. `phone` is the label as the file spells it (in the script's alphabet); an
/// empty label, `_`, `#`, `sil`, `sp` or `pau` is a pause (see [`is_pause`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Phone {
    pub phone: String,
    /// Start time in seconds.
    pub start: f64,
    /// End time in seconds (> start).
    pub end: f64,
}

impl Phone {
    pub fn duration(&self) -> f64 {
        self.end - self.start
    }

    pub fn centre(&self) -> f64 {
        0.5 * (self.start + self.end)
    }

    pub fn is_pause(&self) -> bool {
        is_pause(&self.phone)
    }
}

/// A timed phoneme script: the native form (docs/ARCHITECTURE.md, "Phoneme script"), whatever file it
/// was read from. Phones are sorted, do not overlap and have positive durations; gaps between
/// them are pauses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhonemeScript {
    /// ISO 639-1 code, "fr" or "en" (others are kept but use the French/English tables).
    pub language: String,
    pub alphabet: Alphabet,
    /// The sound that goes with the script; resolved relative to the script file on reading.
    #[serde(default)]
    pub audio: Option<PathBuf>,
    pub phones: Vec<Phone>,
}

impl PhonemeScript {
    /// End of the last phone, in seconds (the script starts at time 0).
    pub fn duration(&self) -> f64 {
        self.phones.last().map_or(0.0, |p| p.end)
    }
}

/// What a reader is told besides the file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadOptions {
    /// TextGrid tier to read (default: the first tier named like phones/phonemes/segments, else
    /// the only interval tier).
    pub tier: Option<String>,
    /// Force the alphabet instead of detecting it from the labels.
    pub alphabet: Option<Alphabet>,
    /// Force the language ("fr", "en") instead of detecting it from the labels.
    pub language: Option<String>,
}

/// The formats [`load_script`] reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScriptFormat {
    /// The native RON form (`.ron`).
    Ron,
    /// Praat TextGrid, long or short text form, UTF-8 or UTF-16 (`.TextGrid`).
    TextGrid,
    /// MBROLA `.pho`.
    Pho,
    /// HTK/HTS label file (`.lab`).
    Lab,
}

impl ScriptFormat {
    /// The format a file's extension names (case-insensitive).
    pub fn from_path(path: &Path) -> Option<ScriptFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "ron" => Some(ScriptFormat::Ron),
            "textgrid" => Some(ScriptFormat::TextGrid),
            "pho" => Some(ScriptFormat::Pho),
            "lab" => Some(ScriptFormat::Lab),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ScriptFormat::Ron => "a RON phoneme script",
            ScriptFormat::TextGrid => "a Praat TextGrid",
            ScriptFormat::Pho => "an MBROLA .pho file",
            ScriptFormat::Lab => "an HTK/HTS .lab file",
        }
    }
}

/// A place in a file, printed `file:line` (line 0 = the file as a whole).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct At {
    pub path: PathBuf,
    pub line: usize,
}

impl At {
    pub fn new(path: &Path, line: usize) -> At {
        At {
            path: path.to_path_buf(),
            line,
        }
    }
}

impl fmt::Display for At {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}", self.path.display())
        } else {
            write!(f, "{}:{}", self.path.display(), self.line)
        }
    }
}

/// Everything that can be wrong with a phoneme script file.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: unknown script format: expected a file ending in .ron, .TextGrid, .pho or .lab", path.display())]
    UnknownFormat { path: PathBuf },
    #[error("{at}: this is not {expected}: {found}")]
    NotFormat {
        at: At,
        expected: &'static str,
        found: String,
    },
    #[error("{at}: text is neither UTF-8 nor UTF-16: {message}")]
    Encoding { at: At, message: String },
    #[error("{at}: `{text}` is not a finite number (expected {expected})")]
    BadNumber {
        at: At,
        text: String,
        expected: &'static str,
    },
    #[error("{at}: {message}")]
    Syntax { at: At, message: String },
    #[error("{at}: phone `{phone}` has duration {duration} s; durations must be positive")]
    NonPositiveDuration {
        at: At,
        phone: String,
        duration: f64,
    },
    #[error("{at}: phone `{phone}` starts at {start} s, before time 0")]
    NegativeTime { at: At, phone: String, start: f64 },
    #[error("{at}: phone `{phone}` starts at {start} s, before the previous one ends ({previous_end} s): intervals overlap")]
    Overlap {
        at: At,
        phone: String,
        start: f64,
        previous_end: f64,
    },
    #[error("{at}: phone `{phone}` starts at {start} s, before the previous one starts ({previous_start} s): intervals are not sorted by time")]
    Unsorted {
        at: At,
        phone: String,
        start: f64,
        previous_start: f64,
    },
    #[error("{at}: tier `{tier}` is empty (no interval has a label)")]
    EmptyTier { at: At, tier: String },
    #[error("{}: the TextGrid has no interval tier (tiers: {tiers})", path.display())]
    NoIntervalTier { path: PathBuf, tiers: String },
    #[error("{}: no tier named `{name}` (tiers: {tiers})", path.display())]
    TierNotFound {
        path: PathBuf,
        name: String,
        tiers: String,
    },
    #[error("{at}: tier `{name}` is a point tier; phones need an interval tier")]
    NotIntervalTier { at: At, name: String },
    #[error("{}: several interval tiers and none is named like phones/phonemes/segments (tiers: {tiers}); choose one with --tier", path.display())]
    AmbiguousTier { path: PathBuf, tiers: String },
    #[error("{}: the labels mix IPA and SAMPA symbols ({examples}); say which with --alphabet sampa|ipa", path.display())]
    AmbiguousAlphabet { path: PathBuf, examples: String },
    #[error("{}: the script has no phones", path.display())]
    NoPhones { path: PathBuf },
}

impl ScriptError {
    /// Where the error is, when it is tied to a line.
    pub fn at(&self) -> Option<&At> {
        match self {
            ScriptError::NotFormat { at, .. }
            | ScriptError::Encoding { at, .. }
            | ScriptError::BadNumber { at, .. }
            | ScriptError::Syntax { at, .. }
            | ScriptError::NonPositiveDuration { at, .. }
            | ScriptError::NegativeTime { at, .. }
            | ScriptError::Overlap { at, .. }
            | ScriptError::Unsorted { at, .. }
            | ScriptError::EmptyTier { at, .. }
            | ScriptError::NotIntervalTier { at, .. } => Some(at),
            _ => None,
        }
    }
}

/// True for the labels that mean silence: empty, `_`, `#`, `sil`, `sp`, `pau` (any case), and
/// the `<p:>`/`<sil>` pauses of forced aligners (MAUS, Montreal Forced Aligner).
pub fn is_pause(label: &str) -> bool {
    let l = label.trim();
    l.is_empty()
        || l == "_"
        || l == "#"
        || l == "__"
        || ["sil", "sp", "pau", "<p:>", "<p>", "<sil>", "sil0", "spn"]
            .iter()
            .any(|p| l.eq_ignore_ascii_case(p))
}

/// Tolerance on interval boundaries, in seconds: tools write times with limited precision.
const TIME_EPS: f64 = 1e-9;

/// Checks what every format requires of its phones: times ≥ 0, positive durations, sorted and
/// not overlapping. `lines[i]` is the line phone `i` came from.
pub fn validate(path: &Path, phones: &[Phone], lines: &[usize]) -> Result<(), ScriptError> {
    let mut previous: Option<&Phone> = None;
    for (i, p) in phones.iter().enumerate() {
        let at = At::new(path, lines.get(i).copied().unwrap_or(0));
        if !(p.start.is_finite() && p.end.is_finite()) {
            return Err(ScriptError::BadNumber {
                at,
                text: format!("{} .. {}", p.start, p.end),
                expected: "finite times",
            });
        }
        if p.start < -TIME_EPS {
            return Err(ScriptError::NegativeTime {
                at,
                phone: p.phone.clone(),
                start: p.start,
            });
        }
        if p.end - p.start <= 0.0 {
            return Err(ScriptError::NonPositiveDuration {
                at,
                phone: p.phone.clone(),
                duration: p.end - p.start,
            });
        }
        if let Some(q) = previous {
            if p.start < q.start {
                return Err(ScriptError::Unsorted {
                    at,
                    phone: p.phone.clone(),
                    start: p.start,
                    previous_start: q.start,
                });
            }
            if p.start < q.end - TIME_EPS {
                return Err(ScriptError::Overlap {
                    at,
                    phone: p.phone.clone(),
                    start: p.start,
                    previous_end: q.end,
                });
            }
        }
        previous = Some(p);
    }
    Ok(())
}

/// The script of phones read from a file with no sound of its own: checked ([`validate`], `lines`
/// the line of each phone), its alphabet and language settled.
pub fn script_of(
    path: &Path,
    phones: Vec<Phone>,
    lines: &[usize],
    opts: &LoadOptions,
) -> Result<PhonemeScript, ScriptError> {
    validate(path, &phones, lines)?;
    let (alphabet, language) = settle_alphabet_and_language(path, &phones, opts)?;
    Ok(PhonemeScript {
        language,
        alphabet,
        audio: None,
        phones,
    })
}

/// Decides the alphabet (forced, else detected from the labels) and the language (forced, else
/// detected, else French) of phones read from a file that does not say.
pub fn settle_alphabet_and_language(
    path: &Path,
    phones: &[Phone],
    opts: &LoadOptions,
) -> Result<(Alphabet, String), ScriptError> {
    let labels: Vec<&str> = phones.iter().map(|p| p.phone.as_str()).collect();
    let alphabet = match opts.alphabet {
        Some(a) => a,
        None => alphabet::detect(&labels).map_err(|examples| ScriptError::AmbiguousAlphabet {
            path: path.to_path_buf(),
            examples,
        })?,
    };
    let language = match &opts.language {
        Some(l) => l.clone(),
        None => alphabet::detect_language(&labels, alphabet)
            .unwrap_or("fr")
            .to_string(),
    };
    Ok((alphabet, language))
}

/// Reads a whole file as text: UTF-8 (with or without BOM) or UTF-16 LE/BE (with BOM, or
/// recognised by its zero bytes).
pub fn decode_text(path: &Path, bytes: &[u8]) -> Result<String, ScriptError> {
    let bad = |message: String| ScriptError::Encoding {
        at: At::new(path, 0),
        message,
    };
    let utf16 = |body: &[u8], little: bool| -> Result<String, ScriptError> {
        if !body.len().is_multiple_of(2) {
            return Err(bad("UTF-16 text with an odd number of bytes".into()));
        }
        let units: Vec<u16> = body
            .chunks_exact(2)
            .map(|c| {
                if little {
                    u16::from_le_bytes([c[0], c[1]])
                } else {
                    u16::from_be_bytes([c[0], c[1]])
                }
            })
            .collect();
        String::from_utf16(&units).map_err(|e| bad(format!("invalid UTF-16: {e}")))
    };
    if let Some(rest) = bytes.strip_prefix(&[0xEF, 0xBB, 0xBF]) {
        return std::str::from_utf8(rest)
            .map(str::to_string)
            .map_err(|e| bad(format!("invalid UTF-8 after the BOM: {e}")));
    }
    if let Some(rest) = bytes.strip_prefix(&[0xFF, 0xFE]) {
        return utf16(rest, true);
    }
    if let Some(rest) = bytes.strip_prefix(&[0xFE, 0xFF]) {
        return utf16(rest, false);
    }
    // UTF-16 without a BOM: ASCII-heavy text has a zero in every other byte.
    if bytes.len() >= 4 && bytes.len().is_multiple_of(2) {
        let even_zero = bytes.iter().step_by(2).filter(|b| **b == 0).count();
        let odd_zero = bytes.iter().skip(1).step_by(2).filter(|b| **b == 0).count();
        let half = bytes.len() / 2;
        if odd_zero * 10 >= half * 9 && even_zero == 0 {
            return utf16(bytes, true);
        }
        if even_zero * 10 >= half * 9 && odd_zero == 0 {
            return utf16(bytes, false);
        }
    }
    match std::str::from_utf8(bytes) {
        Ok(s) => Ok(s.to_string()),
        Err(e) => Err(ScriptError::Encoding {
            at: At::new(path, line_of_offset(bytes, e.valid_up_to())),
            message: format!("invalid UTF-8: {e}"),
        }),
    }
}

fn line_of_offset(bytes: &[u8], offset: usize) -> usize {
    1 + bytes[..offset.min(bytes.len())]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
}

/// Parses a number of a text format, rejecting NaN and infinities.
pub fn parse_number(text: &str, at: At, expected: &'static str) -> Result<f64, ScriptError> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(ScriptError::BadNumber {
            at,
            text: text.to_string(),
            expected,
        }),
    }
}

/// Reads a phoneme script, choosing the reader from the extension (.ron, .TextGrid, .pho,
/// .lab); the audio path inside a RON script is resolved relative to the file, and a script
/// that names none gets the `.wav` of the same name beside it, if there is one.
pub fn load_script(path: &Path, opts: &LoadOptions) -> Result<PhonemeScript, ScriptError> {
    let format = ScriptFormat::from_path(path).ok_or_else(|| ScriptError::UnknownFormat {
        path: path.to_path_buf(),
    })?;
    let bytes = std::fs::read(path).map_err(|source| ScriptError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut script = parse_bytes(format, path, &bytes, opts)?;
    let dir = path.parent().unwrap_or(Path::new(""));
    match &script.audio {
        Some(audio) if audio.is_relative() => script.audio = Some(dir.join(audio)),
        Some(_) => {}
        None => {
            // TextGrids, .pho and .lab files name no sound; aligners and Praat keep it beside
            // the labels under the same name.
            let wav = path.with_extension("wav");
            if wav.is_file() {
                script.audio = Some(wav);
            }
        }
    }
    Ok(script)
}

/// Parses the bytes of a script file of a known format; `path` is only used in messages.
/// Audio paths are left as written.
pub fn parse_bytes(
    format: ScriptFormat,
    path: &Path,
    bytes: &[u8],
    opts: &LoadOptions,
) -> Result<PhonemeScript, ScriptError> {
    let text = decode_text(path, bytes)?;
    let script = match format {
        ScriptFormat::Ron => super::ron_script::parse(path, &text, opts)?,
        ScriptFormat::TextGrid => super::textgrid::parse(path, &text, opts)?,
        ScriptFormat::Pho => super::pho::parse(path, &text, opts)?,
        ScriptFormat::Lab => super::lab::parse(path, &text, opts)?,
    };
    if script.phones.is_empty() {
        return Err(ScriptError::NoPhones {
            path: path.to_path_buf(),
        });
    }
    Ok(script)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ph(phone: &str, start: f64, end: f64) -> Phone {
        Phone {
            phone: phone.into(),
            start,
            end,
        }
    }

    #[test]
    fn pauses_are_recognised() {
        for p in ["", " ", "_", "#", "sil", "SIL", "sp", "pau", "<p:>"] {
            assert!(is_pause(p), "{p:?}");
        }
        for p in ["a", "s", "p", "S"] {
            assert!(!is_pause(p), "{p:?}");
        }
    }

    #[test]
    fn validation_names_the_line() {
        let path = Path::new("x.lab");
        let ok = [ph("a", 0.0, 0.1), ph("b", 0.1, 0.2)];
        assert!(validate(path, &ok, &[1, 2]).is_ok());
        let e = validate(path, &[ph("a", 0.0, 0.1), ph("b", 0.05, 0.2)], &[3, 7]).unwrap_err();
        assert!(matches!(e, ScriptError::Overlap { .. }), "{e}");
        assert_eq!(e.at().unwrap().line, 7);
        assert!(e.to_string().starts_with("x.lab:7:"), "{e}");
        let e = validate(path, &[ph("a", 0.2, 0.3), ph("b", 0.0, 0.1)], &[1, 2]).unwrap_err();
        assert!(matches!(e, ScriptError::Unsorted { .. }), "{e}");
        let e = validate(path, &[ph("a", 0.2, 0.2)], &[4]).unwrap_err();
        assert!(matches!(e, ScriptError::NonPositiveDuration { .. }), "{e}");
        let e = validate(path, &[ph("a", 0.3, 0.2)], &[4]).unwrap_err();
        assert!(matches!(e, ScriptError::NonPositiveDuration { .. }), "{e}");
        let e = validate(path, &[ph("a", -0.3, 0.2)], &[4]).unwrap_err();
        assert!(matches!(e, ScriptError::NegativeTime { .. }), "{e}");
    }

    #[test]
    fn utf16_is_decoded_with_and_without_bom() {
        let text = "File type = \"ooTextFile\"\n\"ʃ\"";
        let mut le = vec![0xFF, 0xFE];
        let mut be = vec![0xFE, 0xFF];
        let mut le_nobom = Vec::new();
        for u in text.encode_utf16() {
            le.extend_from_slice(&u.to_le_bytes());
            le_nobom.extend_from_slice(&u.to_le_bytes());
            be.extend_from_slice(&u.to_be_bytes());
        }
        let p = Path::new("t");
        assert_eq!(decode_text(p, &le).unwrap(), text);
        assert_eq!(decode_text(p, &be).unwrap(), text);
        assert_eq!(decode_text(p, &le_nobom).unwrap(), text);
        let mut bom8 = vec![0xEF, 0xBB, 0xBF];
        bom8.extend_from_slice(text.as_bytes());
        assert_eq!(decode_text(p, &bom8).unwrap(), text);
        let e = decode_text(p, b"ab\ncd\xff\n").unwrap_err();
        assert!(e.to_string().starts_with("t:2:"), "{e}");
    }
}
