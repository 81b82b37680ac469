//! The ground truth of a synthetic session, `truth/truth.ron` beside `session.ron`: the speaker's
//! true parameters per configuration and the head motion applied to its markers. `synth` writes
//! it; `fit --truth` reads it to score a fit, and nothing else in the clone builder does (a real
//! recording has no truth). Beside it in `truth/` lie the noise-free markers (`markers.trc`,
//! bite-plane frame, mm) and the true meshes (`configurations.glb`).

use serde::{Deserialize, Serialize};

use crate::params::Params;

/// `truth/truth.ron`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TruthFile {
    pub speaker: String,
    /// One unit of each parameter (its σ over the corpus) in the phonetic table's units.
    pub param_sigma_table_units: Params,
    /// 1 − ‖X − (M + A·a)‖² / ‖X − X̄‖² over the configurations, for the noise-free markers
    /// (bite-plane frame) and for every skin vertex.
    pub variance_explained_markers: f64,
    pub variance_explained_skin: f64,
    pub noise_mm: f64,
    pub head_motion: HeadMotion,
    pub configurations: Vec<TruthConfiguration>,
}

/// One configuration's truth.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TruthConfiguration {
    pub label: String,
    pub frame: usize,
    /// True parameters (unit σ over the corpus, neutral 0).
    pub params: Params,
    /// Head motion applied to the markers: p' = Rz·Ry·Rx·p + t; degrees and mm.
    pub head_rotation_deg: [f64; 3],
    pub head_translation_mm: [f64; 3],
}

/// σ of the rigid head motion per configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeadMotion {
    /// Per axis, mm.
    pub mm: f64,
    /// Per axis (rotation about x, y, z through the bite-plane origin), degrees.
    pub degrees: f64,
}

impl Default for HeadMotion {
    fn default() -> Self {
        HeadMotion {
            mm: 2.0,
            degrees: 1.5,
        }
    }
}
