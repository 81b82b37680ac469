//! The phoneme inventories of French and English, in SAMPA: each phoneme's articulatory class
//! (which decides its coarticulation constants), its languages, and for English diphthongs the
//! two vowels they glide between. Also the fallback used by `--lenient`: the class, and so a
//! known stand-in, of a symbol outside the inventories.

use serde::{Deserialize, Serialize};

/// The articulatory classes that share coarticulation constants (`coarticulation.rs`). Named
/// in snake_case in `speaker.ron` overrides.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// Silence: the face relaxes to rest.
    Pause,
    /// Spread or neutral vowels [i e ɛ a ɑ ə]: jaw and lip spreading.
    Vowel,
    /// Rounded vowels [u o ɔ y ø œ] and their nasals: protrusion, anticipated across consonants.
    RoundedVowel,
    /// [p b m]: the lips close.
    Bilabial,
    /// [f v]: the lower lip rises to the upper teeth.
    Labiodental,
    /// [θ ð]: tongue between the teeth, jaw slightly open.
    Dental,
    /// [t d n]: tongue tip on the ridge; lips free.
    Alveolar,
    /// [s z]: high jaw, advanced, narrow teeth gap.
    Sibilant,
    /// [ʃ ʒ tʃ dʒ]: protruded lips, high jaw.
    Postalveolar,
    /// \[l\].
    Lateral,
    /// \[ʁ\] (French uvular).
    Rhotic,
    /// [w ɥ ɹ]: rounded approximants.
    RoundedGlide,
    /// [j ɲ]: palatal, spread.
    Palatal,
    /// [k g ŋ].
    Velar,
    /// \[h\]: takes the shape of its neighbours.
    Glottal,
}

impl Class {
    pub const ALL: [Class; 15] = [
        Class::Pause,
        Class::Vowel,
        Class::RoundedVowel,
        Class::Bilabial,
        Class::Labiodental,
        Class::Dental,
        Class::Alveolar,
        Class::Sibilant,
        Class::Postalveolar,
        Class::Lateral,
        Class::Rhotic,
        Class::RoundedGlide,
        Class::Palatal,
        Class::Velar,
        Class::Glottal,
    ];

    pub fn is_vowel(self) -> bool {
        matches!(self, Class::Vowel | Class::RoundedVowel)
    }

    pub fn is_consonant(self) -> bool {
        !self.is_vowel() && self != Class::Pause
    }

    /// A phoneme of this class known to every table, used for unknown symbols under `--lenient`.
    pub fn stand_in(self) -> &'static str {
        match self {
            Class::Pause => "_",
            Class::Vowel => "@",
            Class::RoundedVowel => "o",
            Class::Bilabial => "p",
            Class::Labiodental => "f",
            Class::Dental => "T",
            Class::Alveolar => "t",
            Class::Sibilant => "s",
            Class::Postalveolar => "S",
            Class::Lateral => "l",
            Class::Rhotic => "R",
            Class::RoundedGlide => "w",
            Class::Palatal => "j",
            Class::Velar => "k",
            Class::Glottal => "h",
        }
    }

    /// The class with this snake_case name.
    pub fn from_name(name: &str) -> Option<Class> {
        Class::ALL.into_iter().find(|c| c.name() == name)
    }

    pub fn name(self) -> &'static str {
        match self {
            Class::Pause => "pause",
            Class::Vowel => "vowel",
            Class::RoundedVowel => "rounded_vowel",
            Class::Bilabial => "bilabial",
            Class::Labiodental => "labiodental",
            Class::Dental => "dental",
            Class::Alveolar => "alveolar",
            Class::Sibilant => "sibilant",
            Class::Postalveolar => "postalveolar",
            Class::Lateral => "lateral",
            Class::Rhotic => "rhotic",
            Class::RoundedGlide => "rounded_glide",
            Class::Palatal => "palatal",
            Class::Velar => "velar",
            Class::Glottal => "glottal",
        }
    }
}

/// Which inventories a phoneme belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Langs {
    French,
    English,
    Both,
}

/// One phoneme of the inventories.
#[derive(Clone, Copy, Debug)]
pub struct PhonemeInfo {
    pub sampa: &'static str,
    pub class: Class,
    pub langs: Langs,
    /// For a diphthong: the two vowels; the first half of its interval goes to the first.
    pub parts: Option<(&'static str, &'static str)>,
    /// An example word.
    pub example: &'static str,
}

const fn ph(sampa: &'static str, class: Class, langs: Langs, example: &'static str) -> PhonemeInfo {
    PhonemeInfo {
        sampa,
        class,
        langs,
        parts: None,
        example,
    }
}

const fn diph(
    sampa: &'static str,
    a: &'static str,
    b: &'static str,
    example: &'static str,
) -> PhonemeInfo {
    PhonemeInfo {
        sampa,
        class: Class::Vowel,
        langs: Langs::English,
        parts: Some((a, b)),
        example,
    }
}

use Class::*;
use Langs::*;

/// French (SAMPA as in the SAMPA French page) and English (SAMPA for RP English) phonemes.
pub const INVENTORY: &[PhonemeInfo] = &[
    ph("_", Pause, Both, "(silence)"),
    // French oral vowels
    ph("i", Vowel, French, "lit"),
    ph("e", Vowel, Both, "blé / pet"),
    ph("E", Vowel, French, "lait"),
    ph("a", Vowel, French, "plat"),
    ph("A", Vowel, French, "bas"),
    ph("O", RoundedVowel, French, "mort"),
    ph("o", RoundedVowel, French, "mot"),
    ph("u", RoundedVowel, French, "genou"),
    ph("y", RoundedVowel, French, "rue"),
    ph("2", RoundedVowel, French, "peu"),
    ph("9", RoundedVowel, French, "peur"),
    ph("@", Vowel, Both, "le / about"),
    // French nasal vowels
    ph("e~", Vowel, French, "plein"),
    ph("a~", RoundedVowel, French, "sans"),
    ph("o~", RoundedVowel, French, "bon"),
    ph("9~", RoundedVowel, French, "brun"),
    // French semi-vowels
    ph("j", Palatal, Both, "yeux / yes"),
    ph("w", RoundedGlide, Both, "oui / wet"),
    ph("H", RoundedGlide, French, "huit"),
    // consonants shared by both languages
    ph("p", Bilabial, Both, "pont / pit"),
    ph("b", Bilabial, Both, "bon / bit"),
    ph("m", Bilabial, Both, "mot / mit"),
    ph("f", Labiodental, Both, "femme / fat"),
    ph("v", Labiodental, Both, "vous / vat"),
    ph("t", Alveolar, Both, "temps / tin"),
    ph("d", Alveolar, Both, "dans / din"),
    ph("n", Alveolar, Both, "nous / net"),
    ph("s", Sibilant, Both, "sale / sit"),
    ph("z", Sibilant, Both, "zéro / zip"),
    ph("S", Postalveolar, Both, "chat / ship"),
    ph("Z", Postalveolar, Both, "gilet / measure"),
    ph("l", Lateral, Both, "lent / led"),
    ph("k", Velar, Both, "cou / kin"),
    ph("g", Velar, Both, "gare / give"),
    ph("N", Velar, Both, "camping / thing"),
    ph("J", Palatal, French, "agneau"),
    ph("R", Rhotic, French, "rue"),
    // English vowels
    ph("I", Vowel, English, "pit"),
    ph("i:", Vowel, English, "ease"),
    ph("{", Vowel, English, "pat"),
    ph("A:", Vowel, English, "stars"),
    ph("Q", RoundedVowel, English, "pot"),
    ph("V", Vowel, English, "cut"),
    ph("U", RoundedVowel, English, "put"),
    ph("u:", RoundedVowel, English, "lose"),
    ph("O:", RoundedVowel, English, "cause"),
    ph("3:", Vowel, English, "furs"),
    diph("eI", "e", "I", "raise"),
    diph("aI", "a", "I", "rise"),
    diph("OI", "O:", "I", "noise"),
    diph("@U", "@", "U", "nose"),
    diph("aU", "a", "U", "rouse"),
    diph("I@", "I", "@", "fears"),
    diph("e@", "e", "@", "stairs"),
    diph("U@", "U", "@", "cures"),
    // English consonants
    ph("T", Dental, English, "thin"),
    ph("D", Dental, English, "this"),
    ph("h", Glottal, English, "hit"),
    ph("r", RoundedGlide, English, "red"),
    ph("tS", Postalveolar, English, "chin"),
    ph("dZ", Postalveolar, English, "gin"),
    // sounds aligners and text-to-speech write for other languages and dialects
    ph("4", Alveolar, Both, "butter (US) / pero"),
    ph("?", Glottal, Both, "uh-oh"),
    ph("x", Velar, Both, "loch / jamón / ach"),
    ph("C", Palatal, Both, "ich / huge"),
];

/// The inventory entry of a SAMPA symbol.
pub fn info(sampa: &str) -> Option<&'static PhonemeInfo> {
    INVENTORY.iter().find(|p| p.sampa == sampa)
}

/// Symbols outside the inventories, the known phoneme they are mapped to under `--lenient` and
/// why: other vowels to their nearest, other consonants to the one with the same lips and jaw.
const NEAR: &[(&str, &str)] = &[
    ("6", "@"),
    ("3", "9"),
    ("1", "i"),
    ("}", "u"),
    ("M", "u"),
    ("7", "o"),
    ("8", "2"),
    ("&", "9"),
    ("x", "k"),
    ("G", "g"),
    ("X", "R"),
    ("C", "S"),
    ("4", "d"),
    ("?", "_"),
    ("B", "v"),
    ("F", "m"),
    ("c", "k"),
    ("q", "k"),
    ("L", "j"),
    ("ts", "s"),
    ("dz", "z"),
    ("pf", "f"),
    ("@~", "9~"),
    ("o:", "o"),
    ("e:", "e"),
    ("a:", "a"),
    ("E:", "E"),
    ("y:", "y"),
    ("2:", "2"),
    ("@:", "3:"),
    ("ɨ", "i"),
    ("ʉ", "u"),
    ("ɯ", "u"),
    ("ɤ", "o"),
    ("ɵ", "2"),
    ("ɘ", "@"),
    ("ɞ", "9"),
    ("ɶ", "9"),
    ("β", "v"),
    ("ɸ", "f"),
    ("ɱ", "m"),
    ("ɣ", "g"),
    ("χ", "R"),
    ("ʝ", "j"),
    ("ɬ", "l"),
    ("ʎ", "j"),
    ("ɟ", "g"),
    ("ɢ", "g"),
    ("ħ", "h"),
    ("ʕ", "h"),
    ("ɦ", "h"),
    ("ɫ", "l"),
    ("ʍ", "w"),
];

/// Diacritics and marks dropped from an unknown symbol before trying again: SAMPA stress
/// marks and length, IPA aspiration, palatalisation, labialisation, voicelessness, syllabicity.
fn strip_marks(symbol: &str) -> String {
    symbol
        .chars()
        .filter(|c| {
            !matches!(
                c,
                '"' | '%'
                    | '\''
                    | '='
                    | 'ʰ'
                    | 'ʲ'
                    | 'ʷ'
                    | 'ˠ'
                    | 'ʼ'
                    | '\u{325}'
                    | '\u{30a}'
                    | '\u{329}'
                    | '\u{32f}'
                    | '\u{303}'
                    | '\u{31a}'
                    | '`'
            ) && !c.is_ascii_digit()
        })
        .collect()
}

/// A known phoneme standing in for `symbol` (SAMPA, or IPA left over from conversion) and its
/// class: by the table of near symbols, after dropping marks, by the first letter, and as the
/// last resort the neutral vowel. Only used under `--lenient`.
pub fn lenient_stand_in(symbol: &str) -> (&'static str, Class) {
    let lookup = |s: &str| -> Option<(&'static str, Class)> {
        if let Some(p) = info(s) {
            return Some((p.sampa, p.class));
        }
        NEAR.iter()
            .find(|(k, _)| *k == s)
            .and_then(|(_, v)| info(v))
            .map(|p| (p.sampa, p.class))
    };
    if let Some(r) = lookup(symbol) {
        return r;
    }
    let stripped = strip_marks(symbol);
    if let Some(r) = lookup(&stripped) {
        return r;
    }
    if let Some(base) = stripped.strip_suffix(':') {
        if let Some(r) = lookup(base) {
            return r;
        }
    }
    // The first character alone (a digraph such as `kw`, `tʃʰ`, `ai`).
    for c in stripped.chars().take(1) {
        let mut buf = [0u8; 4];
        if let Some(r) = lookup(c.encode_utf8(&mut buf)) {
            return r;
        }
        if let Some(r) = lookup(&c.to_ascii_lowercase().to_string()) {
            return r;
        }
    }
    ("@", Class::Vowel)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symbols_are_unique_and_diphthongs_resolve() {
        for (i, p) in INVENTORY.iter().enumerate() {
            assert!(
                INVENTORY[i + 1..].iter().all(|q| q.sampa != p.sampa),
                "{} twice",
                p.sampa
            );
            if let Some((a, b)) = p.parts {
                assert!(info(a).is_some() && info(b).is_some(), "{}", p.sampa);
            }
        }
        for c in Class::ALL {
            assert_eq!(info(c.stand_in()).map(|p| p.class), Some(c), "{c:?}");
        }
    }

    #[test]
    fn lenient_mapping_keeps_the_class() {
        assert_eq!(lenient_stand_in("x").1, Class::Velar);
        assert_eq!(lenient_stand_in("ɸ").1, Class::Labiodental);
        assert_eq!(lenient_stand_in("p_h").1, Class::Bilabial);
        assert_eq!(lenient_stand_in("pʰ").0, "p");
        assert_eq!(lenient_stand_in("\"a").0, "a");
        assert_eq!(lenient_stand_in("o:").0, "o");
        assert_eq!(lenient_stand_in("zzz").1, Class::Sibilant);
        assert_eq!(lenient_stand_in("%%%").0, "@");
    }
}
