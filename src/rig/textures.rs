//! The three shape-free textures of a hand-rigged speaker and its neutral texture, painted in
//! the skin's UV space from MakeHuman's masks (lips, inside of the mouth) and from anatomy: each
//! texel knows its place on the neutral face ([`uv_position_map`]), so the nasolabial
//! (nasogenian) fold, the chin crease, brows and cheeks are drawn where they are on the head.
//!
//! What changes, after the paper (§2.2): \[u\] darker, more saturated lips with the fine creases of
//! compressed rounded lips; \[a\] stretched, paler lips and the crease between the lower lip and
//! the chin; \[i\] the nasolabial fold darker. The forehead never changes.

use std::path::Path;

use image::{GrayImage, RgbImage};
use serde::{Deserialize, Serialize};

use crate::model::generic::GenericHead;
use crate::model::raster::uv_position_map;

/// File names (without `.png`), in the order of [`paint`]'s result.
pub const NAMES: [&str; 4] = ["neutral", "u", "a", "i"];

/// Colours (sRGB) and strengths.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TextureRecipe {
    /// Side in texels (square).
    pub size: u32,
    pub skin: [u8; 3],
    pub lips: [u8; 3],
    pub mouth: [u8; 3],
    pub brows: [u8; 3],
    pub cheeks: [u8; 3],
    /// The colour folds and creases darken towards.
    pub crease: [u8; 3],
    pub u: Appearance,
    pub a: Appearance,
    pub i: Appearance,
}

/// How one of the \[u\], \[a\], \[i\] textures differs from the neutral one.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Appearance {
    /// The lip colour in this configuration.
    pub lips: [u8; 3],
    /// 0–1: darkening of fine vertical creases on the lips (compressed, rounded lips).
    pub lip_creases: f64,
    /// 0–1: darkening of the mentolabial sulcus (chin crease).
    pub chin_crease: f64,
    /// 0–1: darkening of the nasolabial fold.
    pub nasolabial: f64,
}

/// The feature points the painting uses (mm, bite-plane frame).
pub struct Landmarks {
    pub ala: [f32; 3],
    pub lip_corner: [f32; 3],
    pub lower_lip: [f32; 3],
    pub pogonion: [f32; 3],
    pub brow: [[f32; 3]; 3],
    pub cheek: [f32; 3],
    pub hairline: [f32; 3],
}

impl Landmarks {
    /// From the generic head's feature points (the left-side ones; the face is symmetric).
    pub fn of(g: &GenericHead) -> Result<Landmarks, String> {
        let p = |k: &str| g.feature_point(k).ok_or(format!("head.ron lacks FDP {k}"));
        Ok(Landmarks {
            ala: p("9.1")?,
            lip_corner: p("8.3")?,
            lower_lip: p("8.2")?,
            pogonion: p("2.10")?,
            brow: [p("4.1")?, p("4.3")?, p("4.5")?],
            cheek: p("5.1")?,
            hairline: p("11.1")?,
        })
    }

    /// 0–1: on the nasolabial fold, a line from just above and beside the ala to beyond and
    /// below the lip corner (both sides, front of the face only), 2 mm wide (σ).
    pub fn nasolabial(&self, p: [f32; 3]) -> f32 {
        let gate = front_gate(p[2], self.lip_corner[2] - 10.0);
        if gate == 0.0 {
            return 0.0;
        }
        let a = [self.ala[0] + 3.0, self.ala[1] + 1.0];
        let b = [self.lip_corner[0] + 7.0, self.lip_corner[1] - 7.0];
        let d = seg_dist([p[0].abs(), p[1]], a, b);
        gate * (-d * d / (2.0 * 2.0 * 2.0)).exp()
    }

    /// 0–1: the chin crease (mentolabial sulcus), a horizontal band 45 % of the way from the
    /// lower lip's middle to the chin boss, fading out beyond 60 % of the mouth's half-width.
    pub fn chin_crease(&self, p: [f32; 3]) -> f32 {
        let gate = front_gate(p[2], self.pogonion[2] - 12.0);
        let y0 = self.lower_lip[1] + 0.45 * (self.pogonion[1] - self.lower_lip[1]);
        let half = 0.6 * self.lip_corner[0];
        let dy = p[1] - y0;
        gate * (-dy * dy / (2.0 * 1.5 * 1.5)).exp() * (-(p[0] / half).powi(4)).exp()
    }

    /// 0–1: the eyebrows, along 4.1–4.3–4.5 (mirrored), 3 mm half-width, front of the head.
    pub fn brows(&self, p: [f32; 3]) -> f32 {
        let gate = front_gate(p[2], self.brow[2][2] - 12.0);
        let q = [p[0].abs(), p[1]];
        let b = self.brow.map(|v| [v[0], v[1] + 2.0]);
        let d = seg_dist(q, b[0], b[1]).min(seg_dist(q, b[1], b[2]));
        gate * smooth(1.0 - (d - 1.5) / 2.0)
    }

    /// 0–1: the cheeks' colour, a broad Gaussian (σ 14 mm) on each cheek.
    pub fn cheeks(&self, p: [f32; 3]) -> f32 {
        let gate = front_gate(p[2], self.cheek[2] - 25.0);
        let (dx, dy) = (p[0].abs() - self.cheek[0], p[1] - self.cheek[1]);
        gate * (-(dx * dx + dy * dy) / (2.0 * 14.0 * 14.0)).exp()
    }

    /// The forehead: above the brows by 10 mm, below the hairline by 5 mm, |x| < 25 mm, front.
    pub fn forehead(&self, p: [f32; 3]) -> bool {
        p[1] > self.brow[1][1] + 10.0
            && p[1] < self.hairline[1] - 5.0
            && p[0].abs() < 25.0
            && p[2] > self.hairline[2] - 25.0
    }
}

/// 0 behind `z0`, 1 from 8 mm in front of it, smooth between: keeps a region on the front of
/// the face without a visible edge.
fn front_gate(z: f32, z0: f32) -> f32 {
    smooth((z - z0) / 8.0)
}

fn smooth(t: f32) -> f32 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn seg_dist(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let t = ((ap[0] * ab[0] + ap[1] * ab[1]) / (ab[0] * ab[0] + ab[1] * ab[1])).clamp(0.0, 1.0);
    let (dx, dy) = (ap[0] - t * ab[0], ap[1] - t * ab[1]);
    (dx * dx + dy * dy).sqrt()
}

fn mix(a: [f32; 3], b: [u8; 3], w: f32) -> [f32; 3] {
    let w = w.clamp(0.0, 1.0);
    [0, 1, 2].map(|k| a[k] * (1.0 - w) + b[k] as f32 * w)
}

/// A mask of the generic head (`masks/NAME.png`), at `size`².
pub fn load_mask(generic_dir: &Path, name: &str, size: u32) -> Result<GrayImage, String> {
    let path = generic_dir.join("masks").join(format!("{name}.png"));
    let img = image::open(&path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?
        .to_luma8();
    Ok(if img.dimensions() == (size, size) {
        img
    } else {
        image::imageops::resize(&img, size, size, image::imageops::FilterType::Triangle)
    })
}

/// Paints neutral, \[u\], \[a\], \[i\].
pub fn paint(
    rec: &TextureRecipe,
    generic: &GenericHead,
    generic_dir: &Path,
) -> Result<[RgbImage; 4], String> {
    let n = rec.size;
    if !(64..=4096).contains(&n) {
        return Err(format!("size {n} is outside 64..4096"));
    }
    let lm = Landmarks::of(generic)?;
    let lips = load_mask(generic_dir, "lips", n)?;
    let mouth = load_mask(generic_dir, "inside-mouth", n)?;
    let pos = uv_position_map(generic.skin(), n as usize);
    let looks = [None, Some(&rec.u), Some(&rec.a), Some(&rec.i)];
    let mut out = looks.map(|_| RgbImage::new(n, n));
    for row in 0..n {
        for col in 0..n {
            let k = (row * n + col) as usize;
            let ml = lips.get_pixel(col, row)[0] as f32 / 255.0;
            let mm = mouth.get_pixel(col, row)[0] as f32 / 255.0;
            let mut base = rec.skin.map(|c| c as f32);
            if let Some(p) = pos[k] {
                base = mix(base, rec.cheeks, 0.35 * lm.cheeks(p));
                base = mix(base, rec.brows, 0.75 * lm.brows(p));
            }
            base = mix(base, rec.mouth, mm);
            for (img, look) in out.iter_mut().zip(&looks) {
                let mut c = mix(base, look.map_or(rec.lips, |l| l.lips), ml);
                if let (Some(l), Some(p)) = (look, pos[k]) {
                    if l.lip_creases > 0.0 && ml > 0.0 {
                        let stripe = 0.5 + 0.5 * (std::f32::consts::TAU * p[0] / 2.2).cos();
                        c = mix(c, rec.crease, l.lip_creases as f32 * ml * stripe);
                    }
                    c = mix(c, rec.crease, l.chin_crease as f32 * lm.chin_crease(p));
                    c = mix(c, rec.crease, l.nasolabial as f32 * lm.nasolabial(p));
                }
                img.put_pixel(
                    col,
                    row,
                    image::Rgb(c.map(|v| v.round().clamp(0.0, 255.0) as u8)),
                );
            }
        }
    }
    Ok(out)
}

/// CIELAB (D65) of an sRGB colour.
pub fn lab(rgb: [u8; 3]) -> [f64; 3] {
    let lin = rgb.map(|c| {
        let c = c as f64 / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    });
    let x = (0.4124564 * lin[0] + 0.3575761 * lin[1] + 0.1804375 * lin[2]) / 0.95047;
    let y = 0.2126729 * lin[0] + 0.7151522 * lin[1] + 0.072175 * lin[2];
    let z = (0.0193339 * lin[0] + 0.119192 * lin[1] + 0.9503041 * lin[2]) / 1.08883;
    let f = |t: f64| {
        if t > 216.0 / 24389.0 {
            t.cbrt()
        } else {
            (24389.0 / 27.0 * t + 16.0) / 116.0
        }
    };
    let (fx, fy, fz) = (f(x), f(y), f(z));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// CIE76 colour difference.
pub fn delta_e(a: [u8; 3], b: [u8; 3]) -> f64 {
    let (p, q) = (lab(a), lab(b));
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lab_of_white_and_a_known_difference() {
        let w = lab([255, 255, 255]);
        assert!((w[0] - 100.0).abs() < 0.01 && w[1].abs() < 0.01 && w[2].abs() < 0.01);
        assert!(delta_e([0, 0, 0], [255, 255, 255]) > 99.9);
        assert_eq!(delta_e([10, 20, 30], [10, 20, 30]), 0.0);
    }
}

#[cfg(test)]
mod committed {
    //! ΔE of the committed default speaker's textures, per region.
    use super::*;
    use std::path::PathBuf;

    #[test]
    fn appearance_changes_where_the_paper_says() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        let gdir = root.join("assets/generic");
        let g = GenericHead::load(&gdir).unwrap();
        let lm = Landmarks::of(&g).unwrap();
        let tdir = root.join("assets/speakers/rigged/textures");
        let tex: Vec<RgbImage> = NAMES
            .iter()
            .map(|n| {
                image::open(tdir.join(format!("{n}.png")))
                    .unwrap()
                    .to_rgb8()
            })
            .collect();
        let n = tex[0].width();
        assert!(tex.iter().all(|t| t.dimensions() == (n, n)));
        let lips = load_mask(&gdir, "lips", n).unwrap();
        let pos = uv_position_map(g.skin(), n as usize);
        // Regions: lips (MakeHuman's mask), nasolabial fold and forehead (by anatomy).
        let mut sums = [[0.0f64; 3]; 3];
        let mut counts = [0usize; 3];
        for row in 0..n {
            for col in 0..n {
                let k = (row * n + col) as usize;
                let region = if lips.get_pixel(col, row)[0] >= 128 {
                    Some(0)
                } else if let Some(p) = pos[k] {
                    if lm.nasolabial(p) > 0.5 {
                        Some(1)
                    } else if lm.forehead(p) {
                        Some(2)
                    } else {
                        None
                    }
                } else {
                    None
                };
                let Some(r) = region else { continue };
                counts[r] += 1;
                let base = tex[0].get_pixel(col, row).0;
                for t in 0..3 {
                    sums[r][t] += delta_e(base, tex[t + 1].get_pixel(col, row).0);
                }
            }
        }
        let names = ["lips", "nasolabial", "forehead"];
        let mut mean = [[0.0f64; 3]; 3];
        for r in 0..3 {
            assert!(
                counts[r] > 50,
                "region {} has {} texels",
                names[r],
                counts[r]
            );
            for t in 0..3 {
                mean[r][t] = sums[r][t] / counts[r] as f64;
            }
            println!(
                "mean ΔE vs neutral in {:<10} ({:5} texels): [u] {:5.2}  [a] {:5.2}  [i] {:5.2}",
                names[r], counts[r], mean[r][0], mean[r][1], mean[r][2]
            );
        }
        // [u] and [a] change the lips, [i] the nasolabial fold; none touches the forehead.
        assert!(mean[0][0] >= 3.0 && mean[0][1] >= 3.0, "lips {:?}", mean[0]);
        assert!(mean[1][2] >= 3.0, "nasolabial {:?}", mean[1]);
        assert!(mean[2].iter().all(|&e| e < 1.0), "forehead {:?}", mean[2]);
    }
}
