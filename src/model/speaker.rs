//! `speaker.ron`: what a speaker clone directory says about its speaker (docs/ARCHITECTURE.md, "Speaker clone").
//!
//! A clone directory holds `clone.glb` (skin, teeth, tongue, eyes; the skin and the lower teeth
//! carry the six morph targets named after the parameters), `textures/{neutral,u,a,i}.png` and this
//! file.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::params::{Params, NAMES};

/// The contents of `speaker.ron`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpeakerFile {
    pub name: String,
    /// Min and max of each parameter seen in the session, keyed by parameter name.
    pub ranges: BTreeMap<String, (f64, f64)>,
    /// B, 3×7: texture weights `w = B·[1, a]`, rows for the \[u\], \[a\] and \[i\] textures.
    pub texture_blend: [[f64; 7]; 3],
    /// Phoneme (SAMPA) → target in the six parameters.
    pub targets: BTreeMap<String, PhonemeTarget>,
    /// Overrides of the coarticulation model's constants (read by `phonetics`).
    #[serde(default)]
    pub coarticulation: Option<ron::Value>,
    /// MPEG-4 FDP name (e.g. "9.3") → skin vertex index.
    #[serde(default)]
    pub feature_points: BTreeMap<String, u32>,
    /// MPEG-4 face animation parameter units, in mm, measured on the neutral mesh.
    #[serde(default)]
    pub fapu: Option<Fapu>,
    pub provenance: Provenance,
}

/// One phoneme's articulatory target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhonemeTarget {
    /// Values in parameter order (jaw_open … larynx).
    pub params: Params,
    /// True when the session lacked this phoneme and it was derived by class.
    #[serde(default)]
    pub derived: bool,
}

/// MPEG-4 FAPU distances on the neutral face, in mm (a FAPU is the distance / 1024).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fapu {
    /// Eye separation.
    pub es0: f64,
    /// Iris diameter.
    pub irisd0: f64,
    /// Eye–nose separation.
    pub ens0: f64,
    /// Mouth–nose separation.
    pub mns0: f64,
    /// Mouth width.
    pub mw0: f64,
}

/// Where a clone comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Provenance {
    /// Rigged by hand from the generic head; `recipe` names the RON recipe file.
    HandRigged { recipe: String },
    /// Fitted from a motion-capture session by `talkinghead fit`.
    Fitted {
        session: String,
        report: Option<String>,
    },
}

/// Min and max of each parameter over a session's configurations, keyed by parameter name (the
/// `ranges` of `speaker.ron`).
pub fn ranges_of(params: &[Params]) -> BTreeMap<String, (f64, f64)> {
    NAMES
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let lo = params.iter().map(|a| a[k]).fold(f64::INFINITY, f64::min);
            let hi = params
                .iter()
                .map(|a| a[k])
                .fold(f64::NEG_INFINITY, f64::max);
            (name.to_string(), (lo, hi))
        })
        .collect()
}

/// Per phoneme, the mean parameters of the configurations labelled with it: a vowel's own
/// configurations, a consonant's over its vowel contexts (`p_a`, `p_i`…); `neutral` is skipped.
pub fn targets_of(labels: &[String], params: &[Params]) -> BTreeMap<String, PhonemeTarget> {
    let mut by_phoneme: BTreeMap<String, Vec<Params>> = BTreeMap::new();
    for (label, a) in labels.iter().zip(params) {
        if label != "neutral" {
            let ph = label.split('_').next().unwrap_or(label).to_string();
            by_phoneme.entry(ph).or_default().push(*a);
        }
    }
    by_phoneme
        .into_iter()
        .map(|(ph, list)| {
            let n = list.len() as f64;
            let mean = std::array::from_fn(|k| list.iter().map(|a| a[k]).sum::<f64>() / n);
            let target = PhonemeTarget {
                params: mean,
                derived: false,
            };
            (ph, target)
        })
        .collect()
}
