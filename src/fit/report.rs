//! `REPORT.json`: what a fit measured, in the order of the pipeline.

use std::collections::BTreeMap;

use serde::Serialize;

use super::matching::MatchIteration;
use crate::params::Params;

/// The whole report.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub speaker: String,
    pub session: String,
    pub markers: usize,
    pub configuration_count: usize,
    /// Markers left out of the fit (gaps), with why.
    pub dropped_markers: Vec<(String, String)>,
    /// The largest skull-marker RMS after head-motion removal, mm.
    pub head_motion_residual_mm: f64,
    /// Guided PCA, cumulative share of the marker variance (six values).
    pub variance_explained: Params,
    pub variance_per_component: Params,
    /// Matching the generic mesh onto the neutral, in order of computation; the last entry is
    /// the match the clone uses. Distances: fleshpoints to the matched surface (`all_*`) and
    /// paired feature points to their vertices (`feature_*`), as in the paper's Table 1.
    pub neutral_match: Vec<MatchIteration>,
    /// The anatomy targets' weights that shaped the generic head before the octree matching
    /// (absent when matched without them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shape_prior: Option<crate::fit::matching::prior::PriorReport>,
    /// The final entry of each `rw` (Table 1).
    pub table1: Vec<MatchIteration>,
    /// Per configuration label: its parameters and the RMS distance, mm, of its markers to their
    /// points on the clone driven by those parameters.
    pub configurations: BTreeMap<String, ConfigurationFit>,
    /// The appearance model, or why there is none.
    pub appearance: serde_json::Value,
    /// Seconds per stage and in total.
    pub stage_seconds: BTreeMap<String, f64>,
    pub total_seconds: f64,
    /// With `--truth`: errors against the true meshes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<TruthScores>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ConfigurationFit {
    pub frame: usize,
    pub params: Params,
    pub rms_mm: f64,
}

/// Mean, 99th percentile and max of a set of distances, mm.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Stat {
    pub mean_mm: f64,
    /// The distance that 99 % of the set stay within (the nearest rank).
    pub p99_mm: f64,
    pub max_mm: f64,
    pub count: usize,
}

impl Stat {
    pub fn of(d: &[f64]) -> Stat {
        if d.is_empty() {
            return Stat::default();
        }
        let mut sorted = d.to_vec();
        sorted.sort_by(f64::total_cmp);
        let rank = (sorted.len() * 99).div_ceil(100).max(1);
        Stat {
            mean_mm: d.iter().sum::<f64>() / d.len() as f64,
            p99_mm: sorted[rank - 1],
            max_mm: sorted[sorted.len() - 1],
            count: d.len(),
        }
    }
}

/// The fitted parameters against the true ones (`truth.ron`), over the configurations.
#[derive(Clone, Debug, Serialize)]
pub struct ParameterRecovery {
    pub configurations: usize,
    /// Per true parameter: R² of the best affine map from the six fitted parameters.
    pub r2: BTreeMap<String, f64>,
    /// Per parameter: Pearson's correlation of the fitted with the true one (no map).
    pub correlation: BTreeMap<String, f64>,
    /// The map, one row per true parameter (DESIGN order): six coefficients of the fitted
    /// parameters, then the offset.
    pub map: Vec<Vec<f64>>,
}

/// Errors against the ground truth of a synthetic session (`--truth DIR`).
#[derive(Clone, Debug, Serialize)]
pub struct TruthScores {
    pub truth: String,
    /// The six parameters against the true ones.
    pub parameters: ParameterRecovery,
    /// Neutral: the true fleshpoints to the matched surface.
    pub neutral_fleshpoints: Stat,
    /// Neutral: matched skin vertices within 10 mm of a bead (the session's `beads`, not the lip
    /// or skull markers), to the true surface.
    pub neutral_skin: Stat,
    /// Where the neutral skin is farthest off (`None` without skin near the beads).
    pub neutral_skin_worst: Option<Worst>,
    /// Neutral: the FDP vertices the session pairs with a marker, matched against true.
    pub neutral_feature_points: Stat,
    /// Neutral: every FDP of the generic head, paired or not (eyes, nose, forehead…).
    pub neutral_all_feature_points: Stat,
    /// Each FDP's error on the neutral (mm), by name.
    pub feature_point_errors_mm: BTreeMap<String, f64>,
    /// All configurations, the clone driven by the fitted parameters: true fleshpoints to the
    /// clone's surface.
    pub articulated_fleshpoints: Stat,
    /// All configurations: clone skin vertices within 10 mm of a bead, to the true surface.
    pub articulated_skin: Stat,
    /// Where, and in which configuration, the articulated skin is farthest off.
    pub articulated_skin_worst: Option<Worst>,
    /// The same per configuration label (mean over its skin vertices near beads).
    pub per_configuration_skin_mean_mm: BTreeMap<String, f64>,
    /// The true linear model's variance explained (noise-free markers) beside ours.
    pub true_variance_explained_markers: f64,
    pub true_variance_explained_skin: f64,
    pub fitted_variance_explained: f64,
    /// Rotation, degrees, and shift, mm, between our bite-plane frame and the truth's.
    pub frame_rotation_deg: f64,
    pub frame_shift_mm: f64,
    /// The clone's four textures against the true ones (neutral, u, a, i).
    pub textures: Vec<TextureScore>,
}

/// The skin vertex whose error is a figure's maximum, and where it lies.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Worst {
    /// The configuration's label (the articulated skin's worst), or `None` (the neutral's).
    pub configuration: Option<String>,
    /// The generic head's skin vertex.
    pub vertex: usize,
    /// Its distance to the true surface (mm).
    pub error_mm: f64,
    /// Where the true vertex lies (the truth's frame, mm).
    pub at_mm: [f64; 3],
    /// The MPEG-4 feature point nearest it on the true skin, and how far (mm): `8.1` is the
    /// upper lip's middle, `2.2` and `2.3` the middles of the inner lips, `2.1` the chin.
    pub nearest_feature_point: String,
    pub feature_point_distance_mm: f64,
    /// Whether it lies on the skin's border (the neck's cut, the rim deep in the mouth): there
    /// the error is how far the fitted border overhangs the true one.
    pub on_border: bool,
}

/// One of the clone's textures against the true one, in luminance levels (0–255), over every
/// texel of the skin's UV islands: those the photos saw and those filled in.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TextureScore {
    pub texture: String,
    pub texels: usize,
    pub mean_abs: f64,
    pub p99_abs: f64,
    /// Texels more than [`FAR_LEVELS`] darker (a dark band or mark) or brighter (a speck, such
    /// as a tooth seen through a lip) than the truth.
    pub far_darker: usize,
    pub far_brighter: usize,
    /// Texels inside the mouth, left out of the figures above.
    pub inside_mouth: usize,
}

/// How far from the truth a texel is "far": a quarter of the range.
pub const FAR_LEVELS: f64 = 60.0;
