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

impl TruthConfiguration {
    /// `p` (the head's own frame, mm) where the head stood in this configuration's frame: in
    /// the lab's coordinates, as the markers were recorded and the photo was taken.
    pub fn to_lab(&self, p: [f64; 3]) -> [f64; 3] {
        let r = head_rotation(self.head_rotation_deg);
        std::array::from_fn(|i| {
            (0..3).map(|k| r[i][k] * p[k]).sum::<f64>() + self.head_translation_mm[i]
        })
    }
}

/// The rotation `Rz·Ry·Rx` of a head pose given in degrees about x, y and z.
pub fn head_rotation(deg: [f64; 3]) -> [[f64; 3]; 3] {
    let [a, b, c] = deg.map(f64::to_radians);
    let rx = [
        [1.0, 0.0, 0.0],
        [0.0, a.cos(), -a.sin()],
        [0.0, a.sin(), a.cos()],
    ];
    let ry = [
        [b.cos(), 0.0, b.sin()],
        [0.0, 1.0, 0.0],
        [-b.sin(), 0.0, b.cos()],
    ];
    let rz = [
        [c.cos(), -c.sin(), 0.0],
        [c.sin(), c.cos(), 0.0],
        [0.0, 0.0, 1.0],
    ];
    let mul = |x: [[f64; 3]; 3], y: [[f64; 3]; 3]| {
        std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| x[i][k] * y[k][j]).sum()))
    };
    mul(rz, mul(ry, rx))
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
