//! The coarticulation model: Cohen & Massaro's (1993) dominance functions blending phoneme
//! targets, with the fixes that model needs, and its constants (overridable per speaker in
//! `speaker.ron`'s `coarticulation` field).
//!
//! # The model
//! Each segment s (a phone's interval) has, for each parameter p, a target `T_sp`
//! (`targets.rs`) and a dominance
//!
//! ```text
//! D_sp(t) = α_sp · 2^(−(τ/h)^c) · W(τ/h)          F_p(t) = (Σ_s D_sp(t)·T_sp) / (ε + Σ_s D_sp(t))
//! ```
//! where τ ≥ 0 is the distance from t to the segment's *core* (its centre, widened to a plateau
//! `[start + e, end − e]` for segments longer than 2e, e = `plateau_edge`), h is the
//! half-distance (the dominance halves at τ = h; Cohen–Massaro's rate is θ = ln 2 / h^c) on the
//! anticipatory side (t before the core) or the carry-over side (t after), and c the exponent.
//! ε (`rest_floor`) is a faint pull towards rest (a = 0) that keeps the blend defined far from
//! every segment. W is 1 up to 4h and falls smoothly (cubic smoothstep) to 0 at 8h, so each
//! segment reaches only its neighbours (the dominance is already below 2⁻⁸ at 4h) and a point of
//! a one-hour script costs a few dozen segments.
//!
//! # What Cohen–Massaro gets wrong, and the fixes
//! - **Closures averaged away.** A short \[p\] between open vowels never closes the lips when its
//!   dominance is blended with theirs. Bilabials get a dominant, sharp lip-opening dominance, and
//!   on top of the blend every *enforced* (class, parameter) — lip opening for [p b m], lip raise
//!   for [f v] — is pulled to its target by a bump `k(t) = 1 − smoothstep(d/w)`, d the distance to
//!   the core: `x = (1 − Σk)·F + Σ k·T`. k = 1 on the core, so the closure (labiodental contact)
//!   is exact at the centre however short the phone; w = `enforce_reach`, shrunk where two
//!   enforced cores are closer so that Σk ≤ 1 and each still reaches its own target.
//! - **Rounding not anticipated across consonants.** With centre-based dominance, \[y\] in
//!   \[istry\] has little influence on \[s\]. Following Abry & Lallouache's movement expansion
//!   model, a rounded vowel's lip-protrusion core is extended back over the consonants before it
//!   to `lookahead_onset` after the end of the previous vowel (at most `lookahead_max` earlier
//!   than its own core), and consonants barely constrain protrusion (small α), so the lips round
//!   during [str] and stay spread in \[istri\].
//! - **Pauses.** A pause is a segment whose target is the rest posture for every parameter, with
//!   a moderate dominance over its whole plateau: long pauses relax to rest, short ones between
//!   words only soften the movement. Gaps between phones and the time before the first one are
//!   pauses too.
//!
//! # Smoothness and sampling
//! With c > 1 the dominance has zero slope where it leaves the core, the smoothsteps have zero
//! slope at both ends and the denominator is at least ε, so every parameter is C¹ in t. The
//! trajectory is a closed-form function of t: the same at any sampling rate, evaluated at any t
//! without the rest of the script (the player calls it per frame).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::params::{Param, Params, N_PARAMS};

use super::inventory::Class;

/// Dominance constants of one class (or one phoneme), per parameter in parameter order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dominance {
    /// α: how strongly the phoneme constrains each parameter (its weight in the blend).
    pub magnitude: Params,
    /// Half-distance in seconds before the core: how early the target is anticipated.
    pub anticipation: Params,
    /// Half-distance in seconds after the core: how long the target carries over.
    pub carryover: Params,
    /// c > 1 (1 is Cohen–Massaro's exponential, whose cusp would break C¹ smoothness).
    pub exponent: f64,
}

const fn dom(magnitude: Params, anticipation: f64, carryover: f64) -> Dominance {
    Dominance {
        magnitude,
        anticipation: [anticipation; N_PARAMS],
        carryover: [carryover; N_PARAMS],
        exponent: 1.5,
    }
}

/// A partial [`Dominance`], as written in `speaker.ron` overrides.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DominanceOverride {
    pub magnitude: Option<Params>,
    pub anticipation: Option<Params>,
    pub carryover: Option<Params>,
    pub exponent: Option<f64>,
}

impl DominanceOverride {
    fn apply(&self, d: &mut Dominance) {
        if let Some(v) = self.magnitude {
            d.magnitude = v;
        }
        if let Some(v) = self.anticipation {
            d.anticipation = v;
        }
        if let Some(v) = self.carryover {
            d.carryover = v;
        }
        if let Some(v) = self.exponent {
            d.exponent = v;
        }
    }
}

/// The whole model: per-class dominance, per-phoneme exceptions and the fixes' constants.
#[derive(Clone, Debug, PartialEq)]
pub struct CoarticulationModel {
    pub classes: BTreeMap<Class, Dominance>,
    /// Phoneme (SAMPA) → dominance replacing its class's.
    pub phonemes: BTreeMap<String, Dominance>,
    /// (class, parameters) whose target is reached exactly on the core of every such segment.
    pub enforce: BTreeMap<Class, Vec<Param>>,
    /// Seconds: how far from its core an enforced target's pull reaches.
    pub enforce_reach: f64,
    /// Seconds: segments longer than twice this hold their target on a plateau
    /// `[start + e, end − e]`; shorter ones peak at their centre.
    pub plateau_edge: f64,
    /// Classes whose look-ahead parameters are anticipated across the consonants before them.
    pub lookahead_classes: Vec<Class>,
    pub lookahead_params: Vec<Param>,
    /// Seconds after the previous vowel's end at which the look-ahead plateau starts.
    pub lookahead_onset: f64,
    /// Seconds: the longest look-ahead before the segment's own core.
    pub lookahead_max: f64,
    /// Half-distance (s) of the look-ahead plateau's own rise (it replaces `anticipation`).
    pub lookahead_rise: f64,
    /// ε: dominance of the rest posture everywhere.
    pub rest_floor: f64,
}

/// What may be wrong with a model (defaults or a speaker's overrides).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("coarticulation overrides in speaker.ron: {0}")]
    Override(String),
    #[error("coarticulation constants: {what} is {value}, expected {expected}")]
    Invalid {
        what: String,
        value: f64,
        expected: &'static str,
    },
    #[error("coarticulation constants: no dominance for class `{0}`")]
    MissingClass(&'static str),
}

/// `speaker.ron`'s `coarticulation` field: any subset of the model's constants, e.g.
/// `Some((classes: {"bilabial": (magnitude: Some((0.6, 0.3, 0.05, 2.5, 0.5, 0.4)))}, enforce_reach: Some(0.05)))`.
/// Classes are named in snake_case (`rounded_vowel`, see [`Class::name`]), parameters as in
/// `params.rs` (`lip_opening`); `phonemes` keys are SAMPA symbols.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelOverrides {
    pub classes: BTreeMap<String, DominanceOverride>,
    pub phonemes: BTreeMap<String, DominanceOverride>,
    pub enforce: Option<BTreeMap<String, Vec<String>>>,
    pub enforce_reach: Option<f64>,
    pub plateau_edge: Option<f64>,
    pub lookahead_classes: Option<Vec<String>>,
    pub lookahead_params: Option<Vec<String>>,
    pub lookahead_onset: Option<f64>,
    pub lookahead_max: Option<f64>,
    pub lookahead_rise: Option<f64>,
    pub rest_floor: Option<f64>,
}

// Parameter order: jaw_open, jaw_advance, lip_protrusion, lip_opening, lip_raise, larynx.
impl Default for CoarticulationModel {
    fn default() -> Self {
        use Class::*;
        let mut classes = BTreeMap::new();
        // Pauses relax every parameter to rest; a short carry-over lets the next phone's
        // anticipation start inside the pause (the face moves before the sound).
        classes.insert(Pause, dom([0.6; N_PARAMS], 0.06, 0.04));
        // Vowels carry the jaw and, for spread ones, the lip spreading.
        classes.insert(Vowel, dom([1.0, 0.7, 0.8, 0.8, 0.3, 0.6], 0.08, 0.07));
        classes.insert(RoundedVowel, {
            let mut d = dom([1.0, 0.7, 1.0, 0.8, 0.3, 0.6], 0.08, 0.07);
            d.carryover[Param::LipProtrusion.index()] = 0.09;
            d
        });
        // Bilabials: the lip opening dominates sharply (and is enforced); little else.
        classes.insert(Bilabial, {
            let mut d = dom([0.6, 0.3, 0.05, 2.0, 0.5, 0.4], 0.05, 0.04);
            d.anticipation[Param::LipOpening.index()] = 0.025;
            d.carryover[Param::LipOpening.index()] = 0.025;
            d
        });
        classes.insert(Labiodental, {
            let mut d = dom([0.6, 0.5, 0.1, 1.0, 2.0, 0.4], 0.05, 0.04);
            d.anticipation[Param::LipRaise.index()] = 0.03;
            d.carryover[Param::LipRaise.index()] = 0.03;
            d
        });
        classes.insert(Dental, dom([0.6, 0.4, 0.1, 0.3, 0.1, 0.3], 0.05, 0.04));
        classes.insert(Alveolar, dom([0.6, 0.4, 0.05, 0.1, 0.05, 0.3], 0.05, 0.04));
        // Sibilants need the jaw high and forward: strong on the jaw, weak on the lips.
        classes.insert(Sibilant, dom([1.0, 0.9, 0.1, 0.3, 0.05, 0.3], 0.05, 0.04));
        classes.insert(
            Postalveolar,
            dom([0.9, 0.6, 0.9, 0.4, 0.1, 0.3], 0.06, 0.05),
        );
        classes.insert(Lateral, dom([0.5, 0.2, 0.05, 0.1, 0.05, 0.3], 0.05, 0.04));
        classes.insert(Rhotic, dom([0.3, 0.2, 0.05, 0.1, 0.05, 0.3], 0.05, 0.04));
        classes.insert(
            RoundedGlide,
            dom([0.5, 0.3, 1.0, 0.8, 0.1, 0.4], 0.06, 0.05),
        );
        classes.insert(Palatal, dom([0.6, 0.3, 0.6, 0.3, 0.05, 0.4], 0.05, 0.04));
        classes.insert(Velar, dom([0.4, 0.2, 0.05, 0.1, 0.05, 0.3], 0.05, 0.04));
        // [h] takes the shape of its neighbours.
        classes.insert(Glottal, dom([0.05; N_PARAMS], 0.05, 0.04));
        let mut enforce = BTreeMap::new();
        enforce.insert(Bilabial, vec![Param::LipOpening]);
        enforce.insert(Labiodental, vec![Param::LipRaise]);
        CoarticulationModel {
            classes,
            phonemes: BTreeMap::new(),
            enforce,
            enforce_reach: 0.04,
            plateau_edge: 0.05,
            lookahead_classes: vec![RoundedVowel],
            lookahead_params: vec![Param::LipProtrusion],
            lookahead_onset: 0.02,
            lookahead_max: 0.3,
            lookahead_rise: 0.03,
            rest_floor: 1e-4,
        }
    }
}

impl CoarticulationModel {
    /// The default constants with a speaker's overrides (`speaker.ron`'s `coarticulation`).
    pub fn with_overrides(value: Option<&ron::Value>) -> Result<CoarticulationModel, ModelError> {
        let mut m = CoarticulationModel::default();
        if let Some(v) = value {
            let o: ModelOverrides = v
                .clone()
                .into_rust()
                .map_err(|e| ModelError::Override(e.to_string()))?;
            m.apply(&o)?;
        }
        m.check()?;
        Ok(m)
    }

    pub fn apply(&mut self, o: &ModelOverrides) -> Result<(), ModelError> {
        let class = |name: &str| {
            Class::from_name(name).ok_or_else(|| {
                ModelError::Override(format!(
                    "unknown class `{name}`: expected one of {}",
                    Class::ALL.map(|c| c.name()).join(", ")
                ))
            })
        };
        let param = |name: &str| {
            Param::from_name(name).ok_or_else(|| {
                ModelError::Override(format!(
                    "unknown parameter `{name}`: expected one of {}",
                    crate::params::NAMES.join(", ")
                ))
            })
        };
        for (name, d) in &o.classes {
            if let Some(base) = self.classes.get_mut(&class(name)?) {
                d.apply(base);
            }
        }
        for (ph, d) in &o.phonemes {
            let base = self
                .phonemes
                .get(ph)
                .cloned()
                .or_else(|| {
                    super::inventory::info(ph).and_then(|i| self.classes.get(&i.class).cloned())
                })
                .unwrap_or_else(|| self.classes[&Class::Vowel].clone());
            let mut base = base;
            d.apply(&mut base);
            self.phonemes.insert(ph.clone(), base);
        }
        if let Some(v) = &o.enforce {
            let mut enforce = BTreeMap::new();
            for (c, ps) in v {
                let ps = ps.iter().map(|p| param(p)).collect::<Result<Vec<_>, _>>()?;
                enforce.insert(class(c)?, ps);
            }
            self.enforce = enforce;
        }
        let set = |field: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *field = v;
            }
        };
        set(&mut self.enforce_reach, o.enforce_reach);
        set(&mut self.plateau_edge, o.plateau_edge);
        set(&mut self.lookahead_onset, o.lookahead_onset);
        set(&mut self.lookahead_max, o.lookahead_max);
        set(&mut self.lookahead_rise, o.lookahead_rise);
        set(&mut self.rest_floor, o.rest_floor);
        if let Some(v) = &o.lookahead_classes {
            self.lookahead_classes = v.iter().map(|c| class(c)).collect::<Result<_, _>>()?;
        }
        if let Some(v) = &o.lookahead_params {
            self.lookahead_params = v.iter().map(|p| param(p)).collect::<Result<_, _>>()?;
        }
        Ok(())
    }

    /// Every constant in its range: magnitudes ≥ 0 and finite, half-distances in (0, 2] s,
    /// exponents in (1, 4], times ≥ 0, ε > 0, and a dominance for every class.
    pub fn check(&self) -> Result<(), ModelError> {
        let bad = |what: String, value: f64, expected: &'static str| ModelError::Invalid {
            what,
            value,
            expected,
        };
        for c in Class::ALL {
            if !self.classes.contains_key(&c) {
                return Err(ModelError::MissingClass(c.name()));
            }
        }
        let named = self
            .classes
            .iter()
            .map(|(c, d)| (c.name().to_string(), d))
            .chain(
                self.phonemes
                    .iter()
                    .map(|(p, d)| (format!("phoneme `{p}`"), d)),
            );
        for (name, d) in named {
            for p in Param::ALL {
                let i = p.index();
                let m = d.magnitude[i];
                if !(m.is_finite() && m >= 0.0) {
                    return Err(bad(format!("{name} magnitude of {p}"), m, "≥ 0"));
                }
                for (side, h) in [
                    ("anticipation", d.anticipation[i]),
                    ("carryover", d.carryover[i]),
                ] {
                    if !(h > 0.0 && h <= 2.0) {
                        return Err(bad(format!("{name} {side} of {p}"), h, "in (0, 2] seconds"));
                    }
                }
            }
            if !(d.exponent > 1.0 && d.exponent <= 4.0) {
                return Err(bad(format!("{name} exponent"), d.exponent, "in (1, 4]"));
            }
        }
        for (what, v, lo_open) in [
            ("enforce_reach", self.enforce_reach, true),
            ("plateau_edge", self.plateau_edge, false),
            ("lookahead_onset", self.lookahead_onset, false),
            ("lookahead_max", self.lookahead_max, false),
            ("lookahead_rise", self.lookahead_rise, true),
            ("rest_floor", self.rest_floor, true),
        ] {
            let ok = v.is_finite() && v <= 5.0 && if lo_open { v > 0.0 } else { v >= 0.0 };
            if !ok {
                return Err(bad(
                    what.into(),
                    v,
                    "a small non-negative number (seconds; > 0 for reach, rise and floor)",
                ));
            }
        }
        Ok(())
    }

    /// The dominance constants of a phoneme (its own, else its class's).
    pub fn dominance(&self, sampa: &str, class: Class) -> &Dominance {
        self.phonemes
            .get(sampa)
            .unwrap_or_else(|| &self.classes[&class])
    }

    /// How strongly a phoneme constrains each parameter (its α).
    pub fn strengths(&self, sampa: &str, class: Class) -> Params {
        self.dominance(sampa, class).magnitude
    }

    /// Whether the target of `param` is enforced on the core of a phoneme of `class`.
    pub fn enforced(&self, class: Class, param: Param) -> bool {
        self.enforce.get(&class).is_some_and(|v| v.contains(&param))
    }
}

/// Beyond this many half-distances a dominance is cut (smoothly from half of it).
pub const REACH_HALVES: f64 = 8.0;

/// Cubic smoothstep on [0, 1]: 0 → 0, 1 → 1, zero slope at both ends.
#[inline]
pub fn smoothstep(x: f64) -> f64 {
    if x <= 0.0 {
        0.0
    } else if x >= 1.0 {
        1.0
    } else {
        x * x * (3.0 - 2.0 * x)
    }
}

/// The shape of a dominance at x = τ/h half-distances from the core: `2^(−x^c)·W(x)`.
#[inline]
pub fn falloff(x: f64, c: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    if x >= REACH_HALVES {
        return 0.0;
    }
    let xc = if c == 1.5 {
        x * x.sqrt()
    } else if c == 2.0 {
        x * x
    } else {
        x.powf(c)
    };
    let window = 1.0 - smoothstep((x - 0.5 * REACH_HALVES) / (0.5 * REACH_HALVES));
    (-std::f64::consts::LN_2 * xc).exp() * window
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_model_is_valid_and_complete() {
        let m = CoarticulationModel::default();
        m.check().unwrap();
        assert!(m.enforced(Class::Bilabial, Param::LipOpening));
        assert!(m.enforced(Class::Labiodental, Param::LipRaise));
        assert!(!m.enforced(Class::Vowel, Param::JawOpen));
    }

    #[test]
    fn falloff_halves_at_one_half_distance_and_is_smooth() {
        assert!((falloff(1.0, 1.5) - 0.5).abs() < 1e-12);
        assert!((falloff(1.0, 2.7) - 0.5).abs() < 1e-12);
        assert_eq!(falloff(0.0, 1.5), 1.0);
        assert_eq!(falloff(REACH_HALVES, 1.5), 0.0);
        // zero slope where it leaves the core and where the window closes
        let h = 1e-7;
        assert!((falloff(h, 1.5) - 1.0).abs() / h < 1e-2);
        assert!(falloff(REACH_HALVES - h, 1.5) / h < 1e-2);
        // monotone
        let mut prev = 1.0;
        for i in 1..1000 {
            let v = falloff(i as f64 * 0.01, 1.5);
            assert!(v <= prev);
            prev = v;
        }
    }

    #[test]
    fn overrides_from_speaker_ron() {
        let v: ron::Value = ron::from_str(
            r#"(classes: {"bilabial": (magnitude: Some((0.6, 0.3, 0.05, 2.5, 0.5, 0.4)))}, enforce_reach: Some(0.05), phonemes: {"m": (exponent: Some(2.0))})"#,
        )
        .unwrap();
        let m = CoarticulationModel::with_overrides(Some(&v)).unwrap();
        assert_eq!(m.classes[&Class::Bilabial].magnitude[3], 2.5);
        assert_eq!(m.enforce_reach, 0.05);
        assert_eq!(m.dominance("m", Class::Bilabial).exponent, 2.0);
        assert_eq!(m.dominance("m", Class::Bilabial).magnitude[3], 2.5);
        let v: ron::Value =
            ron::from_str("(enforce: Some({\"bilabial\": [\"lip_opening\", \"jaw_open\"]}))")
                .unwrap();
        let m = CoarticulationModel::with_overrides(Some(&v)).unwrap();
        assert!(m.enforced(Class::Bilabial, Param::JawOpen));
        assert!(!m.enforced(Class::Labiodental, Param::LipRaise));
        let v: ron::Value =
            ron::from_str("(classes: {\"vowels\": (exponent: Some(2.0))})").unwrap();
        assert!(CoarticulationModel::with_overrides(Some(&v)).is_err());
        let v: ron::Value = ron::from_str("(enforce_reach: Some(-1.0))").unwrap();
        assert!(CoarticulationModel::with_overrides(Some(&v)).is_err());
        let v: ron::Value = ron::from_str("(classes: {\"vowel\": (exponent: Some(1.0))})").unwrap();
        assert!(CoarticulationModel::with_overrides(Some(&v)).is_err());
        let v: ron::Value = ron::from_str("(no_such_field: 1)").unwrap();
        assert!(CoarticulationModel::with_overrides(Some(&v)).is_err());
    }
}
