//! `speaker.ron`: what a speaker clone directory says about its speaker (DESIGN.md, "Speaker clone").
//!
//! A clone directory holds `clone.glb` (skin, teeth, tongue, eyes; the skin and the lower teeth
//! carry the six morph targets named after the parameters), `textures/{neutral,u,a,i}.png` and this
//! file.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::params::Params;

/// The contents of `speaker.ron`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpeakerFile {
    pub name: String,
    /// Min and max of each parameter seen in the session, keyed by parameter name.
    pub ranges: BTreeMap<String, (f64, f64)>,
    /// B, 3×7: texture weights `w = B·[1, a]`, rows for the [u], [a] and [i] textures.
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
