//! The true speaker's skin appearance: shape-free textures in the skin's UV space whose colour
//! follows the articulation (creases darken where the skin is compressed, the lips' colour thins
//! where they stretch), the blend matrix B that the renderer uses (`w = B·[1, a]`, exact at
//! neutral, \[u\], \[a\] and \[i\]), and the photos of each configuration from a calibrated camera.

use image::{GrayImage, Rgba, RgbaImage};

use crate::model::mesh::Part;
use crate::params::{Params, N_PARAMS};

use super::spec::Appearance;
use crate::rng::Rng;

/// For each texel of a `size`² texture: the skin triangle covering it and the barycentric
/// weights (texel centres; `None` outside every triangle).
pub struct UvMap {
    pub size: u32,
    pub texels: Vec<Option<([u32; 3], [f32; 3])>>,
}

impl UvMap {
    pub fn new(skin: &Part, size: u32) -> UvMap {
        let s = size as f32;
        let mut texels = vec![None; (size * size) as usize];
        for t in skin.indices.chunks_exact(3) {
            let uv: Vec<[f32; 2]> = t
                .iter()
                .map(|&i| {
                    let q = skin.uvs[i as usize];
                    [q[0] * s - 0.5, q[1] * s - 0.5]
                })
                .collect();
            let (x0, x1) = (
                uv.iter().map(|q| q[0]).fold(f32::MAX, f32::min),
                uv.iter().map(|q| q[0]).fold(f32::MIN, f32::max),
            );
            let (y0, y1) = (
                uv.iter().map(|q| q[1]).fold(f32::MAX, f32::min),
                uv.iter().map(|q| q[1]).fold(f32::MIN, f32::max),
            );
            let det = (uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1])
                - (uv[2][0] - uv[0][0]) * (uv[1][1] - uv[0][1]);
            if det.abs() < 1e-12 {
                continue;
            }
            for y in (y0.ceil().max(0.0) as u32)..=(y1.floor().min(s - 1.0).max(0.0) as u32) {
                for x in (x0.ceil().max(0.0) as u32)..=(x1.floor().min(s - 1.0).max(0.0) as u32) {
                    let (px, py) = (x as f32, y as f32);
                    let b1 = ((px - uv[0][0]) * (uv[2][1] - uv[0][1])
                        - (uv[2][0] - uv[0][0]) * (py - uv[0][1]))
                        / det;
                    let b2 = ((uv[1][0] - uv[0][0]) * (py - uv[0][1])
                        - (px - uv[0][0]) * (uv[1][1] - uv[0][1]))
                        / det;
                    let b0 = 1.0 - b1 - b2;
                    if b0 >= -1e-4 && b1 >= -1e-4 && b2 >= -1e-4 {
                        texels[(y * size + x) as usize] = Some(([t[0], t[1], t[2]], [b0, b1, b2]));
                    }
                }
            }
        }
        UvMap { size, texels }
    }

    /// A per-vertex field interpolated at each texel (0 outside the skin).
    pub fn interpolate(&self, field: &[f64]) -> Vec<f64> {
        self.texels
            .iter()
            .map(|t| match t {
                Some((c, w)) => (0..3).map(|k| w[k] as f64 * field[c[k] as usize]).sum(),
                None => 0.0,
            })
            .collect()
    }
}

/// The lip mask (0..1) at texture coordinate `uv` (glTF convention).
pub fn mask_at(mask: &GrayImage, uv: [f32; 2]) -> f32 {
    let (w, h) = mask.dimensions();
    let x = ((uv[0].clamp(0.0, 1.0) * w as f32) as u32).min(w - 1);
    let y = ((uv[1].clamp(0.0, 1.0) * h as f32) as u32).min(h - 1);
    mask.get_pixel(x, y)[0] as f32 / 255.0
}

/// The skin's textures: a neutral one and one per configuration on demand.
pub struct Skin {
    pub map: UvMap,
    /// Lip weight per texel.
    lips: Vec<f64>,
    /// Low-frequency tone variation per texel (±).
    tone: Vec<f64>,
    skin: [f64; 3],
    lip: [f64; 3],
}

impl Skin {
    pub fn new(part: &Part, mask: &GrayImage, look: &Appearance, seed: u64) -> Skin {
        let map = UvMap::new(part, look.texture_size);
        let n = look.texture_size;
        let mut rng = Rng::new(seed ^ 0x5C1);
        let waves: Vec<(f64, f64, f64, f64)> = (0..6)
            .map(|_| {
                (
                    rng.uniform(2.0, 9.0),
                    rng.uniform(2.0, 9.0),
                    rng.uniform(0.0, 6.3),
                    rng.uniform(0.01, 0.03),
                )
            })
            .collect();
        let mut lips = Vec::with_capacity((n * n) as usize);
        let mut tone = Vec::with_capacity((n * n) as usize);
        for y in 0..n {
            for x in 0..n {
                let uv = [(x as f32 + 0.5) / n as f32, (y as f32 + 0.5) / n as f32];
                lips.push(mask_at(mask, uv) as f64);
                let (u, v) = (uv[0] as f64, uv[1] as f64);
                tone.push(
                    waves
                        .iter()
                        .map(|(a, b, p, amp)| amp * (a * u * 6.3 + b * v * 6.3 + p).sin())
                        .sum(),
                );
            }
        }
        let lin = |c: [u8; 3]| c.map(|v| v as f64 / 255.0);
        Skin {
            map,
            lips,
            tone,
            skin: lin(look.skin),
            lip: lin(look.lips),
        }
    }

    /// The texture of a configuration whose skin vertices are compressed / stretched so much.
    pub fn texture(&self, compression: &[f64], stretch: &[f64]) -> RgbaImage {
        let n = self.map.size;
        let comp = self.map.interpolate(compression);
        let str_ = self.map.interpolate(stretch);
        let mut img = RgbaImage::new(n, n);
        for (i, px) in img.pixels_mut().enumerate() {
            let l = self.lips[i];
            // Stretched lips thin out towards the skin colour; compressed skin darkens (creases).
            let lip_w = l * (1.0 - (1.2 * str_[i]).min(0.6));
            let dark = 1.0 - (1.6 * comp[i]).min(0.45);
            let c: Vec<u8> = (0..3)
                .map(|k| {
                    let base = self.skin[k] * (1.0 - lip_w) + self.lip[k] * lip_w;
                    ((base + self.tone[i]) * dark * 255.0)
                        .round()
                        .clamp(0.0, 255.0) as u8
                })
                .collect();
            *px = Rgba([c[0], c[1], c[2], 255]);
        }
        img
    }
}

/// B (3×7) with `B·[1, a_c] = e_c` for the \[u\], \[a\] and \[i\] configurations and 0 at neutral: the
/// minimum-norm solution, so other configurations blend smoothly between them.
pub fn blend_matrix(u: &Params, a: &Params, i: &Params) -> [[f64; 7]; 3] {
    let cols: [[f64; 7]; 4] = [[0.0; 6], *u, *a, *i].map(|p: Params| {
        let mut c = [1.0; 7];
        c[1..].copy_from_slice(&p);
        c
    });
    // B = E (XᵀX)⁻¹ Xᵀ with X = 7×4 (columns `cols`), E = [0 | I₃].
    let mut g = [[0.0; 4]; 4];
    for r in 0..4 {
        for c in 0..4 {
            g[r][c] = (0..7).map(|k| cols[r][k] * cols[c][k]).sum();
        }
    }
    let mut b = [[0.0; 7]; 3];
    for (row, out) in b.iter_mut().enumerate() {
        let mut e = [0.0; 4];
        e[row + 1] = 1.0;
        // y = G⁻¹ e (G symmetric), then B_row = Σ_j y_j · cols_j.
        let y = super::truth::solve4(g, e);
        for k in 0..7 {
            out[k] = (0..4).map(|j| y[j] * cols[j][k]).sum();
        }
    }
    b
}

/// The renderer's blend: `colour = neutral + Σ w_k (T_k − neutral)`, `w = B·[1, a]`.
pub fn blend(neutral: &RgbaImage, t: [&RgbaImage; 3], b: &[[f64; 7]; 3], a: &Params) -> RgbaImage {
    let w: Vec<f64> = b
        .iter()
        .map(|row| row[0] + (0..N_PARAMS).map(|k| row[k + 1] * a[k]).sum::<f64>())
        .collect();
    let mut out = neutral.clone();
    for (i, px) in out.pixels_mut().enumerate() {
        for c in 0..3 {
            let n = neutral.as_raw()[4 * i + c] as f64;
            let v = n
                + (0..3)
                    .map(|k| w[k] * (t[k].as_raw()[4 * i + c] as f64 - n))
                    .sum::<f64>();
            px[c] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}
