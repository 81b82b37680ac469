//! Per-phoneme articulatory targets: the default speaker's table
//! (`assets/phonetics/default-targets.ron`, reasoned from phonetics — see that file), the rules
//! that derive a missing phoneme from its class (b from p, d from t, g from k, nasals, English
//! vowels from the nearest French ones), and looking a script's label up (an error listing what
//! is known, or under `--lenient` a stand-in of the same class, warned once per symbol).
//!
//! Units: a = 0 is the speaker's rest, 1 one standard deviation of the parameter over the
//! session. How strongly each phoneme constrains each parameter is a property of its
//! class and lives with the coarticulation constants (`coarticulation.rs`).

use std::collections::BTreeMap;

use crate::model::speaker::{PhonemeTarget, SpeakerFile};
use crate::params::{Param, Params, NEUTRAL, N_PARAMS};

use super::inventory::{self, Class, INVENTORY};

/// SAMPA symbol → target.
pub type TargetMap = BTreeMap<String, PhonemeTarget>;

const DEFAULT_TARGETS: &str = include_str!("../../assets/phonetics/default-targets.ron");

/// The default speaker's table (French and English inventories).
pub fn default_table() -> TargetMap {
    // The asset is part of the program and checked by the tests below; failing here is a bug.
    ron::from_str(DEFAULT_TARGETS).expect("assets/phonetics/default-targets.ron is valid RON")
}

/// How a missing phoneme is derived: a weighted mix of known phonemes plus a shift.
struct Rule {
    target: &'static str,
    sources: &'static [(&'static str, f64)],
    /// Added to the mix, in parameter order.
    shift: Params,
}

/// Voicing keeps the lips and jaw of the voiceless cognate; the larynx is lowered a little
/// (lowering enlarges the cavity behind the closure so that voicing can go on).
const VOICED: Params = [0.0, 0.0, 0.0, 0.0, 0.0, -0.3];
const NONE: Params = NEUTRAL;

/// In dependency order: a rule's sources are known, or derived by an earlier rule.
const RULES: &[Rule] = &[
    Rule {
        target: "b",
        sources: &[("p", 1.0)],
        shift: VOICED,
    },
    Rule {
        target: "d",
        sources: &[("t", 1.0)],
        shift: VOICED,
    },
    Rule {
        target: "g",
        sources: &[("k", 1.0)],
        shift: VOICED,
    },
    Rule {
        target: "v",
        sources: &[("f", 1.0)],
        shift: VOICED,
    },
    Rule {
        target: "z",
        sources: &[("s", 1.0)],
        shift: VOICED,
    },
    Rule {
        target: "Z",
        sources: &[("S", 1.0)],
        shift: VOICED,
    },
    // Nasals: the velum is invisible; lips and jaw as the voiced oral stop.
    Rule {
        target: "m",
        sources: &[("b", 1.0)],
        shift: NONE,
    },
    Rule {
        target: "n",
        sources: &[("d", 1.0)],
        shift: NONE,
    },
    Rule {
        target: "N",
        sources: &[("g", 1.0)],
        shift: NONE,
    },
    Rule {
        target: "J",
        sources: &[("n", 0.5), ("j", 0.5)],
        shift: NONE,
    },
    // English vowels from the nearest French ones.
    Rule {
        target: "i:",
        sources: &[("i", 1.0)],
        shift: NONE,
    },
    // [ɪ] is laxer and lower than [i]: between [i] and [e].
    Rule {
        target: "I",
        sources: &[("i", 0.5), ("e", 0.5)],
        shift: NONE,
    },
    Rule {
        target: "{",
        sources: &[("a", 0.6), ("E", 0.4)],
        shift: NONE,
    },
    Rule {
        target: "A:",
        sources: &[("A", 1.0)],
        shift: NONE,
    },
    Rule {
        target: "Q",
        sources: &[("O", 0.6), ("A", 0.4)],
        shift: NONE,
    },
    // [ʌ] is unrounded open-mid: [a] with less jaw.
    Rule {
        target: "V",
        sources: &[("a", 0.6), ("E", 0.4)],
        shift: [-0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
    },
    // [ʊ] is a lax [u]: less protrusion, more open.
    Rule {
        target: "U",
        sources: &[("u", 0.6), ("o", 0.4)],
        shift: [0.1, 0.0, -0.4, 0.2, 0.0, 0.0],
    },
    Rule {
        target: "u:",
        sources: &[("u", 1.0)],
        shift: NONE,
    },
    Rule {
        target: "O:",
        sources: &[("O", 1.0)],
        shift: NONE,
    },
    // [ɜː] is [œ] without the rounding.
    Rule {
        target: "3:",
        sources: &[("9", 1.0)],
        shift: [0.0, 0.0, -0.7, 0.1, 0.0, 0.0],
    },
    // English consonants from the nearest French ones.
    Rule {
        target: "T",
        sources: &[("t", 1.0)],
        shift: [0.2, 0.1, -0.2, 0.1, 0.0, 0.0],
    },
    Rule {
        target: "D",
        sources: &[("T", 1.0)],
        shift: VOICED,
    },
    // [h] has no place: half-way between rest and the neutral vowel.
    Rule {
        target: "h",
        sources: &[("@", 0.5)],
        shift: NONE,
    },
    // English [ɹ] is labialised: lips rounded and narrowed, unlike French [ʁ].
    Rule {
        target: "r",
        sources: &[("R", 1.0)],
        shift: [0.0, 0.0, 0.6, -0.4, 0.0, 0.0],
    },
    Rule {
        target: "tS",
        sources: &[("S", 0.7), ("t", 0.3)],
        shift: NONE,
    },
    Rule {
        target: "dZ",
        sources: &[("tS", 1.0)],
        shift: VOICED,
    },
    // A flap is a short [d]; a glottal stop has the lips and jaw of [h].
    Rule {
        target: "4",
        sources: &[("d", 1.0)],
        shift: NONE,
    },
    Rule {
        target: "?",
        sources: &[("h", 1.0)],
        shift: NONE,
    },
    // Dorsal fricatives: [x] at the place of [k], [ç] at the place of [j].
    Rule {
        target: "x",
        sources: &[("k", 1.0)],
        shift: NONE,
    },
    Rule {
        target: "C",
        sources: &[("j", 1.0)],
        shift: NONE,
    },
];

/// Nasal vowels and the oral vowel each is derived from when a session lacks it: the nasal
/// keeps the speaker's own oral articulation and adds the table's (mapped) difference.
const NASAL_ANCHORS: &[(&str, &str)] = &[("a~", "a"), ("o~", "o"), ("e~", "E"), ("9~", "9")];

/// A map from the default table's units to a speaker's: `speaker ≈ offset + linear · table`,
/// fitted by least squares on the phonemes both have measured.
#[derive(Clone, Debug, PartialEq)]
pub struct UnitMap {
    pub offset: Params,
    /// Row k: how each table parameter contributes to the speaker's parameter k.
    pub linear: [Params; N_PARAMS],
    /// The phonemes it was fitted on.
    pub shared: usize,
}

impl UnitMap {
    /// The identity (a speaker in the table's own units).
    pub fn identity() -> UnitMap {
        UnitMap {
            offset: NEUTRAL,
            linear: std::array::from_fn(|k| std::array::from_fn(|j| (j == k) as u8 as f64)),
            shared: 0,
        }
    }

    /// Fits the map on the measured phonemes of `speaker` that `defaults` has. With fewer than
    /// 10 shared phonemes each parameter gets its own scale and offset; with more, the full
    /// affine map (a fitted speaker's parameters mix the table's: its lip opening and raising
    /// are rotated against the table's). A small ridge keeps a badly spanned map close to a
    /// per-parameter scale.
    pub fn fit(speaker: &TargetMap, defaults: &TargetMap) -> UnitMap {
        let pairs: Vec<(Params, Params)> = speaker
            .iter()
            .filter(|(_, t)| !t.derived)
            .filter_map(|(k, t)| defaults.get(k).map(|d| (d.params, t.params)))
            .collect();
        let n = pairs.len();
        if n < 3 {
            return UnitMap::identity();
        }
        let full = n >= 10;
        let mut map = UnitMap::identity();
        map.shared = n;
        for k in 0..N_PARAMS {
            // Unknowns: offset, then the coefficients of the table parameters used.
            let cols: Vec<usize> = if full {
                (0..N_PARAMS).collect()
            } else {
                vec![k]
            };
            let m = cols.len() + 1;
            let mut ata = vec![vec![0.0; m]; m];
            let mut atb = vec![0.0; m];
            for (x, y) in &pairs {
                let row: Vec<f64> = std::iter::once(1.0)
                    .chain(cols.iter().map(|&j| x[j]))
                    .collect();
                for i in 0..m {
                    atb[i] += row[i] * y[k];
                    for j in 0..m {
                        ata[i][j] += row[i] * row[j];
                    }
                }
            }
            // Ridge towards 0 on the off-diagonal coefficients only.
            for (i, &j) in cols.iter().enumerate() {
                if j != k {
                    ata[i + 1][i + 1] += 0.05 * n as f64;
                }
            }
            let flat: Vec<f64> = ata.into_iter().flatten().collect();
            let Some(sol) = crate::linalg::solve_psd(m, flat, &atb, 1e-12) else {
                continue;
            };
            map.offset[k] = sol[0];
            map.linear[k] = NEUTRAL;
            for (i, &j) in cols.iter().enumerate() {
                map.linear[k][j] = sol[i + 1];
            }
        }
        map
    }

    /// A table value in the speaker's units.
    pub fn apply(&self, table: &Params) -> Params {
        std::array::from_fn(|k| self.offset[k] + self.vector(table)[k])
    }

    /// A table difference (no offset) in the speaker's units.
    pub fn vector(&self, d: &Params) -> Params {
        std::array::from_fn(|k| (0..N_PARAMS).map(|j| self.linear[k][j] * d[j]).sum())
    }
}

/// Adds to `table` every inventory phoneme it lacks, derived from the speaker's own measured
/// phonemes (marked `derived`):
/// - a nasal vowel is the speaker's oral counterpart plus the table's difference between the two;
/// - a phoneme with a rule (b from p, English vowels from French ones…) mixes its sources as the
///   speaker has them, plus the rule's shift;
/// - anything else is the table's value;
///
/// where every table value and shift is first carried into the speaker's units by a
/// [`UnitMap`] fitted on the phonemes both have. Returns the symbols added.
pub fn complete(table: &mut TargetMap) -> Vec<String> {
    let mut added = Vec::new();
    let defaults = default_table();
    let map = UnitMap::fit(table, &defaults);
    let mut insert = |table: &mut TargetMap, key: &str, params: Params| {
        table.insert(
            key.to_string(),
            PhonemeTarget {
                params,
                derived: true,
            },
        );
        added.push(key.to_string());
    };
    for &(nasal, oral) in NASAL_ANCHORS {
        if table.contains_key(nasal) {
            continue;
        }
        let (Some(o), Some(dn), Some(doral)) =
            (table.get(oral), defaults.get(nasal), defaults.get(oral))
        else {
            continue;
        };
        let diff: Params = std::array::from_fn(|k| dn.params[k] - doral.params[k]);
        let shift = map.vector(&diff);
        let params = std::array::from_fn(|k| o.params[k] + shift[k]);
        insert(table, nasal, params);
    }
    // Phonemes without a rule: the table's values in the speaker's units. First, so that rules
    // whose sources are among them ([h] from [@]) find them.
    let ruled: Vec<&str> = RULES.iter().map(|r| r.target).collect();
    for p in INVENTORY {
        if p.parts.is_some()
            || p.class == Class::Pause
            || table.contains_key(p.sampa)
            || ruled.contains(&p.sampa)
        {
            continue;
        }
        if let Some(t) = defaults.get(p.sampa) {
            insert(table, p.sampa, map.apply(&t.params));
        }
    }
    for rule in RULES {
        if table.contains_key(rule.target) {
            continue;
        }
        let mut params = map.vector(&rule.shift);
        for (source, w) in rule.sources {
            let src = table
                .get(*source)
                .map(|t| t.params)
                .or_else(|| defaults.get(*source).map(|t| map.apply(&t.params)))
                .unwrap_or(NEUTRAL);
            for (p, s) in params.iter_mut().zip(src) {
                *p += w * s;
            }
        }
        insert(table, rule.target, params);
    }
    added
}

/// A target looked up for a label.
#[derive(Clone, Debug, PartialEq)]
pub struct Resolved {
    /// The SAMPA key used (the label's own, or its stand-in under `--lenient`).
    pub sampa: String,
    pub class: Class,
    pub params: Params,
}

/// Why a label has no target.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TargetError {
    #[error("unknown phoneme `{label}` (SAMPA `{sampa}`) at {time:.3} s: known phonemes are {known}; use --lenient to map unknown symbols by phonetic class")]
    Unknown {
        label: String,
        sampa: String,
        time: f64,
        known: String,
    },
    #[error("the target of `{sampa}` has a value that is not finite: {params:?}")]
    NotFinite { sampa: String, params: Params },
}

/// Warnings about unknown symbols, one per symbol, in the order first met.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Warnings {
    seen: Vec<String>,
    pub lines: Vec<String>,
}

impl Warnings {
    /// Records `line` unless `key` was warned about already.
    pub fn once(&mut self, key: &str, line: String) {
        if !self.seen.iter().any(|k| k == key) {
            self.seen.push(key.to_string());
            self.lines.push(line);
        }
    }
}

/// A speaker's targets, completed, with the lookup that scripts use.
#[derive(Clone, Debug)]
pub struct TargetTable {
    pub map: TargetMap,
}

impl TargetTable {
    /// The default speaker's table.
    pub fn default_speaker() -> TargetTable {
        TargetTable::from_map(default_table())
    }

    /// A table from a speaker's `targets`, completed by class where phonemes are missing.
    pub fn from_map(mut map: TargetMap) -> TargetTable {
        complete(&mut map);
        TargetTable { map }
    }

    /// A speaker's table: its measured targets, and everything else derived from them (entries
    /// that `speaker.ron` marks derived are derived again, so that an older file's copies of
    /// the default table in the table's units are not used as they are).
    pub fn from_speaker(speaker: &SpeakerFile) -> TargetTable {
        let measured = speaker
            .targets
            .iter()
            .filter(|(_, t)| !t.derived)
            .map(|(k, t)| (k.clone(), t.clone()))
            .collect();
        TargetTable::from_map(measured)
    }

    /// Every target value must be finite.
    pub fn check(&self) -> Result<(), TargetError> {
        for (k, t) in &self.map {
            if t.params.iter().any(|v| !v.is_finite()) {
                return Err(TargetError::NotFinite {
                    sampa: k.clone(),
                    params: t.params,
                });
            }
        }
        Ok(())
    }

    /// The known symbols, for messages.
    pub fn known(&self) -> String {
        self.map.keys().cloned().collect::<Vec<_>>().join(" ")
    }

    /// The target of a SAMPA symbol. Pauses are the rest posture. Unknown symbols are an
    /// error, or under `lenient` a stand-in of the same class, with one warning per symbol
    /// added to `warnings` (the caller shows them).
    pub fn resolve(
        &self,
        label: &str,
        sampa: &str,
        time: f64,
        lenient: bool,
        warnings: &mut Warnings,
    ) -> Result<Resolved, TargetError> {
        if super::script::is_pause(sampa) {
            return Ok(Resolved {
                sampa: "_".into(),
                class: Class::Pause,
                params: NEUTRAL,
            });
        }
        // A length mark does not change the target: [e:] is [e] where the table has no [e:].
        let unlengthened = sampa.strip_suffix(':').filter(|b| !b.is_empty());
        for key in std::iter::once(sampa).chain(unlengthened) {
            if let Some(t) = self.map.get(key) {
                let class = inventory::info(key)
                    .map_or_else(|| inventory::lenient_stand_in(key).1, |i| i.class);
                return Ok(Resolved {
                    sampa: key.to_string(),
                    class,
                    params: t.params,
                });
            }
        }
        if !lenient {
            return Err(TargetError::Unknown {
                label: label.to_string(),
                sampa: sampa.to_string(),
                time,
                known: self.known(),
            });
        }
        let (stand_in, class) = inventory::lenient_stand_in(sampa);
        warnings.once(
            sampa,
            format!(
                "unknown phoneme `{label}` (SAMPA `{sampa}`), first at {time:.3} s, treated as `{stand_in}` ({})",
                class.name()
            ),
        );
        let params = if class == Class::Pause {
            NEUTRAL
        } else {
            self.map.get(stand_in).map_or(NEUTRAL, |t| t.params)
        };
        Ok(Resolved {
            sampa: stand_in.to_string(),
            class,
            params,
        })
    }
}

/// A short account of a table, one line per phoneme (for `--help`-style listings and debugging).
pub fn describe(map: &TargetMap) -> String {
    let mut s = String::new();
    for (k, t) in map {
        s.push_str(&format!("{k:>3}"));
        for i in 0..N_PARAMS {
            s.push_str(&format!(" {}={:+.2}", Param::ALL[i].name(), t.params[i]));
        }
        if t.derived {
            s.push_str(" (derived)");
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(t: &TargetMap, k: &str, param: Param) -> f64 {
        t[k].params[param.index()]
    }

    #[test]
    fn default_table_covers_the_inventories() {
        let t = default_table();
        for ph in INVENTORY {
            if ph.parts.is_none() && ph.class != Class::Pause {
                assert!(t.contains_key(ph.sampa), "no target for {}", ph.sampa);
            }
        }
        TargetTable::from_map(t).check().unwrap();
    }

    #[test]
    fn derived_entries_follow_the_rules() {
        let full = default_table();
        let mut base: TargetMap = full
            .iter()
            .filter(|(_, v)| !v.derived)
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let added = complete(&mut base);
        for (k, v) in &full {
            if v.derived {
                assert!(
                    added.contains(k),
                    "{k} is marked derived but no rule derives it"
                );
                for i in 0..N_PARAMS {
                    assert!(
                        (base[k].params[i] - v.params[i]).abs() < 1e-9,
                        "{k}: file says {:?}, rules give {:?}",
                        v.params,
                        base[k].params
                    );
                }
            }
        }
        for k in &added {
            assert!(
                full[k].derived,
                "{k} is derived by a rule but not marked so"
            );
        }
    }

    #[test]
    fn default_targets_are_phonetically_sensible() {
        let t = default_table();
        use Param::*;
        assert!(p(&t, "a", JawOpen) >= 1.5 && p(&t, "a", JawOpen) <= 2.0);
        assert!((p(&t, "i", JawOpen) - 0.3).abs() < 0.15);
        assert!(p(&t, "u", LipProtrusion) >= 1.3);
        assert!(p(&t, "i", LipProtrusion) <= -0.8);
        for b in ["p", "b", "m"] {
            assert!(p(&t, b, LipOpening) <= -1.4, "{b}");
        }
        for f in ["f", "v"] {
            assert!(p(&t, f, LipRaise) >= 1.0, "{f}");
        }
        assert!(p(&t, "s", JawAdvance) > 0.5);
        for r in ["u", "y", "o", "O", "2", "9", "S", "Z"] {
            assert!(p(&t, r, LipProtrusion) > 0.5, "{r}");
        }
    }

    #[test]
    fn speaker_without_voiced_stops_gets_them_derived() {
        let mut m = TargetMap::new();
        m.insert(
            "p".into(),
            PhonemeTarget {
                params: [0.1, 0.0, 0.0, -1.2, 0.0, 0.2],
                derived: false,
            },
        );
        let t = TargetTable::from_map(m);
        assert!(t.map["b"].derived);
        assert!((t.map["b"].params[3] + 1.2).abs() < 1e-12);
        assert!((t.map["m"].params[3] + 1.2).abs() < 1e-12);
        assert!(!t.map["p"].derived);
    }

    #[test]
    fn unknown_symbols() {
        let t = TargetTable::default_speaker();
        let mut warned = Warnings::default();
        let e = t.resolve("ʘ", "ʘ", 1.0, false, &mut warned).unwrap_err();
        assert!(e.to_string().contains("known phonemes are"), "{e}");
        assert!(e.to_string().contains(" p "), "{e}");
        let r = t.resolve("G", "G", 1.0, true, &mut warned).unwrap();
        assert_eq!(r.class, Class::Velar);
        assert_eq!(r.params, t.map["g"].params);
        t.resolve("G", "G", 2.0, true, &mut warned).unwrap();
        assert_eq!(
            t.resolve("e:", "e:", 0.0, false, &mut warned)
                .unwrap()
                .sampa,
            "e"
        );
        assert_eq!(warned.lines.len(), 1);
        assert!(
            warned.lines[0].contains("treated as `g` (velar)"),
            "{:?}",
            warned.lines
        );
        assert_eq!(
            t.resolve("", "sil", 0.0, false, &mut warned).unwrap().class,
            Class::Pause
        );
    }
}
