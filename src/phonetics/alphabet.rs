//! Phonetic alphabets: SAMPA (the project's internal spelling, ASCII) and IPA (Unicode), for
//! French and English; converting IPA labels to SAMPA, and detecting which alphabet and which
//! language a list of labels is written in.
//!
//! SAMPA is ASCII and IPA never uses capital letters or digits, so a label with a non-ASCII
//! character is IPA, a label with a capital, a digit or one of `@ { } ~ :` is SAMPA, and a script
//! whose labels are all lower-case ASCII (`a`, `p`, `s`…) means the same in both.

use serde::{Deserialize, Serialize};

/// The alphabet a script's labels are written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Alphabet {
    Sampa,
    Ipa,
    /// CMU ARPABET, as the Montreal Forced Aligner's English models write it (`AA1`, `B`,
    /// `CH`…, stress digits allowed on vowels).
    Arpabet,
}

impl std::str::FromStr for Alphabet {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "sampa" | "x-sampa" | "xsampa" => Ok(Alphabet::Sampa),
            "ipa" => Ok(Alphabet::Ipa),
            "arpabet" | "cmu" => Ok(Alphabet::Arpabet),
            _ => Err(format!(
                "unknown alphabet `{s}`: expected sampa, ipa or arpabet"
            )),
        }
    }
}

/// IPA sequences and their SAMPA spelling, longest first where one is a prefix of another.
/// French SAMPA for French sounds (R for ʁ, nasal vowels with `~`), English SAMPA (length `:`,
/// diphthongs as two symbols) for English ones.
const IPA_TO_SAMPA: &[(&str, &str)] = &[
    // affricates, with and without the tie bar
    ("t\u{361}ʃ", "tS"),
    ("d\u{361}ʒ", "dZ"),
    ("t\u{35c}ʃ", "tS"),
    ("d\u{35c}ʒ", "dZ"),
    ("tʃ", "tS"),
    ("dʒ", "dZ"),
    ("ʧ", "tS"),
    ("ʤ", "dZ"),
    // English diphthongs
    ("eɪ", "eI"),
    ("aɪ", "aI"),
    ("ɔɪ", "OI"),
    ("əʊ", "@U"),
    ("oʊ", "@U"),
    ("aʊ", "aU"),
    ("ɪə", "I@"),
    ("eə", "e@"),
    ("ɛə", "e@"),
    ("ʊə", "U@"),
    // the Montreal Forced Aligner's English diphthongs
    ("aj", "aI"),
    ("ej", "eI"),
    ("ɔj", "OI"),
    ("aw", "aU"),
    ("ow", "@U"),
    // French nasal vowels (combining tilde), and precomposed forms
    ("ɛ\u{303}", "e~"),
    ("ɑ\u{303}", "a~"),
    ("ɔ\u{303}", "o~"),
    ("œ\u{303}", "9~"),
    ("a\u{303}", "a~"),
    ("o\u{303}", "o~"),
    ("e\u{303}", "e~"),
    ("ã", "a~"),
    ("õ", "o~"),
    ("ẽ", "e~"),
    // vowels
    ("i", "i"),
    ("e", "e"),
    ("ɛ", "E"),
    ("a", "a"),
    ("ɑ", "A"),
    ("ɔ", "O"),
    ("o", "o"),
    ("u", "u"),
    ("y", "y"),
    ("ø", "2"),
    ("œ", "9"),
    ("ə", "@"),
    ("ɪ", "I"),
    ("æ", "{"),
    ("ɒ", "Q"),
    ("ʌ", "V"),
    ("ʊ", "U"),
    ("ɜ", "3"),
    ("ɝ", "3:"),
    ("ɚ", "@"),
    ("ɐ", "6"),
    // length
    ("ː", ":"),
    ("ˑ", ""),
    // glides
    ("j", "j"),
    ("w", "w"),
    ("ɥ", "H"),
    // consonants
    ("p", "p"),
    ("b", "b"),
    ("t", "t"),
    ("d", "d"),
    ("k", "k"),
    ("g", "g"),
    ("ɡ", "g"),
    ("f", "f"),
    ("v", "v"),
    ("θ", "T"),
    ("ð", "D"),
    ("s", "s"),
    ("z", "z"),
    ("ʃ", "S"),
    ("ʒ", "Z"),
    ("h", "h"),
    ("m", "m"),
    ("n", "n"),
    ("ɲ", "J"),
    ("ŋ", "N"),
    ("l", "l"),
    ("ʁ", "R"),
    ("ʀ", "R"),
    ("ɹ", "r"),
    ("r", "r"),
    ("ɾ", "4"),
    ("ʔ", "?"),
    ("x", "x"),
    ("ç", "C"),
    ("ɫ", "l"),
    ("ʉ", "u"),
    ("ʋ", "v"),
    // marks that carry no articulatory target here: stress, syllabicity, tie bars, and the
    // secondary articulations aligners write (aspiration, palatalisation, labialisation,
    // voicelessness, dental), which do not change a phoneme's lips and jaw enough to matter
    ("ʰ", ""),
    ("ʲ", ""),
    ("ʷ", ""),
    ("ˠ", ""),
    ("\u{325}", ""),
    ("\u{30a}", ""),
    ("\u{32a}", ""),
    ("\u{31a}", ""),
    ("ˈ", ""),
    ("ˌ", ""),
    ("\u{329}", ""),
    ("\u{30d}", ""),
    ("\u{361}", ""),
    ("\u{35c}", ""),
];

/// ARPABET (CMU dictionary, stress digits removed) and the English SAMPA of each symbol.
const ARPABET_TO_SAMPA: &[(&str, &str)] = &[
    ("AA", "A:"),
    ("AE", "{"),
    ("AH", "V"),
    ("AO", "O:"),
    ("AW", "aU"),
    ("AX", "@"),
    ("AXR", "@"),
    ("AY", "aI"),
    ("EH", "e"),
    ("ER", "3:"),
    ("EY", "eI"),
    ("IH", "I"),
    ("IX", "I"),
    ("IY", "i:"),
    ("OW", "@U"),
    ("OY", "OI"),
    ("UH", "U"),
    ("UW", "u:"),
    ("UX", "u:"),
    ("B", "b"),
    ("CH", "tS"),
    ("D", "d"),
    ("DH", "D"),
    ("DX", "4"),
    ("EL", "l"),
    ("EM", "m"),
    ("EN", "n"),
    ("F", "f"),
    ("G", "g"),
    ("HH", "h"),
    ("JH", "dZ"),
    ("K", "k"),
    ("L", "l"),
    ("M", "m"),
    ("N", "n"),
    ("NG", "N"),
    ("NX", "N"),
    ("P", "p"),
    ("Q", "?"),
    ("R", "r"),
    ("S", "s"),
    ("SH", "S"),
    ("T", "t"),
    ("TH", "T"),
    ("V", "v"),
    ("W", "w"),
    ("WH", "w"),
    ("Y", "j"),
    ("Z", "z"),
    ("ZH", "Z"),
];

/// An ARPABET symbol's SAMPA, with its stress digit (0, 1, 2) removed; `None` if it is not one.
pub fn arpabet_to_sampa(label: &str) -> Option<&'static str> {
    let l = label.trim();
    let base = l.strip_suffix(['0', '1', '2']).unwrap_or(l);
    let upper = base.to_ascii_uppercase();
    if base != upper {
        return None;
    }
    ARPABET_TO_SAMPA
        .iter()
        .find(|(a, _)| *a == upper)
        .map(|(_, s)| *s)
}

/// The SAMPA spelling of a label written in `alphabet`, for a script in `language` (ISO 639-1;
/// an IPA phone whose spelling differs between languages takes the language's, see
/// [`ipa_phone_to_sampa`]). IPA characters without a SAMPA equivalent are kept as they are (the
/// target lookup then reports them as unknown).
pub fn to_sampa(label: &str, alphabet: Alphabet, language: &str) -> String {
    let label = label.trim();
    match alphabet {
        Alphabet::Ipa if language_spelling(label, language).is_some() => {
            language_spelling(label, language)
                .unwrap_or_default()
                .to_string()
        }
        Alphabet::Sampa => label.to_string(),
        Alphabet::Arpabet => {
            arpabet_to_sampa(label).map_or_else(|| label.to_string(), str::to_string)
        }
        Alphabet::Ipa => {
            let mut out = String::new();
            let mut rest = label;
            'outer: while !rest.is_empty() {
                for (ipa, sampa) in IPA_TO_SAMPA {
                    if let Some(r) = rest.strip_prefix(ipa) {
                        out.push_str(sampa);
                        rest = r;
                        continue 'outer;
                    }
                }
                let c = rest.chars().next().unwrap_or(' ');
                out.push(c);
                rest = &rest[c.len_utf8()..];
            }
            out
        }
    }
}

/// The SAMPA of one whole IPA phone in `language`: the language's own spelling when it has one
/// (English SAMPA writes the DRESS vowel `e` and long vowels with `:`, French SAMPA has `R` for
/// every r), else the general table, provided that gives a phoneme of the inventory. `None`
/// when neither does.
pub fn ipa_phone_to_sampa(ipa: &str, language: &str) -> Option<String> {
    if let Some(s) = language_spelling(ipa, language) {
        return Some(s.to_string());
    }
    let s = to_sampa(ipa, Alphabet::Ipa, "");
    if super::inventory::info(&s).is_some() {
        return Some(s);
    }
    // A geminate (Italian `ss`, `tt`, written as one phone) looks like its single consonant:
    // only its duration differs, and the script's timing carries that.
    let mut chars = ipa.chars();
    match (chars.next(), chars.next(), chars.next()) {
        (Some(a), Some(b), None) if a == b => ipa_phone_to_sampa(&a.to_string(), language),
        _ => None,
    }
}

/// The SAMPA spellings that differ between the languages the tools meet (espeak-ng's voices and
/// aligners' dictionaries): whole phones, looked up before the general table.
fn language_spelling(ipa: &str, language: &str) -> Option<&'static str> {
    match language {
        // German, Spanish and Italian: their vowels are close to French ones, their trills and
        // flaps alveolar; dorsal fricatives and affricates by place.
        "de" | "es" | "it" => match ipa {
            "e" | "eː" => Some("e"),
            "ɛ" | "ɛː" => Some("E"),
            "o" | "oː" => Some("o"),
            "ɔ" => Some("O"),
            "y" | "yː" | "ʏ" => Some("y"),
            "ø" | "øː" => Some("2"),
            "œ" => Some("9"),
            "ɔø" | "ɔʏ" | "oi" | "ɔi" | "oɪ" | "oj" | "ɔj" => Some("OI"),
            "aɪ" | "ai" | "aj" => Some("aI"),
            "aʊ" | "au" | "aw" => Some("aU"),
            "ɐ" | "ɜ" => Some("@"),
            "ɑ" | "ɑː" | "aː" => Some("a"),
            "iː" => Some("i"),
            "uː" => Some("u"),
            "ɪ" => Some("I"),
            "ʊ" => Some("U"),
            "ç" => Some("C"),
            "x" | "χ" => Some("x"),
            "ɣ" => Some("g"),
            "β" => Some("b"),
            "ʎ" | "ʝ" => Some("j"),
            "θ" => Some("T"),
            "ð" => Some("D"),
            "r" | "ɾ" => Some("4"),
            "ʁ" | "ʀ" => Some("R"),
            "ts" => Some("s"),
            "dz" => Some("z"),
            "pf" => Some("f"),
            "tʃ" => Some("tS"),
            "dʒ" => Some("dZ"),
            "ʔ" => Some("?"),
            _ => None,
        },
        "fr" => match ipa {
            "ɛ̃" => Some("e~"),
            "ɑ̃" => Some("a~"),
            "ɔ̃" | "õ" => Some("o~"),
            "œ̃" => Some("9~"),
            "ʁ" | "r" | "ɹ" => Some("R"),
            "ɐ" => Some("a"),
            _ => None,
        },
        "en" => match ipa {
            "ɪ" | "ᵻ" => Some("I"),
            "e" | "ɛ" => Some("e"),
            "ʌ" | "ɐ" => Some("V"),
            "iː" => Some("i:"),
            "ɑː" | "ɑ" => Some("A:"),
            "ɔː" | "ɔ" => Some("O:"),
            "uː" => Some("u:"),
            "ɜː" | "ɜ" | "ɝ" => Some("3:"),
            "əʊ" | "oʊ" | "o" => Some("@U"),
            "ɹ" | "r" => Some("r"),
            "l̩" | "əl" => Some("l"),
            "n̩" | "ən" => Some("n"),
            "iə" | "ɪə" => Some("I@"),
            "eə" | "ɛə" => Some("e@"),
            "ʊə" | "uə" => Some("U@"),
            _ => None,
        },
        _ => None,
    }
}

/// The phoneme of the inventory that stands for an IPA phone no table knows: vowels by their
/// openness and rounding, consonants by their place of articulation (by the first character).
pub fn by_class(ipa: &str) -> &'static str {
    let Some(c) = ipa.chars().next() else {
        return "_";
    };
    match c {
        'i' | 'ɪ' | 'ɨ' | 'e' | 'ɘ' | 'ᵻ' => "i",
        'y' | 'ʏ' | 'ʉ' | 'u' | 'ʊ' | 'ɯ' | 'o' | 'ɵ' | 'ø' | 'ɤ' => "u",
        'ɛ' | 'œ' | 'ɜ' | 'ɞ' | 'ʌ' | 'ɔ' => "E",
        'a' | 'æ' | 'ɐ' | 'ɑ' | 'ɒ' | 'ɶ' => "a",
        'ə' | 'ɚ' | 'ɝ' => "@",
        'p' | 'b' | 'm' | 'ɓ' | 'ʙ' | 'ɸ' | 'β' => "p",
        'f' | 'v' | 'ʋ' | 'ɱ' => "f",
        'θ' | 'ð' | 't' | 'd' | 'n' | 's' | 'z' | 'ɾ' | 'ɗ' | 'ʈ' | 'ɖ' | 'ɳ' | 'ɬ' | 'ɮ' | 'l'
        | 'ɭ' => "t",
        'ʃ' | 'ʒ' | 'ʂ' | 'ʐ' | 'ɕ' | 'ʑ' | 'ç' | 'ʝ' | 'c' | 'ɟ' => "S",
        'k' | 'g' | 'ɡ' | 'x' | 'ɣ' | 'ŋ' | 'q' | 'ɢ' | 'χ' | 'ʁ' | 'ɴ' | 'ʀ' => "k",
        'j' | 'ʎ' | 'ɥ' | 'w' | 'ʍ' | 'ɰ' | 'ɹ' | 'r' | 'ɻ' => "j",
        'h' | 'ɦ' | 'ʔ' | 'ħ' | 'ʕ' => "h",
        _ => "@",
    }
}

/// The IPA spelling of a SAMPA symbol, for labels in plots and messages (the symbol itself when
/// it has no entry).
pub fn sampa_to_ipa(sampa: &str) -> String {
    // The reverse table: the first IPA entry for each SAMPA spelling wins (plain characters,
    // without tie bars or combining forms where a precomposed one exists).
    let preferred: &[(&str, &str)] = &[
        ("tS", "tʃ"),
        ("dZ", "dʒ"),
        ("e~", "ɛ̃"),
        ("a~", "ɑ̃"),
        ("o~", "ɔ̃"),
        ("9~", "œ̃"),
        ("g", "ɡ"),
        ("3:", "ɜː"),
        ("@U", "əʊ"),
    ];
    if let Some((_, ipa)) = preferred.iter().find(|(s, _)| *s == sampa) {
        return (*ipa).to_string();
    }
    if let Some((ipa, _)) = IPA_TO_SAMPA
        .iter()
        .find(|(i, s)| *s == sampa && !i.is_empty() && !s.is_empty())
    {
        return (*ipa).to_string();
    }
    // Long vowels and other sequences: map symbol by symbol.
    if let Some(base) = sampa.strip_suffix(':') {
        if !base.is_empty() && base != sampa {
            return format!("{}ː", sampa_to_ipa(base));
        }
    }
    sampa.to_string()
}

fn is_sampa_marker(c: char) -> bool {
    c.is_ascii_uppercase() || c.is_ascii_digit() || matches!(c, '@' | '{' | '}' | '~' | ':' | '&')
}

/// Labels that only ARPABET writes: two-letter codes and stressed vowels (`AA1`, `CH`, `IY0`).
fn is_arpabet_marker(label: &str) -> bool {
    let l = label.trim();
    let stressed = l.ends_with(['0', '1', '2']);
    arpabet_to_sampa(l).is_some() && (stressed || (l.len() >= 2 && l != "AX"))
}

/// Which alphabet labels are in; `Err` lists examples when they mix IPA and SAMPA. Labels that
/// are all ARPABET symbols, some of them ones SAMPA does not write (`AA1`, `CH`, `IY`), are
/// ARPABET.
pub fn detect(labels: &[&str]) -> Result<Alphabet, String> {
    let speech: Vec<&str> = labels
        .iter()
        .copied()
        .filter(|l| !super::script::is_pause(l))
        .collect();
    if !speech.is_empty()
        && speech.iter().all(|l| arpabet_to_sampa(l).is_some())
        && speech.iter().any(|l| is_arpabet_marker(l))
    {
        return Ok(Alphabet::Arpabet);
    }
    let ipa: Vec<&str> = labels
        .iter()
        .copied()
        .filter(|l| !l.is_ascii())
        .take(3)
        .collect();
    let sampa: Vec<&str> = labels
        .iter()
        .copied()
        .filter(|l| l.is_ascii() && l.chars().any(is_sampa_marker))
        .filter(|l| !super::script::is_pause(l))
        .take(3)
        .collect();
    match (ipa.is_empty(), sampa.is_empty()) {
        (true, _) => Ok(Alphabet::Sampa),
        (false, true) => Ok(Alphabet::Ipa),
        (false, false) => Err(format!(
            "IPA: {}; SAMPA: {}",
            ipa.join(" "),
            sampa.join(" ")
        )),
    }
}

/// SAMPA symbols only French uses / only English uses (in this project's inventories).
const FRENCH_ONLY: &[&str] = &[
    "y", "2", "9", "E", "A", "O", "R", "H", "J", "e~", "a~", "o~", "9~", "@~",
];
const ENGLISH_ONLY: &[&str] = &[
    "I", "{", "Q", "V", "U", "3:", "T", "D", "h", "r", "tS", "dZ", "i:", "u:", "A:", "O:", "eI",
    "aI", "OI", "@U", "aU", "I@", "e@", "U@",
];

/// The language the labels are in, "fr" or "en", when some symbols belong to only one of them;
/// `None` when they fit both (or neither) equally.
pub fn detect_language(labels: &[&str], alphabet: Alphabet) -> Option<&'static str> {
    let mut fr = 0usize;
    let mut en = 0usize;
    for l in labels {
        let s = to_sampa(l, alphabet, "");
        if FRENCH_ONLY.contains(&s.as_str()) {
            fr += 1;
        }
        if ENGLISH_ONLY.contains(&s.as_str()) {
            en += 1;
        }
    }
    match fr.cmp(&en) {
        std::cmp::Ordering::Greater => Some("fr"),
        std::cmp::Ordering::Less => Some("en"),
        std::cmp::Ordering::Equal => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_phone_reads_the_same_from_a_script_and_from_espeak() {
        // [ɐ] is French [a] and English [V]; in a language without its own spelling it is
        // SAMPA's [6].
        for (lang, want) in [("fr", "a"), ("en", "V"), ("de", "@"), ("", "6")] {
            assert_eq!(to_sampa("ɐ", Alphabet::Ipa, lang), want, "{lang}");
        }
        assert_eq!(ipa_phone_to_sampa("ɐ", "en").as_deref(), Some("V"));
        assert_eq!(ipa_phone_to_sampa("ɾ", "en").as_deref(), Some("4"));
        assert_eq!(ipa_phone_to_sampa("ʔ", "en").as_deref(), Some("?"));
        // Not a phoneme of the inventory: left to the caller (espeak maps it by class).
        assert_eq!(ipa_phone_to_sampa("ɸ", "fr"), None);
        assert_eq!(by_class("ɸ"), "p");
    }

    #[test]
    fn ipa_to_sampa_for_french_and_english() {
        let cases = [
            ("ʃ", "S"),
            ("ɛ̃", "e~"),
            ("ɑ̃", "a~"),
            ("ɔ̃", "o~"),
            ("ʁ", "R"),
            ("ø", "2"),
            ("œ", "9"),
            ("ɥ", "H"),
            ("iː", "i:"),
            ("ɔː", "O:"),
            ("aɪ", "aI"),
            ("t͡ʃ", "tS"),
            ("dʒ", "dZ"),
            ("θ", "T"),
            ("ɡ", "g"),
            ("ˈa", "a"),
            ("tʰ", "t"),
            ("n̩", "n"),
            ("aj", "aI"),
            ("ow", "@U"),
            ("ʉː", "u:"),
        ];
        for (ipa, sampa) in cases {
            assert_eq!(to_sampa(ipa, Alphabet::Ipa, ""), sampa, "{ipa}");
        }
        assert_eq!(to_sampa("S", Alphabet::Sampa, ""), "S");
    }

    #[test]
    fn reverse_spelling_round_trips() {
        for s in ["S", "e~", "a~", "tS", "i:", "aI", "R", "2", "{", "g"] {
            assert_eq!(to_sampa(&sampa_to_ipa(s), Alphabet::Ipa, ""), s, "{s}");
        }
    }

    #[test]
    fn alphabet_detection() {
        assert_eq!(detect(&["b", "o~", "Z", "u", "R"]), Ok(Alphabet::Sampa));
        assert_eq!(detect(&["b", "ɔ̃", "ʒ", "u", "ʁ"]), Ok(Alphabet::Ipa));
        assert_eq!(detect(&["a", "p", "i"]), Ok(Alphabet::Sampa));
        assert!(detect(&["ʃ", "S"]).is_err());
        // pauses never count as SAMPA evidence
        assert_eq!(detect(&["ʃ", "_", "#", "sil"]), Ok(Alphabet::Ipa));
    }

    #[test]
    fn language_detection() {
        assert_eq!(
            detect_language(&["b", "o~", "Z", "u", "R"], Alphabet::Sampa),
            Some("fr")
        );
        assert_eq!(
            detect_language(&["h", "@", "l", "@U"], Alphabet::Sampa),
            Some("en")
        );
        assert_eq!(
            detect_language(&["θ", "ɪ", "ŋ", "k"], Alphabet::Ipa),
            Some("en")
        );
        assert_eq!(detect_language(&["a", "p", "i"], Alphabet::Sampa), None);
    }

    #[test]
    fn geminates_and_diphthongs_map_to_their_phonemes() {
        assert_eq!(ipa_phone_to_sampa("ss", "it").as_deref(), Some("s"));
        assert_eq!(ipa_phone_to_sampa("tt", "it").as_deref(), Some("t"));
        assert_eq!(ipa_phone_to_sampa("oɪ", "es").as_deref(), Some("OI"));
        assert_eq!(ipa_phone_to_sampa("iə", "en").as_deref(), Some("I@"));
        assert_eq!(ipa_phone_to_sampa("əl", "en").as_deref(), Some("l"));
        // Two different letters are not a geminate.
        assert_eq!(ipa_phone_to_sampa("qx", "it"), None);
    }
}
