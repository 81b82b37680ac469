//! The appearance model (§2.2 of the paper, step 6 of the clone builder): shape-free textures,
//! their linear model on the six parameters, and the three textures \[u\], \[a\], \[i\] with the blend
//! matrix the renderer uses.
//!
//! 1. **Shape-free textures.** Every texel of the skin's UV space lies on one triangle of the
//!    skin; on a configuration's matched mesh it is a 3D point, which the session's pinhole camera
//!    takes to a pixel of that configuration's photo (bilinear sample). The texel is hidden when
//!    its triangle faces away from the camera, when it projects outside the photo, or when a
//!    software z-buffer of the configuration (skin and occluder parts, perspective-correct depth)
//!    holds a nearer surface anywhere in the bilinear footprint (depth tolerance grows with the
//!    pixel's size on the surface at grazing angles). Hidden texels of the neutral are filled by
//!    push-pull from visible neighbours; those of the other configurations from the neutral.
//!    Texels outside the UV islands of the output textures are filled by push-pull as well, so
//!    bilinear filtering on the GPU never bleeds background. Unless asked not to, before the
//!    fill, the lab's lighting is taken out of the seen texels ([`delight`]: a shading of the
//!    normal fitted on the neutral photo divides each photo at its own matched skin's normals),
//!    and a configuration keeps its own colour only where its skin is stretched or compressed
//!    against the neutral's ([`STRAIN_GATE`]); elsewhere it takes the neutral's. Where a
//!    configuration's photo did not see a texel, it takes the neutral's colour darkened by the
//!    texel's compression, at the rate the seen creases show; over [`FEATHER_TEXELS`] at the
//!    edge of what its photo saw, its own colour fades into that, so the edge shows no seam. The
//!    inside of the mouth that no neutral photo saw takes the lips' colour (or [`MUCOSA`]). A lip
//!    texel at the edge of what a photo saw that is much lighter than the lip around it
//!    ([`LIP_LIGHTER`]) took a pixel of the other lip or a tooth where the lips meet, and counts
//!    as unseen; so does a texel within [`NECK_CUT_MM`] of the neck's cut, where the matched
//!    border lies a few millimetres from the true one and a photo's pixel mixes the skin with
//!    the backdrop; and so does a seen texel far brighter than the neutral's
//!    ([`BRIGHTER_THAN_NEUTRAL`]), or, off the lips, brighter and much greyer than it
//!    ([`GREYED_BRIGHTER`], [`GREYED_CHROMA`]): a tooth or a highlight, alone or blended with the
//!    skin.
//! 2. **Linear model.** Per texel, RGB (8-bit sRGB values, as the textures are stored and as the
//!    synthetic truth blends them) is regressed on `[1, a]` — seven textures `T₀ + Σ a_k G_k` —
//!    by weighted least squares: weight 1 where the configuration saw the texel, 10⁻³ where it was
//!    filled (which keeps every texel's system well-posed).
//! 3. **Three textures.** \[u\], \[a\], \[i\] are the (mean) shape-free textures of the configurations
//!    so labelled. The blend `neutral + Σ w_k (T_k − neutral)`, `w = clamp(B·[1, a], 0, 1)` is fit
//!    *directly* on the texture error over visible texels: each configuration's error is a
//!    quadratic in its weights (3×3 Gram over its visible texels); B is first the unclamped
//!    least-squares minimiser of the summed error, then refined by Gauss–Newton steps on the
//!    clamped error (the clamped weights held at their bound), kept only while the clamped error
//!    decreases. The per-configuration best weights (box-constrained to [0, 1], exact) are
//!    reported beside B's.
//! 4. **Report.** Visible fraction and both reconstruction errors per configuration, RMS over
//!    visible skin texels in 8-bit units, also over the lip region when a lip mask is given.

use std::time::Instant;

use glam::DVec3;
use image::{GrayImage, RgbaImage};
use serde::Serialize;

use crate::linalg::solve_spd;
use crate::model::clone::CloneTextures;
use crate::model::mesh::Part;
use crate::model::raster::texel_map;
use crate::params::Params;
use crate::session::CameraCalibration;

mod blend;
pub mod delight;
mod fill;
mod project;

use blend::*;
use delight::{fit_lighting, remove_shading, texel_normals};
pub use fill::{fill_on_surface, luminance, push_pull, SEED_LUMINANCE};
use fill::{vertex_compression, vertex_strain};
use project::*;
pub use project::{shape_free_texture, NECK_CUT_MM};

/// Weight, in the per-texel regression, of a texel a configuration did not see (filled from the
/// neutral).
pub const HIDDEN_WEIGHT: f64 = 1e-3;

/// Depth tolerance (mm) of the visibility test, before the grazing-angle allowance.
pub const DEPTH_TOLERANCE_MM: f64 = 0.5;

/// Texels seen at more than acos(MIN_COS) ≈ 73° from the line of sight count as hidden.
pub const MIN_COS: f64 = 0.3;

/// Luminance levels (of 255) by which a seen texel may be brighter than the neutral's at the
/// same texel before it is taken for a tooth or a highlight and left out.
pub const BRIGHTER_THAN_NEUTRAL: f32 = 45.0;

/// A skin texel (off the lips) seen in a photo brighter than the neutral's by more than
/// [`GREYED_BRIGHTER`] levels whose chroma (largest minus smallest channel) is under
/// [`GREYED_CHROMA`] of the neutral's is taken for a tooth or a highlight blended with the skin
/// and left out. Skin that a configuration stretches or shadows keeps most of its chroma.
pub const GREYED_BRIGHTER: f32 = 10.0;
pub const GREYED_CHROMA: f32 = 0.65;

/// Largest minus smallest channel.
fn chroma(v: &[f32; 3]) -> f32 {
    v[0].max(v[1]).max(v[2]) - v[0].min(v[1]).min(v[2])
}

/// Below this cosine a seen texel is near the silhouette, where a photo's pixel is trusted only
/// when its colour is ordinary skin's ([`SEED_LUMINANCE`] of the median seen).
pub const SILHOUETTE_COS: f64 = 0.5;

/// Pixels around a texel's footprint that must show the same surface (no silhouette, no
/// occluding edge), and how far in depth (mm, plus the texel's own slope allowance) they may be.
pub const EDGE_PIXELS: i64 = 2;
pub const EDGE_DEPTH_MM: f64 = 4.0;

/// Everything the appearance model is built from.
pub struct AppearanceInput<'a> {
    /// The matched neutral skin: its `uvs` and `indices` are used (its positions are not: every
    /// configuration brings its own).
    pub skin: &'a Part,
    /// Other parts (index list, part id) that may hide the skin from the camera.
    pub occluders: Vec<(&'a [u32], usize)>,
    pub configurations: Vec<ConfigurationImage<'a>>,
    /// The photos' calibration; `None`: the images are already shape-free textures.
    pub camera: Option<&'a CameraCalibration>,
    /// Side of the output textures (512 by default in the pipeline).
    pub texture_size: u32,
    /// A UV-space lip mask (`assets/generic/masks/lips.png`, any size; > 127 is lip) for the
    /// report's lip-region errors; `None` leaves them out.
    pub lip_mask: Option<&'a GrayImage>,
    /// Take the photos' lighting out of the textures (see [`delight`]); only with a camera.
    pub remove_lighting: bool,
    /// Per skin vertex, how far inside the mouth it lies (0 in open air): texels inside keep
    /// their colour as photographed, since their darkness is the cavity's, not the lab light's.
    pub inside_mouth: Option<&'a [f32]>,
}

/// One configuration: its label, parameters, matched meshes and image.
pub struct ConfigurationImage<'a> {
    /// `neutral`, `a`, `u`, `i`, `p_a`…
    pub label: &'a str,
    /// Its six parameters (guided-PCA scores, neutral = 0).
    pub params: Params,
    /// The matched skin of this configuration, one per skin vertex (mm): in the camera
    /// calibration's frame (the lab's, where the head stood in the photo), or in any frame
    /// when the image is a shape-free texture.
    pub skin_positions: &'a [[f64; 3]],
    /// The occluders' positions in this configuration, in the order of `occluders`.
    pub other_positions: Vec<&'a [[f64; 3]]>,
    /// The photo, or the shape-free texture when there is no camera.
    pub image: &'a RgbaImage,
}

/// The clone's appearance: what `textures/` and `speaker.ron`'s `texture_blend` hold.
pub struct AppearanceModel {
    pub textures: CloneTextures,
    /// `w = B·[1, a]` (clamped to [0, 1] by the renderer).
    pub blend: [[f64; 7]; 3],
    pub report: AppearanceReport,
}

/// The fit report's `appearance`.
#[derive(Clone, Debug, Serialize)]
pub struct AppearanceReport {
    pub texture_size: u32,
    /// How B was fit.
    pub blend_method: String,
    /// Over all configurations pooled: RMS (8-bit units) over visible skin texels of the
    /// 7-texture linear model and of the 3-texture blend (with the renderer's clamping).
    pub linear_rms: f64,
    pub blend_rms: f64,
    /// The same over the lip region (when a lip mask was given).
    pub linear_lips_rms: Option<f64>,
    pub blend_lips_rms: Option<f64>,
    pub configurations: Vec<ConfigurationAppearance>,
    /// The lighting taken out of the photos, when it was.
    pub lighting: Option<LightingReport>,
    pub seconds: f64,
}

/// The fit report's `appearance.lighting`: the shading fitted on the neutral photo.
#[derive(Clone, Debug, Serialize)]
pub struct LightingReport {
    /// Degree of the spherical harmonics, and their coefficients per channel (R, G, B) in the
    /// basis of `delight`, linear light, lab frame.
    pub degree: usize,
    pub coefficients: Vec<Vec<f64>>,
    /// Seen texels of the neutral the fit kept, and those it left out as not skin-coloured.
    pub texels: usize,
    pub outliers: usize,
    /// RMS of the fit over the kept texels, relative to the mean shading.
    pub relative_rms: f64,
    /// Median and robust standard deviation of the seen skin's luminance over its modelled
    /// shading (its albedo relative to the fit's).
    pub ratio_median: f64,
    pub ratio_sigma: f64,
    /// Per configuration, seen texels in too deep a shadow to divide, and highlights or dark
    /// pixels towards the silhouette (left to the fill).
    pub shadowed: Vec<usize>,
    pub highlights: Vec<usize>,
    /// Relative darkening of the linear luminance per unit of compression, fitted on the seen
    /// creases, and how many seen texels it was fitted on (see `Creases`).
    pub crease_darkening: f64,
    pub crease_texels: usize,
}

/// One configuration's line of the appearance report.
#[derive(Clone, Debug, Serialize)]
pub struct ConfigurationAppearance {
    pub label: String,
    /// Fraction of the skin's texels (inside the UV islands) the camera saw.
    pub visible_fraction: f64,
    pub linear_rms: f64,
    pub blend_rms: f64,
    pub linear_lips_rms: Option<f64>,
    pub blend_lips_rms: Option<f64>,
    /// `clamp(B·[1, a])`, the renderer's weights of \[u\], \[a\], \[i\].
    pub weights: [f64; 3],
    /// The best weights in [0, 1]³ for this configuration alone.
    pub best_weights: [f64; 3],
}

/// What can be wrong with the appearance input. Each message names what was expected.
#[derive(Debug, thiserror::Error)]
pub enum AppearanceError {
    #[error("appearance: no configurations were given (at least `neutral`, `u`, `a` and `i` are needed)")]
    NoConfigurations,
    #[error("appearance: texture size {0} is outside 8..=8192 texels")]
    TextureSize(u32),
    #[error(
        "appearance: the skin has {positions} positions but {uvs} UVs (one UV per vertex expected)"
    )]
    SkinUvs { positions: usize, uvs: usize },
    #[error("appearance: the skin's index list refers to vertex {index} of {vertices}")]
    SkinIndex { index: u32, vertices: usize },
    #[error("appearance: the session camera is malformed (expected 4 intrinsics, a 16-value pose and a 2-value size, fx and fy non-zero)")]
    Camera,
    #[error("appearance: configuration `{label}`: its image is {got:?} pixels but the session's camera calibration says {expected:?}")]
    ImageSize {
        label: String,
        got: (u32, u32),
        expected: (u32, u32),
    },
    #[error("appearance: configuration `{label}`: its image is empty")]
    EmptyImage { label: String },
    #[error("appearance: no configuration is labelled `{0}` (the clone's textures need `neutral`, `u`, `a` and `i`)")]
    MissingLabel(String),
    #[error("appearance: configuration `{label}`: {what} has {got} vertices, expected {expected}")]
    VertexCount {
        label: String,
        what: String,
        got: usize,
        expected: usize,
    },
    #[error("appearance: configuration `{label}`: {got} occluder position lists for {expected} occluders")]
    OccluderCount {
        label: String,
        got: usize,
        expected: usize,
    },
    #[error("appearance: configuration `{label}`: a parameter or position is not finite")]
    NotFinite { label: String },
}

/// A configuration's shape-free texture: RGB (8-bit units, as f32) per texel, row-major, and
/// whether the camera saw the texel (always false outside the UV islands).
#[derive(Clone, Debug)]
pub struct ShapeFree {
    pub rgb: Vec<[f32; 3]>,
    pub visible: Vec<bool>,
    /// Seen towards the silhouette (below [`SILHOUETTE_COS`]), where a photo's pixel may mix
    /// the skin with what lies beside it.
    pub oblique: Vec<bool>,
}

/// Ridge of the appearance model's normal equations, relative to their mean diagonal: it keeps
/// a texel's system solvable when the configurations that saw it do not span the parameters.
const RIDGE: f64 = 1e-10;

fn design(params: &Params) -> [f64; 7] {
    let mut x = [1.0; 7];
    x[1..].copy_from_slice(params);
    x
}

/// Checks what the appearance model is built from before anything is computed: sizes, indices,
/// the camera, and every configuration's positions (finite, one per vertex).
fn check(input: &AppearanceInput) -> Result<(), AppearanceError> {
    let configs = &input.configurations;
    if configs.is_empty() {
        return Err(AppearanceError::NoConfigurations);
    }
    let size = input.texture_size;
    if !(8..=8192).contains(&size) {
        return Err(AppearanceError::TextureSize(size));
    }
    let skin = input.skin;
    let nv = skin.uvs.len();
    if input.camera.is_some() && skin.positions.len() != nv {
        return Err(AppearanceError::SkinUvs {
            positions: skin.positions.len(),
            uvs: nv,
        });
    }
    if let Some(&index) = skin.indices.iter().find(|&&i| i as usize >= nv) {
        return Err(AppearanceError::SkinIndex {
            index,
            vertices: nv,
        });
    }
    if let Some(cam) = input.camera {
        Pinhole::of(cam)?;
    }
    for c in configs {
        let label = c.label.to_string();
        if c.params.iter().any(|v| !v.is_finite()) {
            return Err(AppearanceError::NotFinite { label });
        }
        if input.camera.is_none() {
            continue;
        }
        if c.skin_positions.len() != nv {
            return Err(AppearanceError::VertexCount {
                label,
                what: "the skin".into(),
                got: c.skin_positions.len(),
                expected: nv,
            });
        }
        if c.other_positions.len() != input.occluders.len() {
            return Err(AppearanceError::OccluderCount {
                label,
                got: c.other_positions.len(),
                expected: input.occluders.len(),
            });
        }
        for ((indices, part), pos) in input.occluders.iter().zip(&c.other_positions) {
            let need = indices.iter().map(|&i| i as usize + 1).max().unwrap_or(0);
            if pos.len() < need {
                return Err(AppearanceError::VertexCount {
                    label,
                    what: format!("occluder part {part}"),
                    got: pos.len(),
                    expected: need,
                });
            }
        }
        if c.skin_positions
            .iter()
            .chain(c.other_positions.iter().flat_map(|p| p.iter()))
            .any(|p| p.iter().any(|v| !v.is_finite()))
        {
            return Err(AppearanceError::NotFinite { label });
        }
    }
    Ok(())
}

/// Per configuration, the squared error of the per-texel linear model `T₀ + Σ a_k G_k` over the
/// texels it saw: [all, lips]. Each texel's model is the weighted least squares of the
/// configurations (weight 1 where seen, [`HIDDEN_WEIGHT`] where filled).
fn linear_model_errors(
    configs: &[ConfigurationImage],
    textures: &[ShapeFree],
    inside: &[bool],
    lips: Option<&[bool]>,
) -> Vec<[f64; 2]> {
    let xs: Vec<[f64; 7]> = configs.iter().map(|c| design(&c.params)).collect();
    let mut linear_err = vec![[0.0f64; 2]; configs.len()]; // [all, lips] sums of squares
    let mut full_gram = vec![0.0; 49];
    for x in &xs {
        for i in 0..7 {
            for j in 0..7 {
                full_gram[i * 7 + j] += x[i] * x[j];
            }
        }
    }
    // (XᵀX)⁻¹ for texels every configuration saw.
    let mut full_inv = [[0.0f64; 7]; 7];
    for (i, row) in full_inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    solve_spd(7, &full_gram, RIDGE, &mut full_inv);
    let mut gram = vec![0.0; 49];
    for k in 0..inside.len() {
        if !inside[k] {
            continue;
        }
        let all_seen = textures.iter().all(|t| t.visible[k]);
        let mut rhs = [[0.0f64; 3]; 7];
        for (c, x) in xs.iter().enumerate() {
            let w = if textures[c].visible[k] {
                1.0
            } else {
                HIDDEN_WEIGHT
            };
            let y = textures[c].rgb[k];
            for i in 0..7 {
                for ch in 0..3 {
                    rhs[i][ch] += w * x[i] * y[ch] as f64;
                }
            }
        }
        let beta: [[f64; 3]; 7] = if all_seen {
            let mut out = [[0.0; 3]; 7];
            for i in 0..7 {
                for j in 0..7 {
                    for ch in 0..3 {
                        out[i][ch] += full_inv[i][j] * rhs[j][ch];
                    }
                }
            }
            out
        } else {
            gram.iter_mut().for_each(|g| *g = 0.0);
            for (c, x) in xs.iter().enumerate() {
                let w = if textures[c].visible[k] {
                    1.0
                } else {
                    HIDDEN_WEIGHT
                };
                for i in 0..7 {
                    for j in 0..=i {
                        gram[i * 7 + j] += w * x[i] * x[j];
                    }
                }
            }
            for i in 0..7 {
                for j in 0..i {
                    gram[j * 7 + i] = gram[i * 7 + j];
                }
            }
            let mut out = rhs;
            solve_spd(7, &gram, RIDGE, &mut out);
            out
        };
        for (c, x) in xs.iter().enumerate() {
            if !textures[c].visible[k] {
                continue;
            }
            let y = textures[c].rgb[k];
            let mut e2 = 0.0;
            for ch in 0..3 {
                let pred: f64 = (0..7).map(|i| beta[i][ch] * x[i]).sum();
                e2 += (pred - y[ch] as f64).powi(2);
            }
            linear_err[c][0] += e2;
            if lips.is_some_and(|l| l[k]) {
                linear_err[c][1] += e2;
            }
        }
    }
    linear_err
}

/// The arithmetic [`at_texels`] and [`smoothstep`] need, for `f32` and `f64` alike.
pub(crate) trait Real:
    Copy
    + PartialOrd
    + From<f32>
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::iter::Sum
{
}

impl Real for f32 {}
impl Real for f64 {}

/// A per-vertex quantity of the skin at each texel, interpolated over the texel's triangle; 0
/// outside the UV islands.
pub(crate) fn at_texels<T: Real>(
    map: &[Option<(u32, [f32; 3])>],
    indices: &[u32],
    value: impl Fn(usize) -> T,
) -> Vec<T> {
    map.iter()
        .map(|m| {
            let Some((t, w)) = *m else {
                return T::from(0.0);
            };
            (0..3)
                .map(|j| T::from(w[j]) * value(indices[3 * t as usize + j] as usize))
                .sum()
        })
        .collect()
}

/// The cubic smooth step from `lo` (0) to `hi` (1).
fn smoothstep<T: Real>(lo: T, hi: T, x: T) -> T {
    let (zero, one) = (T::from(0.0), T::from(1.0));
    let mut t = (x - lo) / (hi - lo);
    if t < zero {
        t = zero;
    }
    if t > one {
        t = one;
    }
    t * t * (T::from(3.0) - T::from(2.0) * t)
}

/// Texels deeper inside the mouth than this (see [`AppearanceInput::inside_mouth`]) keep their
/// colour as photographed.
pub const INSIDE_MOUTH: f32 = 0.05;

/// Creases: compressed skin darkens. Fitted on the texels a photo saw, as the relative drop of
/// linear luminance from the neutral's per unit of compression, and used for the texels a
/// configuration's photo did not see, which would otherwise take the neutral's colour.
struct Creases {
    /// Per configuration, per texel: the compression of its skin against the neutral's.
    compression: Vec<Vec<f32>>,
    /// Relative darkening per unit of compression (≥ 0).
    darkening: f64,
    texels: usize,
}

impl Creases {
    fn fit(
        input: &AppearanceInput,
        map: &[Option<(u32, [f32; 3])>],
        neutral_ids: &[usize],
        textures: &[ShapeFree],
        neutral: &[[f32; 3]],
        lips: Option<&[bool]>,
        mouth_depth: Option<&[f32]>,
    ) -> Creases {
        let configs = &input.configurations;
        let indices = &input.skin.indices;
        let compression: Vec<Vec<f32>> = configs
            .iter()
            .map(|c| {
                if c.label == "neutral" {
                    return vec![0.0; map.len()];
                }
                let q = vertex_compression(
                    configs[neutral_ids[0]].skin_positions,
                    c.skin_positions,
                    indices,
                );
                at_texels(map, indices, |v| q[v] as f32)
            })
            .collect();
        let (mut sxy, mut sxx, mut n) = (0.0f64, 0.0f64, 0usize);
        for (c, t) in textures.iter().enumerate() {
            for k in 0..map.len() {
                let q = compression[c][k] as f64;
                if !t.visible[k]
                    || q < 0.02
                    || lips.is_some_and(|l| l[k])
                    || mouth_depth.is_some_and(|d| d[k] > INSIDE_MOUTH)
                {
                    continue;
                }
                let lin = |v: &[f32; 3]| (luminance(v) as f64 / 255.0).powf(2.2);
                let base = lin(&neutral[k]);
                if base <= 1e-4 {
                    continue;
                }
                let y = 1.0 - lin(&t.rgb[k]) / base;
                sxy += q * y;
                sxx += q * q;
                n += 1;
            }
        }
        Creases {
            compression,
            darkening: if n >= 100 && sxx > 0.0 {
                (sxy / sxx).max(0.0)
            } else {
                0.0
            },
            texels: n,
        }
    }

    fn darken(&self, rgb: [f32; 3], compression: f32) -> [f32; 3] {
        let f = (1.0 - self.darkening * compression as f64).clamp(0.3, 1.0);
        // Linear light scaled by f is sRGB scaled by about f^(1/2.2).
        let s = f.powf(1.0 / 2.2) as f32;
        rgb.map(|v| v * s)
    }
}

/// Strain (relative change of an edge's length against the neutral) below which a
/// configuration's texels keep the neutral's colour, and above which they keep their own; a
/// smooth step between.
pub const STRAIN_GATE: (f64, f64) = (0.05, 0.15);

/// Per texel, how much of a configuration's own colour (rather than the neutral's) its texture
/// keeps: the smooth step of [`STRAIN_GATE`] over the strain of its skin (`positions`) against
/// the neutral's, interpolated from the vertices.
fn change_gate(
    neutral: &[[f64; 3]],
    positions: &[[f64; 3]],
    indices: &[u32],
    map: &[Option<(u32, [f32; 3])>],
) -> Vec<f32> {
    let strain = vertex_strain(neutral, positions, indices);
    let (lo, hi) = STRAIN_GATE;
    at_texels(map, indices, |v| strain[v])
        .into_iter()
        .map(|s| smoothstep(lo, hi, s) as f32)
        .collect()
}

/// How far, in texels of a 1024² texture (scaled with the size), a configuration's own colour
/// takes to rise from the colour of its unseen texels at the edge of what its photo saw.
pub const FEATHER_TEXELS: f64 = 8.0;

/// Per texel, from 0 at the edge of what a photo saw (`visible`, next to an unseen texel of the
/// UV islands) to 1 at [`FEATHER_TEXELS`] (scaled to `size`) inside it: a smooth step over the
/// 4-connected distance. The lips (`lips`) keep 1: their edges have their own rules.
fn edge_feather(visible: &[bool], inside: &[bool], lips: Option<&[bool]>, size: usize) -> Vec<f32> {
    let reach = (FEATHER_TEXELS * size as f64 / 1024.0).round().max(1.0) as usize;
    let mut dist = vec![usize::MAX; size * size];
    let mut frontier: Vec<usize> = Vec::new();
    for k in 0..size * size {
        if inside[k] && !visible[k] {
            dist[k] = 0;
            frontier.push(k);
        }
    }
    for d in 1..=reach {
        let mut next = Vec::new();
        for &k in &frontier {
            let (r, c) = (k / size, k % size);
            let around = [
                (r > 0).then(|| k - size),
                (r + 1 < size).then(|| k + size),
                (c > 0).then(|| k - 1),
                (c + 1 < size).then(|| k + 1),
            ];
            for n in around.into_iter().flatten() {
                if visible[n] && dist[n] == usize::MAX {
                    dist[n] = d;
                    next.push(n);
                }
            }
        }
        frontier = next;
    }
    (0..size * size)
        .map(|k| {
            if lips.is_some_and(|l| l[k]) || dist[k] == usize::MAX {
                1.0
            } else {
                smoothstep(0.0, reach as f64, dist[k] as f64) as f32
            }
        })
        .collect()
}

/// Per texel, how far inside the mouth it lies ([`AppearanceInput::inside_mouth`] interpolated
/// over the texel's triangle; 0 outside the UV islands).
fn texel_mouth_depth(depth: &[f32], indices: &[u32], map: &[Option<(u32, [f32; 3])>]) -> Vec<f32> {
    at_texels(map, indices, |v| {
        depth.get(v).copied().unwrap_or(0.0) as f64
    })
    .into_iter()
    .map(|d| d as f32)
    .collect()
}

/// The colour of the inside of the mouth where no photo saw it: the lips' (the mean of the
/// texels of the lip mask that the neutral photos saw, out of the mouth), the same wet red
/// lining carried on inwards; [`MUCOSA`] without a lip mask or when fewer than 50 were seen.
fn mucosa_colour(
    textures: &[ShapeFree],
    neutral_ids: &[usize],
    lips: Option<&[bool]>,
    depth: &[f32],
) -> [f32; 3] {
    let mut sum = [0.0f64; 3];
    let mut n = 0usize;
    if let Some(lips) = lips {
        for &c in neutral_ids {
            let t = &textures[c];
            for k in 0..depth.len() {
                if lips[k] && depth[k] <= INSIDE_MOUTH && t.visible[k] {
                    for (s, v) in sum.iter_mut().zip(t.rgb[k]) {
                        *s += v as f64;
                    }
                    n += 1;
                }
            }
        }
    }
    if n < 50 {
        MUCOSA
    } else {
        sum.map(|v| (v / n as f64) as f32)
    }
}

/// How much lighter than the seen lip around it, in 8-bit levels of luminance, a lip texel at
/// the edge of what a photo saw may be before it counts as not the lip's own colour; the lip
/// around it is the median of the seen lip texels within [`LIP_WINDOW`] texels each way.
pub const LIP_LIGHTER: f32 = 15.0;
pub const LIP_WINDOW: usize = 3;

/// Marks unseen the lip texels at the edge of what a photo saw (next to an unseen lip texel) that
/// it saw much lighter than the lip around them. Where the lips meet, such a texel faces away from
/// the camera at a grazing angle; a millimetre of error in the matched surface takes it to a pixel
/// of the other lip's lit rim or of a tooth, and taking the lighting out multiplies that further,
/// since its own normal faces away from the light. Filled from the seen lip beside it instead, it
/// no longer shows as a pale fleck where the closed lips press together. Returns how many were
/// dropped.
fn drop_light_lip_texels(texture: &mut ShapeFree, lips: &[bool], size: usize) -> usize {
    let around = |k: usize, reach: usize| {
        let (r, c) = (k / size, k % size);
        let rows = r.saturating_sub(reach)..(r + reach + 1).min(size);
        rows.flat_map(move |rr| {
            (c.saturating_sub(reach)..(c + reach + 1).min(size)).map(move |cc| rr * size + cc)
        })
    };
    let lum = |k: usize| luminance(&texture.rgb[k]);
    let seen = |k: usize| lips[k] && texture.visible[k];
    let mut dropped = Vec::new();
    let mut window = Vec::new();
    for k in (0..lips.len()).filter(|&k| seen(k)) {
        if !around(k, 1).any(|j| lips[j] && !texture.visible[j]) {
            continue;
        }
        window.clear();
        window.extend(
            around(k, LIP_WINDOW)
                .filter(|&j| j != k && seen(j))
                .map(lum),
        );
        if window.len() < 6 {
            continue;
        }
        window.sort_by(f32::total_cmp);
        if lum(k) > window[window.len() / 2] + LIP_LIGHTER {
            dropped.push(k);
        }
    }
    for &k in &dropped {
        texture.visible[k] = false;
        texture.rgb[k] = [0.0; 3];
    }
    dropped.len()
}

/// The inside of the mouth, in 8-bit sRGB levels, when nothing better is known: a lip red.
pub const MUCOSA: [f32; 3] = [175.0, 95.0, 100.0];

/// Depth inside the mouth from which an unseen texel takes the mucosa's colour in full (it
/// blends in from [`INSIDE_MOUTH`]).
pub const MUCOSA_DEPTH: f32 = 0.3;

/// Fits the lighting on the first neutral photo and divides every configuration's seen texels
/// by it, each at its own matched skin's normals (see [`delight`]). `None` when the neutral saw
/// too little to fit it.
fn remove_lighting(
    input: &AppearanceInput,
    map: &[Option<(u32, [f32; 3])>],
    mouth_depth: Option<&[f32]>,
    neutral_ids: &[usize],
    textures: &mut [ShapeFree],
) -> Option<LightingReport> {
    let configs = &input.configurations;
    let indices = &input.skin.indices;
    let first = neutral_ids[0];
    let neutral_normals = texel_normals(configs[first].skin_positions, indices, map);
    let light = fit_lighting(&textures[first], &neutral_normals)?;
    let as_photographed: Vec<bool> = match mouth_depth {
        Some(depth) => depth.iter().map(|&d| d > INSIDE_MOUTH).collect(),
        None => vec![false; map.len()],
    };
    let unseen: Vec<[usize; 2]> = textures
        .iter_mut()
        .zip(configs)
        .enumerate()
        .map(|(i, (t, c))| {
            let own;
            let normals = if i == first {
                &neutral_normals
            } else {
                own = texel_normals(c.skin_positions, indices, map);
                &own
            };
            remove_shading(t, normals, &light, &as_photographed)
        })
        .collect();
    Some(LightingReport {
        degree: delight::DEGREE,
        coefficients: light.coefficients.iter().map(|c| c.to_vec()).collect(),
        texels: light.texels,
        outliers: light.outliers,
        relative_rms: light.relative_rms,
        ratio_median: light.ratio_median,
        ratio_sigma: light.ratio_sigma,
        shadowed: unseen.iter().map(|u| u[0]).collect(),
        highlights: unseen.iter().map(|u| u[1]).collect(),
        crease_darkening: 0.0,
        crease_texels: 0,
    })
}

/// Builds the appearance model; `progress(done, total)` after each configuration and stage.
pub fn build_appearance(
    input: &AppearanceInput,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<AppearanceModel, AppearanceError> {
    let start = Instant::now();
    let configs = &input.configurations;
    check(input)?;
    let size = input.texture_size as usize;
    let skin = input.skin;
    let with_label = |l: &str| -> Result<Vec<usize>, AppearanceError> {
        let v: Vec<usize> = (0..configs.len())
            .filter(|&c| configs[c].label == l)
            .collect();
        if v.is_empty() {
            Err(AppearanceError::MissingLabel(l.to_string()))
        } else {
            Ok(v)
        }
    };
    let neutral_ids = with_label("neutral")?;
    let uai = [with_label("u")?, with_label("a")?, with_label("i")?];

    let total = configs.len() + 2;
    let map = texel_map(skin, size);
    let inside: Vec<bool> = map.iter().map(|m| m.is_some()).collect();
    let n_inside = inside.iter().filter(|&&b| b).count().max(1);
    let lips: Option<Vec<bool>> = input.lip_mask.map(|m| {
        let m = if m.dimensions() == (size as u32, size as u32) {
            m.clone()
        } else {
            image::imageops::resize(
                m,
                size as u32,
                size as u32,
                image::imageops::FilterType::Triangle,
            )
        };
        m.as_raw()
            .iter()
            .zip(&inside)
            .map(|(&v, &i)| i && v > 127)
            .collect()
    });

    // 1. Shape-free textures.
    let mut textures = Vec::with_capacity(configs.len());
    for (c, config) in configs.iter().enumerate() {
        textures.push(shape_free_texture(
            skin,
            &input.occluders,
            config,
            input.camera,
            &map,
            size,
        )?);
        progress(c + 1, total);
    }
    // Near the neck's cut a photo's pixel mixes the skin with the backdrop: left to the fill.
    if input.camera.is_some() {
        let cut = project::near_neck_cut(&skin.positions, &skin.indices, &map, NECK_CUT_MM);
        for t in textures.iter_mut() {
            for (k, &c) in cut.iter().enumerate() {
                if c {
                    t.visible[k] = false;
                }
            }
        }
    }
    let delight = input.remove_lighting && input.camera.is_some();
    let mouth_depth: Option<Vec<f32>> = input
        .inside_mouth
        .filter(|_| delight)
        .map(|d| texel_mouth_depth(d, &skin.indices, &map));
    let mut lighting = if delight {
        remove_lighting(
            input,
            &map,
            mouth_depth.as_deref(),
            &neutral_ids,
            &mut textures,
        )
    } else {
        None
    };
    // Where the lips meet, what a photo saw at the edge of the seen lip may be the other lip's
    // lit rim or a tooth, not this lip.
    if let Some(lips) = lips.as_deref() {
        for t in textures.iter_mut() {
            drop_light_lip_texels(t, lips, size);
        }
    }
    // The neutral: mean of the neutral configurations where seen, push-pull elsewhere.
    let mut neutral = vec![[0.0f32; 3]; size * size];
    let mut neutral_seen = vec![false; size * size];
    for k in 0..size * size {
        let seen: Vec<&ShapeFree> = neutral_ids
            .iter()
            .map(|&c| &textures[c])
            .filter(|t| t.visible[k])
            .collect();
        if !seen.is_empty() {
            let n = seen.len() as f32;
            neutral[k] = [0, 1, 2].map(|ch| seen.iter().map(|t| t.rgb[k][ch]).sum::<f32>() / n);
            neutral_seen[k] = true;
        }
    }
    // Texels no photo saw take the colour of the nearest seen skin *on the surface* (a smooth
    // colour field over 3D cells), so that the two sides of a UV seam agree; push-pull then only
    // dilates the islands' borders.
    fill_on_surface(
        &mut neutral,
        &mut neutral_seen,
        &map,
        configs[neutral_ids[0]].skin_positions,
        &input.skin.indices,
    );
    // What no photo saw inside the mouth is mucosa, not the skin the fill spreads from outside
    // (a viewer without a cavity term of its own shows these texels at open vowels).
    if let Some(depth) = &mouth_depth {
        let mucosa = mucosa_colour(&textures, &neutral_ids, lips.as_deref(), depth);
        for (k, &d) in depth.iter().enumerate() {
            if d > INSIDE_MOUTH && !neutral_ids.iter().any(|&c| textures[c].visible[k]) {
                let w = smoothstep(INSIDE_MOUTH, MUCOSA_DEPTH, d);
                neutral[k] = [0, 1, 2].map(|ch| neutral[k][ch] + w * (mucosa[ch] - neutral[k][ch]));
            }
        }
    }
    push_pull(&mut neutral, &neutral_seen, size);
    // What a configuration's photo did not see takes the neutral's colour, darkened where its
    // skin is compressed as the seen creases say.
    let creases = delight.then(|| {
        Creases::fit(
            input,
            &map,
            &neutral_ids,
            &textures,
            &neutral,
            lips.as_deref(),
            mouth_depth.as_deref(),
        )
    });
    if let (Some(report), Some(cr)) = (lighting.as_mut(), &creases) {
        report.crease_darkening = cr.darkening;
        report.crease_texels = cr.texels;
    }
    for (c, t) in textures.iter_mut().enumerate() {
        // A configuration's colour differs from the neutral's only where its skin is stretched
        // or compressed (creases, thinning lips); elsewhere a difference is the photo's light or
        // a misregistration at a grazing angle, and it would blot the face as the weights move.
        // Towards the edge of what its photo saw, a configuration's own colour gives way to the
        // colour its unseen texels take, so that no seam shows where the photo's view ends.
        let gate = (delight && configs[c].label != "neutral").then(|| {
            let strain = change_gate(
                configs[neutral_ids[0]].skin_positions,
                configs[c].skin_positions,
                &skin.indices,
                &map,
            );
            (
                strain,
                edge_feather(&t.visible, &inside, lips.as_deref(), size),
            )
        });
        let unseen = |k: usize| match &creases {
            Some(cr) => cr.darken(neutral[k], cr.compression[c][k]),
            None => neutral[k],
        };
        for k in 0..size * size {
            if !inside[k] {
                continue;
            }
            if let (Some((g, f)), true) = (&gate, t.visible[k]) {
                let own =
                    [0, 1, 2].map(|ch| neutral[k][ch] + g[k] * (t.rgb[k][ch] - neutral[k][ch]));
                t.rgb[k] = if f[k] < 1.0 {
                    let u = unseen(k);
                    [0, 1, 2].map(|ch| u[ch] + f[k] * (own[ch] - u[ch]))
                } else {
                    own
                };
            }
            // Far brighter than the neutral skin at the same texel is a tooth seen past a lip
            // whose matched edge is a little off the true one (or a highlight), not the skin:
            // such a texel is treated as unseen. So is skin that is brighter and has lost much
            // of its colour: a tooth or a highlight blended into the pixel with the skin.
            // (Photos only: a texture given shape-free is the user's own colour.)
            let on_lips = lips.as_deref().is_some_and(|l| l[k]);
            let (lum, lum_n) = (luminance(&t.rgb[k]), luminance(&neutral[k]));
            let greyed = input.camera.is_some()
                && !on_lips
                && lum > lum_n + GREYED_BRIGHTER
                && chroma(&t.rgb[k]) < GREYED_CHROMA * chroma(&neutral[k]);
            if t.visible[k] && (lum > lum_n + BRIGHTER_THAN_NEUTRAL || greyed) {
                t.visible[k] = false;
            }
            if !t.visible[k] {
                t.rgb[k] = unseen(k);
            }
        }
    }

    // 2. The linear model, texel by texel.
    let xs: Vec<[f64; 7]> = configs.iter().map(|c| design(&c.params)).collect();
    let n_cfg = configs.len();
    let linear_err = linear_model_errors(configs, &textures, &inside, lips.as_deref());
    progress(configs.len() + 1, total);

    // 3. The three textures and the blend.
    let mean_of = |ids: &[usize]| -> Vec<[f32; 3]> {
        let n = ids.len() as f32;
        (0..size * size)
            .map(|k| {
                [0, 1, 2].map(|ch| ids.iter().map(|&c| textures[c].rgb[k][ch]).sum::<f32>() / n)
            })
            .collect()
    };
    let tk: [Vec<[f32; 3]>; 3] = [mean_of(&uai[0]), mean_of(&uai[1]), mean_of(&uai[2])];
    let quads: Vec<BlendQuadratic> = (0..n_cfg)
        .map(|c| {
            let mut q = BlendQuadratic {
                h: [[0.0; 3]; 3],
                g: [0.0; 3],
                e0: 0.0,
                x: xs[c],
            };
            let t = &textures[c];
            for k in 0..size * size {
                if !t.visible[k] {
                    continue;
                }
                for ch in 0..3 {
                    let n = neutral[k][ch] as f64;
                    let r = t.rgb[k][ch] as f64 - n;
                    let d = [0, 1, 2].map(|i| tk[i][k][ch] as f64 - n);
                    q.e0 += r * r;
                    for i in 0..3 {
                        q.g[i] += d[i] * r;
                        for j in 0..3 {
                            q.h[i][j] += d[i] * d[j];
                        }
                    }
                }
            }
            q
        })
        .collect();
    let blend = fit_blend(&quads);
    let weights: Vec<[f64; 3]> = xs.iter().map(|x| clamped_weights(&blend, x)).collect();
    let mut blend_err = vec![[0.0f64; 2]; n_cfg];
    let mut counts = vec![[0usize; 2]; n_cfg];
    for (c, t) in textures.iter().enumerate() {
        let w = weights[c];
        for k in 0..size * size {
            if !t.visible[k] {
                continue;
            }
            let in_lips = lips.as_ref().is_some_and(|l| l[k]);
            let mut e2 = 0.0;
            for ch in 0..3 {
                let n = neutral[k][ch] as f64;
                let pred = n
                    + (0..3)
                        .map(|i| w[i] * (tk[i][k][ch] as f64 - n))
                        .sum::<f64>();
                e2 += (pred - t.rgb[k][ch] as f64).powi(2);
            }
            blend_err[c][0] += e2;
            counts[c][0] += 1;
            if in_lips {
                blend_err[c][1] += e2;
                counts[c][1] += 1;
            }
        }
    }
    progress(total, total);

    // 4. Report and output textures.
    let rms = |sum: f64, n: usize| {
        if n == 0 {
            0.0
        } else {
            (sum / (3 * n) as f64).sqrt()
        }
    };
    let has_lips = lips.is_some();
    let opt = |sum: f64, n: usize| {
        if has_lips && n > 0 {
            Some(rms(sum, n))
        } else {
            None
        }
    };
    let lines: Vec<ConfigurationAppearance> = (0..n_cfg)
        .map(|c| ConfigurationAppearance {
            label: configs[c].label.to_string(),
            visible_fraction: counts[c][0] as f64 / n_inside as f64,
            linear_rms: rms(linear_err[c][0], counts[c][0]),
            blend_rms: rms(blend_err[c][0], counts[c][0]),
            linear_lips_rms: opt(linear_err[c][1], counts[c][1]),
            blend_lips_rms: opt(blend_err[c][1], counts[c][1]),
            weights: weights[c],
            best_weights: box_qp(&quads[c].h, &quads[c].g),
        })
        .collect();
    let sum = |v: &[[f64; 2]], i: usize| v.iter().map(|e| e[i]).sum::<f64>();
    let cnt = |i: usize| counts.iter().map(|n| n[i]).sum::<usize>();
    let to_image = |mut v: Vec<[f32; 3]>| -> RgbaImage {
        push_pull(&mut v, &inside, size);
        let raw: Vec<u8> = v
            .iter()
            .flat_map(|p| {
                let [r, g, b] = p.map(|x| x.round().clamp(0.0, 255.0) as u8);
                [r, g, b, 255]
            })
            .collect();
        RgbaImage::from_raw(size as u32, size as u32, raw).expect("size² RGBA texels")
    };
    let [tu, ta, ti] = tk;
    let report = AppearanceReport {
        texture_size: size as u32,
        blend_method: "B fit directly on the texture error over visible texels: unclamped least \
                       squares, then Gauss-Newton on the renderer's clamped weights"
            .into(),
        linear_rms: rms(sum(&linear_err, 0), cnt(0)),
        blend_rms: rms(sum(&blend_err, 0), cnt(0)),
        linear_lips_rms: opt(sum(&linear_err, 1), cnt(1)),
        blend_lips_rms: opt(sum(&blend_err, 1), cnt(1)),
        configurations: lines,
        lighting,
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok(AppearanceModel {
        textures: CloneTextures {
            neutral: to_image(neutral),
            u: to_image(tu),
            a: to_image(ta),
            i: to_image(ti),
        },
        blend,
        report,
    })
}

#[cfg(test)]
mod tests;
