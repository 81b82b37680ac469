//! The appearance model (§2.2 of the paper, step 6 of the clone builder): shape-free textures,
//! their linear model on the six parameters, and the three textures [u], [a], [i] with the blend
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
//!    bilinear filtering on the GPU never bleeds background.
//! 2. **Linear model.** Per texel, RGB (8-bit sRGB values, as the textures are stored and as the
//!    synthetic truth blends them) is regressed on `[1, a]` — seven textures `T₀ + Σ a_k G_k` —
//!    by weighted least squares: weight 1 where the configuration saw the texel, 10⁻³ where it was
//!    filled (which keeps every texel's system well-posed).
//! 3. **Three textures.** [u], [a], [i] are the (mean) shape-free textures of the configurations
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

use image::{GrayImage, RgbaImage};
use serde::Serialize;

use crate::model::clone::CloneTextures;
use crate::model::mesh::Part;
use crate::params::Params;
use crate::session::CameraCalibration;

/// Weight, in the per-texel regression, of a texel a configuration did not see (filled from the
/// neutral).
pub const HIDDEN_WEIGHT: f64 = 1e-3;

/// Depth tolerance (mm) of the visibility test, before the grazing-angle allowance.
pub const DEPTH_TOLERANCE_MM: f64 = 0.5;

/// Texels seen at more than acos(MIN_COS) ≈ 73° from the line of sight count as hidden.
pub const MIN_COS: f64 = 0.3;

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
}

/// One configuration: its label, parameters, matched meshes and image.
pub struct ConfigurationImage<'a> {
    /// `neutral`, `a`, `u`, `i`, `p_a`…
    pub label: &'a str,
    /// Its six parameters (guided-PCA scores, neutral = 0).
    pub params: Params,
    /// The matched skin of this configuration (bite-plane frame, mm), one per skin vertex.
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
    pub seconds: f64,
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
    /// `clamp(B·[1, a])`, the renderer's weights of [u], [a], [i].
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
}

/// Where each texel of the skin's UV space lies: (triangle, barycentric weights), or `None`
/// outside the UV islands. Row 0 is v = 0 (glTF's top-left origin), texel centres at
/// `(col + ½)/size`.
pub fn texel_map(skin: &Part, size: usize) -> Vec<Option<(u32, [f32; 3])>> {
    let mut out = vec![None; size * size];
    // The best (least negative) barycentric weight so far, so that the tolerance band around a
    // triangle never overwrites a texel that lies properly inside its neighbour.
    let mut best = vec![f32::NEG_INFINITY; size * size];
    let s = size as f32;
    for (t, tri) in skin.indices.chunks_exact(3).enumerate() {
        let idx = [tri[0] as usize, tri[1] as usize, tri[2] as usize];
        let uv = idx.map(|i| [skin.uvs[i][0] * s - 0.5, skin.uvs[i][1] * s - 0.5]);
        let area = (uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1])
            - (uv[1][1] - uv[0][1]) * (uv[2][0] - uv[0][0]);
        if area.abs() < 1e-12 || !area.is_finite() {
            continue;
        }
        let fold =
            |f: fn(f32, f32) -> f32, init: f32, k: usize| uv.iter().map(|q| q[k]).fold(init, f);
        let lo_x = fold(f32::min, f32::MAX, 0).floor().max(0.0) as usize;
        let lo_y = fold(f32::min, f32::MAX, 1).floor().max(0.0) as usize;
        let hi_x = fold(f32::max, f32::MIN, 0).ceil();
        let hi_y = fold(f32::max, f32::MIN, 1).ceil();
        if hi_x < 0.0 || hi_y < 0.0 {
            continue;
        }
        let hi_x = (hi_x as usize).min(size - 1);
        let hi_y = (hi_y as usize).min(size - 1);
        for row in lo_y..=hi_y {
            for col in lo_x..=hi_x {
                let (x, y) = (col as f32, row as f32);
                let w0 = ((uv[1][0] - x) * (uv[2][1] - y) - (uv[1][1] - y) * (uv[2][0] - x)) / area;
                let w1 = ((uv[2][0] - x) * (uv[0][1] - y) - (uv[2][1] - y) * (uv[0][0] - x)) / area;
                let w2 = 1.0 - w0 - w1;
                let m = w0.min(w1).min(w2);
                // A small tolerance closes hairline cracks between neighbouring triangles.
                let k = row * size + col;
                if m < -1e-3 || m <= best[k] {
                    continue;
                }
                best[k] = m;
                out[k] = Some((t as u32, [w0, w1, w2]));
            }
        }
    }
    out
}

/// The camera as plain numbers: 3×4 pose rows and [fx, fy, cx, cy].
#[derive(Clone, Copy)]
struct Pinhole {
    pose: [[f64; 4]; 3],
    k: [f64; 4],
    size: (u32, u32),
}

impl Pinhole {
    fn of(c: &CameraCalibration) -> Result<Pinhole, AppearanceError> {
        if c.intrinsics.len() != 4
            || c.pose.len() != 16
            || c.size.len() != 2
            || c.intrinsics[0] == 0.0
            || c.intrinsics[1] == 0.0
            || c.size[0] == 0
            || c.size[1] == 0
            || c.intrinsics.iter().chain(&c.pose).any(|v| !v.is_finite())
        {
            return Err(AppearanceError::Camera);
        }
        let mut pose = [[0.0; 4]; 3];
        for (r, row) in pose.iter_mut().enumerate() {
            row.copy_from_slice(&c.pose[4 * r..4 * r + 4]);
        }
        Ok(Pinhole {
            pose,
            k: [
                c.intrinsics[0],
                c.intrinsics[1],
                c.intrinsics[2],
                c.intrinsics[3],
            ],
            size: (c.size[0], c.size[1]),
        })
    }

    fn camera_frame(&self, p: [f64; 3]) -> [f64; 3] {
        self.pose
            .map(|r| r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + r[3])
    }

    /// Pixel coordinates (continuous, pixel (0, 0) spans [0, 1]²) of a camera-frame point.
    fn pixel(&self, c: [f64; 3]) -> [f64; 2] {
        [
            self.k[0] * c[0] / c[2] + self.k[2],
            self.k[1] * c[1] / c[2] + self.k[3],
        ]
    }
}

/// Nearest depth per pixel (camera z, mm; +∞ where nothing was drawn), sampled at pixel
/// centres, perspective-correct.
struct DepthBuffer {
    width: usize,
    height: usize,
    depth: Vec<f32>,
}

/// Nearest plane in front of the camera (mm); triangles reaching closer are skipped.
const NEAR_MM: f64 = 1.0;

impl DepthBuffer {
    fn new(width: usize, height: usize) -> DepthBuffer {
        DepthBuffer {
            width,
            height,
            depth: vec![f32::INFINITY; width * height],
        }
    }

    /// Draws triangles given camera-frame vertices.
    fn draw(&mut self, cam: &Pinhole, verts: &[[f64; 3]], indices: &[u32]) {
        // (x, y) pixel coordinates and 1/z per vertex.
        let proj: Vec<[f64; 3]> = verts
            .iter()
            .map(|&c| {
                let p = cam.pixel(c);
                [p[0], p[1], 1.0 / c[2]]
            })
            .collect();
        for tri in indices.chunks_exact(3) {
            let t = [tri[0] as usize, tri[1] as usize, tri[2] as usize];
            if t.iter().any(|&i| i >= verts.len() || verts[i][2] < NEAR_MM) {
                continue;
            }
            let [a, b, c] = t.map(|i| proj[i]);
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            if area.abs() < 1e-12 || !area.is_finite() {
                continue;
            }
            // Pixel centres at j + ½: column j is covered when j + ½ ∈ [min, max].
            let lo_x = (a[0].min(b[0]).min(c[0]) - 0.5).ceil().max(0.0);
            let hi_x = (a[0].max(b[0]).max(c[0]) - 0.5)
                .floor()
                .min(self.width as f64 - 1.0);
            let lo_y = (a[1].min(b[1]).min(c[1]) - 0.5).ceil().max(0.0);
            let hi_y = (a[1].max(b[1]).max(c[1]) - 0.5)
                .floor()
                .min(self.height as f64 - 1.0);
            if hi_x < lo_x || hi_y < lo_y {
                continue;
            }
            for row in lo_y as usize..=hi_y as usize {
                let py = row as f64 + 0.5;
                for col in lo_x as usize..=hi_x as usize {
                    let px = col as f64 + 0.5;
                    let w0 = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) / area;
                    let w1 = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9 {
                        continue;
                    }
                    let z = (1.0 / (w0 * a[2] + w1 * b[2] + w2 * c[2])) as f32;
                    let k = row * self.width + col;
                    if z < self.depth[k] {
                        self.depth[k] = z;
                    }
                }
            }
        }
    }

    /// Whether every pixel within `radius` pixels of `p` is covered, at a depth within `tol` mm
    /// of `depth`.
    fn smooth_around(&self, p: [f64; 2], radius: i64, depth: f64, tol: f64) -> bool {
        let (cx, cy) = (p[0].floor() as i64, p[1].floor() as i64);
        for r in cy - radius..=cy + radius {
            for c in cx - radius..=cx + radius {
                if r < 0 || c < 0 || r >= self.height as i64 || c >= self.width as i64 {
                    return false;
                }
                let d = self.depth[r as usize * self.width + c as usize] as f64;
                if !d.is_finite() || (d - depth).abs() > tol {
                    return false;
                }
            }
        }
        true
    }

    /// The nearest depth over the 2×2 pixel centres around continuous pixel coordinate `p`
    /// (the bilinear footprint); `None` when the footprint leaves the buffer.
    fn footprint_min(&self, p: [f64; 2]) -> Option<f32> {
        let (x, y) = (p[0] - 0.5, p[1] - 0.5);
        if !(x >= 0.0 && y >= 0.0 && x <= (self.width - 1) as f64 && y <= (self.height - 1) as f64)
        {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let d = |c: usize, r: usize| self.depth[r * self.width + c];
        Some(d(x0, y0).min(d(x1, y0)).min(d(x0, y1)).min(d(x1, y1)))
    }
}

/// Bilinear sample of an image's RGB at continuous pixel coordinates (pixel centres at j + ½),
/// clamped at the borders.
fn bilinear(img: &RgbaImage, p: [f64; 2]) -> [f32; 3] {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let x = (p[0] - 0.5).clamp(0.0, (w - 1) as f64);
    let y = (p[1] - 0.5).clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let raw = img.as_raw();
    let px = |c: usize, r: usize, ch: usize| raw[4 * (r * w + c) + ch] as f32;
    [0, 1, 2].map(|ch| {
        let top = px(x0, y0, ch) * (1.0 - fx) + px(x1, y0, ch) * fx;
        let bottom = px(x0, y1, ch) * (1.0 - fx) + px(x1, y1, ch) * fx;
        top * (1.0 - fy) + bottom * fy
    })
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// One configuration's shape-free texture, unfilled: hidden texels are black and flagged.
///
/// With a camera, each texel's point on `config.skin_positions` is projected into the photo;
/// without, the image is itself a shape-free texture and is resampled to `size` (every texel
/// inside the UV islands visible). `map` is [`texel_map`] of the skin at `size`.
pub fn shape_free_texture(
    skin: &Part,
    occluders: &[(&[u32], usize)],
    config: &ConfigurationImage,
    camera: Option<&CameraCalibration>,
    map: &[Option<(u32, [f32; 3])>],
    size: usize,
) -> Result<ShapeFree, AppearanceError> {
    let mut rgb = vec![[0.0f32; 3]; size * size];
    let mut visible = vec![false; size * size];
    let img = config.image;
    if img.width() == 0 || img.height() == 0 {
        return Err(AppearanceError::EmptyImage {
            label: config.label.to_string(),
        });
    }
    let Some(camera) = camera else {
        let (w, h) = (img.width() as f64, img.height() as f64);
        for (k, m) in map.iter().enumerate() {
            if m.is_some() {
                let (col, row) = (k % size, k / size);
                let uv = [
                    (col as f64 + 0.5) / size as f64,
                    (row as f64 + 0.5) / size as f64,
                ];
                rgb[k] = bilinear(img, [uv[0] * w, uv[1] * h]);
                visible[k] = true;
            }
        }
        return Ok(ShapeFree { rgb, visible });
    };
    let cam = Pinhole::of(camera)?;
    if img.dimensions() != cam.size {
        return Err(AppearanceError::ImageSize {
            label: config.label.to_string(),
            got: img.dimensions(),
            expected: cam.size,
        });
    }
    let skin_cam: Vec<[f64; 3]> = config
        .skin_positions
        .iter()
        .map(|&p| cam.camera_frame(p))
        .collect();
    let mut zbuf = DepthBuffer::new(cam.size.0 as usize, cam.size.1 as usize);
    zbuf.draw(&cam, &skin_cam, &skin.indices);
    for ((indices, _part), positions) in occluders.iter().zip(&config.other_positions) {
        let verts: Vec<[f64; 3]> = positions.iter().map(|&p| cam.camera_frame(p)).collect();
        zbuf.draw(&cam, &verts, indices);
    }
    // Outward normals (counter-clockwise triangles) in the camera frame.
    let normals: Vec<[f64; 3]> = skin
        .indices
        .chunks_exact(3)
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| skin_cam[i as usize]);
            cross(sub(b, a), sub(c, a))
        })
        .collect();
    let pixel_angle = 1.0 / cam.k[0].abs().min(cam.k[1].abs());
    for (k, m) in map.iter().enumerate() {
        let Some((t, w)) = *m else { continue };
        let tri = &skin.indices[3 * t as usize..3 * t as usize + 3];
        let mut c = [0.0; 3];
        for (j, &v) in tri.iter().enumerate() {
            let q = skin_cam[v as usize];
            for d in 0..3 {
                c[d] += w[j] as f64 * q[d];
            }
        }
        if c[2] < NEAR_MM {
            continue;
        }
        let n = normals[t as usize];
        let nn = dot(n, n).sqrt();
        let dist = dot(c, c).sqrt();
        // Cosine between the normal and the direction towards the camera (at the origin).
        let cos = -dot(n, c) / (nn * dist);
        // Grazing texels are smeared over a pixel and mix with whatever lies beside them.
        if cos.is_nan() || cos < MIN_COS {
            continue;
        }
        let p = cam.pixel(c);
        let Some(front) = zbuf.footprint_min(p) else {
            continue;
        };
        // A pixel spans `dist·pixel_angle` mm across the line of sight; on a surface tilted by
        // θ that is tan θ of depth per pixel: allow two pixels of it.
        let slope = (1.0 - cos * cos).max(0.0).sqrt() / cos.max(0.1);
        let tol = DEPTH_TOLERANCE_MM + 2.0 * dist * pixel_angle * slope;
        if c[2] > front as f64 + tol {
            continue;
        }
        // Near a silhouette or an occluding edge the photo's pixels mix this surface with the
        // background or another surface (antialiasing, blur): keep only texels whose pixels
        // within EDGE_PIXELS all show this surface's neighbourhood.
        if !zbuf.smooth_around(p, EDGE_PIXELS, c[2], EDGE_DEPTH_MM + 2.0 * tol) {
            continue;
        }
        rgb[k] = bilinear(img, p);
        visible[k] = true;
    }
    Ok(ShapeFree { rgb, visible })
}

/// Seen texels whose luminance is within these fractions of the seen skin's median seed the
/// colour of the unseen ones.
pub const SEED_LUMINANCE: (f32, f32) = (0.5, 1.5);

/// Gives every texel inside the UV islands that `known` lacks the colour of the seen skin
/// nearest to its point on the surface: seen texels are binned into 4 mm cells of 3D space, the
/// cell colours spread to all cells (breadth-first, then smoothed), and each unseen texel takes
/// the trilinear interpolation at its 3D point. Marks them known.
pub fn fill_on_surface(
    values: &mut [[f32; 3]],
    known: &mut [bool],
    map: &[Option<(u32, [f32; 3])>],
    positions: &[[f64; 3]],
    indices: &[u32],
) {
    const CELL: f64 = 4.0;
    let point = |k: usize| -> Option<[f64; 3]> {
        let (t, w) = map[k]?;
        let tri = indices.get(3 * t as usize..3 * t as usize + 3)?;
        let mut p = [0.0; 3];
        for (j, &v) in tri.iter().enumerate() {
            let q = positions.get(v as usize)?;
            for d in 0..3 {
                p[d] += w[j] as f64 * q[d];
            }
        }
        Some(p)
    };
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for q in positions {
        for d in 0..3 {
            lo[d] = lo[d].min(q[d]);
            hi[d] = hi[d].max(q[d]);
        }
    }
    if !(lo[0].is_finite() && hi[0].is_finite()) {
        return;
    }
    let dims: [usize; 3] = [0, 1, 2].map(|d| ((hi[d] - lo[d]) / CELL).ceil() as usize + 2);
    let n = dims[0] * dims[1] * dims[2];
    let id = |c: [usize; 3]| (c[0] * dims[1] + c[1]) * dims[2] + c[2];
    let cell_of =
        |p: [f64; 3]| [0, 1, 2].map(|d| (((p[d] - lo[d]) / CELL) as usize).min(dims[d] - 1));
    // Seeds are the seen texels of ordinary skin brightness: a shadowed fold or a background
    // pixel at a silhouette, spread over everything no photo saw, would paint a dark band.
    let lum = |v: &[f32; 3]| 0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2];
    let mut seen_lum: Vec<f32> = (0..values.len())
        .filter(|&k| known[k])
        .map(|k| lum(&values[k]))
        .collect();
    seen_lum.sort_by(f32::total_cmp);
    let median = seen_lum.get(seen_lum.len() / 2).copied().unwrap_or(0.0);
    let ordinary = |v: &[f32; 3]| {
        let l = lum(v);
        l >= SEED_LUMINANCE.0 * median && l <= SEED_LUMINANCE.1 * median
    };
    let mut sum = vec![[0.0f64; 3]; n];
    let mut count = vec![0u32; n];
    for k in 0..values.len() {
        if known[k] && ordinary(&values[k]) {
            if let Some(p) = point(k) {
                let c = id(cell_of(p));
                for ch in 0..3 {
                    sum[c][ch] += values[k][ch] as f64;
                }
                count[c] += 1;
            }
        }
    }
    let mut colour: Vec<Option<[f64; 3]>> = (0..n)
        .map(|c| (count[c] > 0).then(|| sum[c].map(|v| v / count[c] as f64)))
        .collect();
    let seeded: Vec<bool> = colour.iter().map(Option::is_some).collect();
    let mut queue: std::collections::VecDeque<usize> = (0..n).filter(|&c| seeded[c]).collect();
    if queue.is_empty() {
        return;
    }
    let neighbours = |c: usize| {
        let (x, y, z) = (
            c / (dims[1] * dims[2]),
            (c / dims[2]) % dims[1],
            c % dims[2],
        );
        let mut out = Vec::with_capacity(6);
        if x > 0 {
            out.push(id([x - 1, y, z]));
        }
        if x + 1 < dims[0] {
            out.push(id([x + 1, y, z]));
        }
        if y > 0 {
            out.push(id([x, y - 1, z]));
        }
        if y + 1 < dims[1] {
            out.push(id([x, y + 1, z]));
        }
        if z > 0 {
            out.push(id([x, y, z - 1]));
        }
        if z + 1 < dims[2] {
            out.push(id([x, y, z + 1]));
        }
        out
    };
    while let Some(c) = queue.pop_front() {
        let v = colour[c];
        for m in neighbours(c) {
            if colour[m].is_none() {
                colour[m] = v;
                queue.push_back(m);
            }
        }
    }
    // Smooth the spread colours (seeded cells stay), so that the fill has no blocks or streaks.
    let mut field: Vec<[f64; 3]> = colour.iter().map(|c| c.unwrap_or([0.0; 3])).collect();
    for _ in 0..12 {
        let prev = field.clone();
        for c in 0..n {
            if seeded[c] {
                continue;
            }
            let nb = neighbours(c);
            let mut acc = prev[c];
            for &m in &nb {
                for ch in 0..3 {
                    acc[ch] += prev[m][ch];
                }
            }
            field[c] = acc.map(|v| v / (nb.len() + 1) as f64);
        }
    }
    let sample = |p: [f64; 3]| -> [f32; 3] {
        let f: [f64; 3] =
            [0, 1, 2].map(|d| ((p[d] - lo[d]) / CELL - 0.5).clamp(0.0, (dims[d] - 1) as f64));
        let i0: [usize; 3] = [0, 1, 2].map(|d| (f[d].floor() as usize).min(dims[d] - 1));
        let i1: [usize; 3] = [0, 1, 2].map(|d| (i0[d] + 1).min(dims[d] - 1));
        let t: [f64; 3] = [0, 1, 2].map(|d| f[d] - i0[d] as f64);
        let mut out = [0.0f64; 3];
        for corner in 0..8 {
            let pick = |d: usize| (corner >> d) & 1 == 1;
            let c = [0, 1, 2].map(|d| if pick(d) { i1[d] } else { i0[d] });
            let w: f64 = (0..3)
                .map(|d| if pick(d) { t[d] } else { 1.0 - t[d] })
                .product();
            for ch in 0..3 {
                out[ch] += w * field[id(c)][ch];
            }
        }
        out.map(|v| v as f32)
    };
    for k in 0..values.len() {
        if !known[k] {
            if let Some(p) = point(k) {
                values[k] = sample(p);
                known[k] = true;
            }
        }
    }
}

/// Fills the texels where `known` is false by push-pull (a pyramid of weighted means, pulled
/// back with bilinear interpolation), leaving the known ones untouched. Nothing happens when no
/// texel is known.
pub fn push_pull(values: &mut [[f32; 3]], known: &[bool], size: usize) {
    // Level 0: premultiplied values and weights.
    let mut levels: Vec<(usize, Vec<[f32; 3]>, Vec<f32>)> = Vec::new();
    let w0: Vec<f32> = known.iter().map(|&k| if k { 1.0 } else { 0.0 }).collect();
    let v0: Vec<[f32; 3]> = values
        .iter()
        .zip(&w0)
        .map(|(v, &w)| v.map(|c| c * w))
        .collect();
    if !w0.iter().any(|&w| w > 0.0) {
        return;
    }
    levels.push((size, v0, w0));
    while levels.last().map(|l| l.0).unwrap_or(1) > 1 {
        let (s, v, w) = levels.last().unwrap();
        let s = *s;
        let n = s.div_ceil(2);
        let mut nv = vec![[0.0f32; 3]; n * n];
        let mut nw = vec![0.0f32; n * n];
        for r in 0..s {
            for c in 0..s {
                let k = (r / 2) * n + c / 2;
                let wk = w[r * s + c];
                nw[k] += wk;
                for ch in 0..3 {
                    nv[k][ch] += v[r * s + c][ch];
                }
            }
        }
        // Renormalise so that a fully known coarse texel has weight 1 (premultiplied values).
        for (val, wt) in nv.iter_mut().zip(nw.iter_mut()) {
            if *wt > 1.0 {
                let f = 1.0 / *wt;
                *val = val.map(|x| x * f);
                *wt = 1.0;
            }
        }
        levels.push((n, nv, nw));
    }
    // Pull: each level's colour = own (premultiplied) + (1 − weight) · the coarser colour.
    let mut coarse: Vec<[f32; 3]> = {
        let (_, v, w) = levels.last().unwrap();
        vec![v[0].map(|x| x / w[0].max(1e-12))]
    };
    for l in (0..levels.len() - 1).rev() {
        let (s, v, w) = &levels[l];
        let s = *s;
        let cs = levels[l + 1].0;
        let mut out = vec![[0.0f32; 3]; s * s];
        for r in 0..s {
            for c in 0..s {
                let k = r * s + c;
                let up = sample_coarse(&coarse, cs, c, r);
                // Weights are at most 1 after renormalisation: v is w·colour.
                out[k] = [0, 1, 2].map(|ch| v[k][ch] + (1.0 - w[k].min(1.0)) * up[ch]);
            }
        }
        coarse = out;
    }
    for (k, v) in values.iter_mut().enumerate() {
        if !known[k] {
            *v = coarse[k];
        }
    }
}

/// Bilinear sample of a coarser level (side `cs`) at fine texel (c, r): the coarse texel j
/// covers fine texels 2j and 2j + 1, centre at fine coordinate 2j + ½.
fn sample_coarse(coarse: &[[f32; 3]], cs: usize, c: usize, r: usize) -> [f32; 3] {
    let x = ((c as f32 - 0.5) / 2.0).clamp(0.0, (cs - 1) as f32);
    let y = ((r as f32 - 0.5) / 2.0).clamp(0.0, (cs - 1) as f32);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(cs - 1), (y0 + 1).min(cs - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let p = |i: usize, j: usize| coarse[j * cs + i];
    [0, 1, 2].map(|ch| {
        (p(x0, y0)[ch] * (1.0 - fx) + p(x1, y0)[ch] * fx) * (1.0 - fy)
            + (p(x0, y1)[ch] * (1.0 - fx) + p(x1, y1)[ch] * fx) * fy
    })
}

/// Solves the symmetric positive (semi-)definite system `a·x = b` for several right-hand sides
/// by Cholesky with a small ridge; `n` ≤ 21.
#[allow(clippy::needless_range_loop)]
fn solve_spd<const R: usize>(a: &[f64], n: usize, b: &mut [[f64; R]]) {
    let trace: f64 = (0..n).map(|i| a[i * n + i]).sum::<f64>().max(1e-300);
    let ridge = 1e-10 * trace / n as f64;
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i * n + j];
            if i == j {
                s += ridge;
            }
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                l[i * n + i] = s.max(1e-300).sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    for r in 0..R {
        for i in 0..n {
            let mut s = b[i][r];
            for k in 0..i {
                s -= l[i * n + k] * b[k][r];
            }
            b[i][r] = s / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = b[i][r];
            for k in i + 1..n {
                s -= l[k * n + i] * b[k][r];
            }
            b[i][r] = s / l[i * n + i];
        }
    }
}

fn design(params: &Params) -> [f64; 7] {
    let mut x = [1.0; 7];
    x[1..].copy_from_slice(params);
    x
}

/// Minimises `wᵀHw − 2gᵀw` over w ∈ [0, 1]³ exactly (every face of the cube tried).
fn box_qp(h: &[[f64; 3]; 3], g: &[f64; 3]) -> [f64; 3] {
    let f = |w: &[f64; 3]| {
        let mut e = 0.0;
        for i in 0..3 {
            e -= 2.0 * g[i] * w[i];
            for j in 0..3 {
                e += w[i] * h[i][j] * w[j];
            }
        }
        e
    };
    let mut best = [0.0; 3];
    let mut best_e = f64::INFINITY;
    // Each variable: 0 free, 1 at 0, 2 at 1.
    for code in 0..27 {
        let state = [code % 3, (code / 3) % 3, code / 9];
        let mut w = [0.0; 3];
        let free: Vec<usize> = (0..3).filter(|&i| state[i] == 0).collect();
        for i in 0..3 {
            if state[i] == 2 {
                w[i] = 1.0;
            }
        }
        if !free.is_empty() {
            let n = free.len();
            let mut a = vec![0.0; n * n];
            let mut b = vec![[0.0; 1]; n];
            for (r, &i) in free.iter().enumerate() {
                b[r][0] = g[i]
                    - (0..3)
                        .filter(|j| state[*j] == 2)
                        .map(|j| h[i][j])
                        .sum::<f64>();
                for (c, &j) in free.iter().enumerate() {
                    a[r * n + c] = h[i][j];
                }
            }
            solve_spd(&a, n, &mut b);
            for (r, &i) in free.iter().enumerate() {
                w[i] = b[r][0];
            }
            if free
                .iter()
                .any(|&i| !(-1e-12..=1.0 + 1e-12).contains(&w[i]))
            {
                continue;
            }
        }
        let e = f(&w);
        if e < best_e {
            best_e = e;
            best = w.map(|v| v.clamp(0.0, 1.0));
        }
    }
    best
}

/// Per configuration, the texture error of weights w: `e0 − 2gᵀw + wᵀHw` (sums over visible
/// texels and channels).
struct BlendQuadratic {
    h: [[f64; 3]; 3],
    g: [f64; 3],
    e0: f64,
    x: [f64; 7],
}

impl BlendQuadratic {
    fn error(&self, w: &[f64; 3]) -> f64 {
        let mut e = self.e0;
        for i in 0..3 {
            e -= 2.0 * self.g[i] * w[i];
            for j in 0..3 {
                e += w[i] * self.h[i][j] * w[j];
            }
        }
        e.max(0.0)
    }
}

fn clamped_weights(b: &[[f64; 7]; 3], x: &[f64; 7]) -> [f64; 3] {
    b.map(|row| (0..7).map(|k| row[k] * x[k]).sum::<f64>().clamp(0.0, 1.0))
}

/// Fits B (see the module's notes): unclamped least squares on the summed texture error, then
/// Gauss–Newton on the clamped error.
fn fit_blend(q: &[BlendQuadratic]) -> [[f64; 7]; 3] {
    let total =
        |b: &[[f64; 7]; 3]| -> f64 { q.iter().map(|c| c.error(&clamped_weights(b, &c.x))).sum() };
    // Unknowns vec(B): index 7·i + k for row i (texture), column k. Weights w_i = Σ_k B_ik x_k
    // where the row is active; held at `fixed` where clamped.
    let solve = |active: &dyn Fn(usize, usize) -> bool,
                 fixed: &dyn Fn(usize, usize) -> f64|
     -> [[f64; 7]; 3] {
        let n = 21;
        let mut a = vec![0.0; n * n];
        let mut rhs = vec![[0.0; 1]; n];
        for (c, qc) in q.iter().enumerate() {
            // e = e0 − 2gᵀw + wᵀHw with w_i = act_i (B_i·x) + (1 − act_i) f_i.
            let act: [bool; 3] = [0, 1, 2].map(|i| active(c, i));
            let f: [f64; 3] = [0, 1, 2].map(|i| if act[i] { 0.0 } else { fixed(c, i) });
            for i in 0..3 {
                if !act[i] {
                    continue;
                }
                // ∂e/∂B_ik = 2 x_k (Σ_j H_ij w_j − g_i).
                let gi = qc.g[i] - (0..3).map(|j| qc.h[i][j] * f[j]).sum::<f64>();
                for k in 0..7 {
                    rhs[7 * i + k][0] += gi * qc.x[k];
                    for j in 0..3 {
                        if !act[j] {
                            continue;
                        }
                        for l in 0..7 {
                            a[(7 * i + k) * n + 7 * j + l] += qc.h[i][j] * qc.x[k] * qc.x[l];
                        }
                    }
                }
            }
        }
        // Rows or columns no configuration constrains: keep the diagonal positive.
        let scale = (0..n).map(|i| a[i * n + i]).fold(0.0, f64::max).max(1e-12);
        for i in 0..n {
            a[i * n + i] += 1e-9 * scale;
        }
        solve_spd(&a, n, &mut rhs);
        let mut b = [[0.0; 7]; 3];
        for i in 0..3 {
            for k in 0..7 {
                b[i][k] = rhs[7 * i + k][0];
            }
        }
        b
    };
    let mut b = solve(&|_, _| true, &|_, _| 0.0);
    let mut err = total(&b);
    for _ in 0..30 {
        let lin: Vec<[f64; 3]> = q
            .iter()
            .map(|c| b.map(|row| (0..7).map(|k| row[k] * c.x[k]).sum::<f64>()))
            .collect();
        let next = solve(&|c, i| (0.0..=1.0).contains(&lin[c][i]), &|c, i| {
            lin[c][i].clamp(0.0, 1.0)
        });
        let e = total(&next);
        if e < err * (1.0 - 1e-9) {
            b = next;
            err = e;
        } else {
            break;
        }
    }
    b
}

/// Builds the appearance model; `progress(done, total)` after each configuration and stage.
pub fn build_appearance(
    input: &AppearanceInput,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<AppearanceModel, AppearanceError> {
    let start = Instant::now();
    let configs = &input.configurations;
    if configs.is_empty() {
        return Err(AppearanceError::NoConfigurations);
    }
    let size = input.texture_size;
    if !(8..=8192).contains(&size) {
        return Err(AppearanceError::TextureSize(size));
    }
    let size = size as usize;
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
    push_pull(&mut neutral, &neutral_seen, size);
    for t in textures.iter_mut() {
        for k in 0..size * size {
            if inside[k] && !t.visible[k] {
                t.rgb[k] = neutral[k];
            }
        }
    }

    // 2. The linear model, texel by texel.
    let xs: Vec<[f64; 7]> = configs.iter().map(|c| design(&c.params)).collect();
    let n_cfg = configs.len();
    let mut linear_err = vec![[0.0f64; 2]; n_cfg]; // [all, lips] sums of squares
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
    solve_spd(&full_gram, 7, &mut full_inv);
    let mut gram = vec![0.0; 49];
    for k in 0..size * size {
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
            solve_spd(&gram, 7, &mut out);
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
            if lips.as_ref().is_some_and(|l| l[k]) {
                linear_err[c][1] += e2;
            }
        }
    }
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
mod tests {
    use super::*;

    /// A 40 mm square in the plane z = `z` (bite frame), UV over the whole unit square (row 0 at
    /// the top, y = 20), split into `n`² quads.
    fn square(n: usize, z: f64, flip: bool) -> (Part, Vec<[f64; 3]>) {
        let mut positions = Vec::new();
        let mut uvs = Vec::new();
        for r in 0..=n {
            for c in 0..=n {
                let (u, v) = (c as f32 / n as f32, r as f32 / n as f32);
                positions.push([u * 40.0 - 20.0, 20.0 - v * 40.0, z as f32]);
                uvs.push([u, v]);
            }
        }
        let mut indices = Vec::new();
        for r in 0..n {
            for c in 0..n {
                let k = (r * (n + 1) + c) as u32;
                let (a, b, d, e) = (k, k + 1, k + n as u32 + 1, k + n as u32 + 2);
                // Counter-clockwise seen from +z (the camera side).
                if flip {
                    indices.extend([a, b, d, b, e, d]);
                } else {
                    indices.extend([a, d, b, b, d, e]);
                }
            }
        }
        let p64 = positions.iter().map(|p| p.map(|v| v as f64)).collect();
        (
            Part {
                name: "skin".into(),
                positions,
                uvs,
                indices,
                ..Default::default()
            },
            p64,
        )
    }

    /// Looks down −z from z = 500: camera x = x, y = −y, z = 500 − z.
    fn camera() -> CameraCalibration {
        CameraCalibration {
            intrinsics: vec![400.0, 400.0, 64.0, 64.0],
            pose: vec![
                1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 500.0, 0.0, 0.0, 0.0, 1.0,
            ],
            size: vec![128, 128],
        }
    }

    /// A photo affine in the pixel coordinates: (2u, 2v, u + v) at continuous (u, v).
    fn affine_photo() -> RgbaImage {
        RgbaImage::from_fn(128, 128, |j, i| {
            image::Rgba([(2 * j + 1) as u8, (2 * i + 1) as u8, (j + i + 1) as u8, 255])
        })
    }

    fn config<'a>(
        label: &'a str,
        skin: &'a [[f64; 3]],
        others: Vec<&'a [[f64; 3]]>,
        image: &'a RgbaImage,
    ) -> ConfigurationImage<'a> {
        ConfigurationImage {
            label,
            params: [0.0; 6],
            skin_positions: skin,
            other_positions: others,
            image,
        }
    }

    #[test]
    fn warp_through_a_pinhole_camera_is_exact() {
        let (skin, pos) = square(4, 0.0, false);
        let photo = affine_photo();
        let cam = camera();
        let size = 32;
        let map = texel_map(&skin, size);
        let cfg = config("neutral", &pos, vec![], &photo);
        let sf = shape_free_texture(&skin, &[], &cfg, Some(&cam), &map, size).unwrap();
        for k in 0..size * size {
            let (col, row) = (k % size, k / size);
            let x = (col as f64 + 0.5) / size as f64 * 40.0 - 20.0;
            let y = 20.0 - (row as f64 + 0.5) / size as f64 * 40.0;
            let (u, v) = (400.0 * x / 500.0 + 64.0, -400.0 * y / 500.0 + 64.0);
            let want = [2.0 * u, 2.0 * v, u + v];
            // Within EDGE_PIXELS (2 px = 2.5 mm here) of the square's silhouette the photo mixes
            // the square with the background: those texels are hidden by design.
            if x.abs() > 17.0 || y.abs() > 17.0 {
                if x.abs() > 19.0 || y.abs() > 19.0 {
                    assert!(
                        !sf.visible[k],
                        "texel {col},{row} on the silhouette but seen"
                    );
                }
                continue;
            }
            assert!(sf.visible[k], "texel {col},{row} hidden");
            for ch in 0..3 {
                assert!(
                    (sf.rgb[k][ch] as f64 - want[ch]).abs() < 2e-3,
                    "texel {col},{row}: {:?} vs {want:?}",
                    sf.rgb[k]
                );
            }
        }
    }

    #[test]
    fn occluded_and_back_facing_texels_are_hidden() {
        let (skin, pos) = square(4, 0.0, false);
        // An occluder 10 mm in front of the left half (x < 0).
        let occ: Vec<[f64; 3]> = [[-30.0, -30.0], [0.0, -30.0], [0.0, 30.0], [-30.0, 30.0]]
            .iter()
            .map(|p| [p[0], p[1], 10.0])
            .collect();
        let occ_idx: Vec<u32> = vec![0, 1, 2, 0, 2, 3];
        let photo = affine_photo();
        let cam = camera();
        let size = 32;
        let map = texel_map(&skin, size);
        let occluders = [(occ_idx.as_slice(), 1usize)];
        let cfg = config("neutral", &pos, vec![&occ], &photo);
        let sf = shape_free_texture(&skin, &occluders, &cfg, Some(&cam), &map, size).unwrap();
        for k in 0..size * size {
            let x = ((k % size) as f64 + 0.5) / size as f64 * 40.0 - 20.0;
            let y = 20.0 - ((k / size) as f64 + 0.5) / size as f64 * 40.0;
            if x < -1.0 {
                assert!(!sf.visible[k], "x = {x} behind the occluder but seen");
            } else if x > 4.0 && x < 17.0 && y.abs() < 17.0 {
                // Away from the occluder's edge and the square's silhouette (EDGE_PIXELS).
                assert!(sf.visible[k], "x = {x} in the open but hidden");
            }
        }
        // The same square wound the other way faces away from the camera.
        let (back, pos) = square(4, 0.0, true);
        let cfg = config("neutral", &pos, vec![], &photo);
        let sf = shape_free_texture(&back, &[], &cfg, Some(&cam), &map, size).unwrap();
        assert!(sf.visible.iter().all(|v| !v));
    }

    #[test]
    fn unseen_texels_take_the_colour_of_the_nearest_seen_surface() {
        // A 40 mm square: its left half seen red, its right half seen blue except a strip
        // near the right edge; the strip is filled from the blue side, not the red.
        let (skin, pos) = square(4, 0.0, false);
        let size = 32;
        let map = texel_map(&skin, size);
        let mut values = vec![[0.0f32; 3]; size * size];
        let mut known = vec![false; size * size];
        for k in 0..size * size {
            let col = k % size;
            // Two skin tones of about the same brightness (a dark seed would be left out).
            if col < 16 {
                values[k] = [220.0, 130.0, 100.0];
                known[k] = true;
            } else if col < 24 {
                values[k] = [100.0, 150.0, 220.0];
                known[k] = true;
            }
        }
        fill_on_surface(&mut values, &mut known, &map, &pos, &skin.indices);
        for k in 0..size * size {
            assert!(known[k] || map[k].is_none());
            if k % size >= 24 && map[k].is_some() {
                assert!(
                    values[k][2] > 190.0 && values[k][0] < 130.0,
                    "{:?}",
                    values[k]
                );
            }
        }
    }

    #[test]
    fn push_pull_fills_holes_from_neighbours_only() {
        let size = 16;
        let known: Vec<bool> = (0..size * size).map(|k| k % size < 8).collect();
        let mut v: Vec<[f32; 3]> = (0..size * size)
            .map(|k| {
                if known[k] {
                    [100.0, 50.0, 25.0]
                } else {
                    [0.0; 3]
                }
            })
            .collect();
        push_pull(&mut v, &known, size);
        for p in &v {
            for (ch, want) in [100.0, 50.0, 25.0].iter().enumerate() {
                assert!((p[ch] - want).abs() < 1e-3, "{p:?}");
            }
        }
        // Two values: the fill stays between them, and the known texels are untouched.
        let mut v: Vec<[f32; 3]> = (0..size * size)
            .map(|k| match k % size {
                0..=3 => [200.0; 3],
                12..=15 => [40.0; 3],
                _ => [0.0; 3],
            })
            .collect();
        let known: Vec<bool> = (0..size * size)
            .map(|k| !(4..12).contains(&(k % size)))
            .collect();
        push_pull(&mut v, &known, size);
        for (k, p) in v.iter().enumerate() {
            assert!((40.0..=200.0).contains(&p[0]), "{p:?}");
            if k % size < 4 {
                assert_eq!(p[0], 200.0);
            }
        }
        assert!(v[5][0] > v[10][0], "the fill follows its nearer side");
    }

    /// Shape-free textures (no camera) made by the blend of a known B, with clamping.
    fn blended_session(b: &[[f64; 7]; 3], params: &[Params]) -> Vec<RgbaImage> {
        let size = 32u32;
        let n = |x: u32, y: u32| [60.0 + 2.0 * x as f64, 80.0 + y as f64, 90.0];
        let d = |k: usize, x: u32, y: u32| match k {
            0 => [40.0 * (x as f64 / 32.0), -20.0, 10.0],
            1 => [-30.0, 30.0 * (y as f64 / 32.0), 0.0],
            _ => [10.0, 10.0, 60.0 * ((x + y) as f64 / 64.0)],
        };
        params
            .iter()
            .map(|a| {
                let w = clamped_weights(b, &design(a));
                RgbaImage::from_fn(size, size, |x, y| {
                    let base = n(x, y);
                    let mut rgb = [0u8; 3];
                    for ch in 0..3 {
                        let v = base[ch] + (0..3).map(|k| w[k] * d(k, x, y)[ch]).sum::<f64>();
                        rgb[ch] = v.round().clamp(0.0, 255.0) as u8;
                    }
                    image::Rgba([rgb[0], rgb[1], rgb[2], 255])
                })
            })
            .collect()
    }

    #[test]
    fn blend_and_linear_model_recover_synthetic_textures() {
        let (skin, pos) = square(2, 0.0, false);
        let mut b = [[0.0; 7]; 3];
        for k in 0..3 {
            b[k][k + 1] = 1.0;
        }
        b[2][5] = 0.3;
        let mut params: Vec<Params> = vec![
            [0.0; 6],
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        ];
        let labels = [
            "neutral", "u", "a", "i", "p_a", "p_i", "p_u", "t_a", "t_i", "t_u", "k_a", "k_i",
        ];
        // Deterministic spread, partly outside [0, 1] so that clamping matters.
        for c in 0..8 {
            let f = |s: usize| (((c * 7 + s * 3) % 11) as f64 / 10.0) * 1.6 - 0.3;
            params.push([f(0), f(1), f(2), f(3) - 0.5, f(4) * 0.5, f(5)]);
        }
        let images = blended_session(&b, &params);
        let configurations = (0..params.len())
            .map(|c| ConfigurationImage {
                params: params[c],
                ..config(labels[c], &pos, vec![], &images[c])
            })
            .collect();
        let model = build_appearance(
            &AppearanceInput {
                skin: &skin,
                occluders: vec![],
                configurations,
                camera: None,
                texture_size: 32,
                lip_mask: None,
            },
            &mut |_, _| {},
        )
        .unwrap();
        let r = &model.report;
        assert!(
            r.blend_rms < 0.6,
            "blend rms {} with B = {:?}",
            r.blend_rms,
            model.blend
        );
        for (c, line) in r.configurations.iter().enumerate() {
            let want = clamped_weights(&b, &design(&params[c]));
            for k in 0..3 {
                assert!(
                    (line.weights[k] - want[k]).abs() < 0.02,
                    "{}: {:?} vs {want:?}",
                    line.label,
                    line.weights
                );
            }
            assert_eq!(line.visible_fraction, 1.0);
        }
        // The per-texel linear model cannot follow the clamping: worse than the blend here.
        assert!(r.linear_rms > r.blend_rms);
        assert!(r.linear_lips_rms.is_none());
    }

    #[test]
    fn linear_model_is_exact_on_linear_textures() {
        let (skin, pos) = square(2, 0.0, false);
        let labels = [
            "neutral", "u", "a", "i", "p_a", "p_i", "p_u", "t_a", "t_i", "t_u",
        ];
        let params: Vec<Params> = (0..labels.len())
            .map(|c| {
                if c == 0 {
                    [0.0; 6]
                } else {
                    std::array::from_fn(|k| ((c * 5 + k * 3) % 7) as f64 / 3.0 - 1.0)
                }
            })
            .collect();
        let images: Vec<RgbaImage> = params
            .iter()
            .map(|a| {
                RgbaImage::from_fn(16, 16, |x, y| {
                    let v = |ch: usize| {
                        120.0
                            + (0..6)
                                .map(|k| {
                                    a[k] * ((x as f64 + 3.0 * k as f64 + ch as f64 * y as f64)
                                        % 9.0)
                                })
                                .sum::<f64>()
                    };
                    image::Rgba([v(0) as u8, v(1) as u8, v(2) as u8, 255])
                })
            })
            .collect();
        let configurations = (0..params.len())
            .map(|c| ConfigurationImage {
                params: params[c],
                ..config(labels[c], &pos, vec![], &images[c])
            })
            .collect();
        let model = build_appearance(
            &AppearanceInput {
                skin: &skin,
                occluders: vec![],
                configurations,
                camera: None,
                texture_size: 16,
                lip_mask: None,
            },
            &mut |_, _| {},
        )
        .unwrap();
        // Truncation to u8 is the only departure from linearity (≤ 1, RMS ≈ 0.29 per value).
        assert!(model.report.linear_rms < 0.6, "{}", model.report.linear_rms);
    }

    #[test]
    fn bad_inputs_are_clear_errors() {
        let (skin, pos) = square(2, 0.0, false);
        let photo = affine_photo();
        let cam = camera();
        let build = |configs: Vec<ConfigurationImage>, camera: Option<&CameraCalibration>| {
            build_appearance(
                &AppearanceInput {
                    skin: &skin,
                    occluders: vec![],
                    configurations: configs,
                    camera,
                    texture_size: 16,
                    lip_mask: None,
                },
                &mut |_, _| {},
            )
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
        };
        assert!(build(vec![], None).contains("no configurations"));
        let some = |labels: &[&'static str]| -> Vec<ConfigurationImage> {
            labels
                .iter()
                .map(|l| config(l, &pos, vec![], &photo))
                .collect()
        };
        let e = build(some(&["neutral", "u", "a"]), Some(&cam));
        assert!(e.contains("`i`"), "{e}");
        let small = RgbaImage::new(64, 64);
        let mut cfgs = some(&["neutral", "u", "a", "i"]);
        cfgs[2].image = &small;
        let e = build(cfgs, Some(&cam));
        assert!(
            e.contains("`a`") && e.contains("(64, 64)") && e.contains("(128, 128)"),
            "{e}"
        );
        let short = &pos[..3];
        let mut cfgs = some(&["neutral", "u", "a", "i"]);
        cfgs[1].skin_positions = short;
        let e = build(cfgs, Some(&cam));
        assert!(
            e.contains("`u`") && e.contains("3 vertices, expected 9"),
            "{e}"
        );
    }
}
