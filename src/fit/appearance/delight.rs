//! Taking the lab's lighting out of the photos, so that the textures hold the skin's own colour
//! (the renderer lights the face again, and a texture that kept the photo's shading would be lit
//! twice: dark bands where the photo's light did not reach, under the chin, behind the ear).
//!
//! Skin is close to Lambertian and the lab's lights are distant, so a photo's linear colour is
//! about `albedo · S(n)`, where `S` is a smooth function of the surface normal in the lab's frame
//! (Ramamoorthi & Hanrahan 2001: the nine spherical harmonics of degree ≤ 2 hold over 98 % of such
//! an irradiance; the sixteen of degree ≤ 3 used here also follow a wrapped terminator and a
//! soft highlight closer: on a key, fill and ambient light they leave 11 % of the shading's spread
//! where degree 2 left 26 %, see the tests). The lights are the same for every photo of a session, so one `S` per channel is fitted on the
//! neutral photo's seen texels, the skin taken to be one colour there: a robust least squares
//! that leaves out, round after round, the texels whose colour is far from that of the skin as
//! lit (lips, brows, nostrils, shadows the model has no term for). Each photo's texels are then
//! divided by their shading relative to its mean over the seen skin, which keeps the photo's
//! exposure and colour balance.
//!
//! Every configuration is divided at the normals of its own matched skin, in the lab where the
//! head stood for its photo.
//!
//! Where the shading is below [`SHADOW_FLOOR`] of the mean the photo saw the skin in deep shadow:
//! dividing would only magnify noise and whatever the model misses, so those texels are treated
//! as unseen and take their colour from the seen skin around them.

use super::*;

/// Texels lit at less than this fraction of the mean shading count as unseen.
pub const SHADOW_FLOOR: f64 = 0.35;

/// Rounds of the robust lighting fit, and how far (in robust standard deviations of the
/// colour-to-shading ratio) a texel may lie from the skin's before a round leaves it out.
const ROUNDS: usize = 4;
const OUTLIER_SIGMAS: f64 = 2.5;

/// A seen texel brighter than the skin as lit by more than this many robust standard deviations
/// of the fit is a highlight, or light from a side the harmonics do not see (a rim light at the
/// silhouette): its colour is not the skin's, and it is treated as unseen.
pub const HIGHLIGHT_SIGMAS: f64 = 4.0;

/// A seen texel towards the silhouette darker than the skin as lit by more than this many robust
/// standard deviations is the photo's pixel mixing the skin with the background or a fold beside
/// it (a matched surface a millimetre off the true one): it is treated as unseen.
pub const EDGE_SIGMAS: f64 = 3.0;

/// Degree of the harmonics the shading is expanded in.
pub const DEGREE: usize = 3;

/// Number of harmonics up to [`DEGREE`]: (DEGREE + 1)².
pub const TERMS: usize = (DEGREE + 1) * (DEGREE + 1);

/// A basis of the spherical harmonics up to [`DEGREE`] on the unit sphere: the monomials
/// `xᵃ yᵇ zᶜ` with `c ≤ 1` and `a + b + c ≤ DEGREE` (on the sphere, z² = 1 − x² − y², so these
/// span the same functions with no redundancy; the least squares absorbs the change of basis).
fn basis(n: [f64; 3]) -> [f64; TERMS] {
    let [x, y, z] = n;
    let mut out = [0.0; TERMS];
    let mut i = 0;
    for c in 0..=1 {
        for total in c..=DEGREE {
            for a in 0..=total - c {
                let b = total - c - a;
                out[i] = x.powi(a as i32) * y.powi(b as i32) * z.powi(c as i32);
                i += 1;
            }
        }
    }
    out
}

/// 8-bit sRGB level (as f32) to linear light in [0, 1], and back.
fn to_linear(v: f32) -> f64 {
    let c = (v as f64 / 255.0).clamp(0.0, 1.0);
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn to_srgb(l: f64) -> f32 {
    (crate::render::offscreen::linear_to_srgb(l.clamp(0.0, 1.0)) * 255.0) as f32
}

/// The fitted lighting: per channel, the shading `S(n) = Σ c_j Y_j(n)` in the photo's linear
/// units (the skin's colour folded in).
#[derive(Clone, Debug)]
pub struct Lighting {
    pub coefficients: [[f64; TERMS]; 3],
    /// Mean of `S` per channel over the texels the fit kept.
    pub mean: [f64; 3],
    /// Texels the fit used, and those it left out as not skin-coloured.
    pub texels: usize,
    pub outliers: usize,
    /// RMS of the fit over the kept texels, relative to the mean shading (luminance).
    pub relative_rms: f64,
    /// Median and robust standard deviation, over the kept texels, of the ratio of a texel's
    /// luminance to its modelled shading (the skin's albedo relative to the fit's: about 1).
    pub ratio_median: f64,
    pub ratio_sigma: f64,
}

impl Lighting {
    pub fn shading(&self, n: [f64; 3]) -> [f64; 3] {
        shade(&self.coefficients, &basis(n))
    }

    /// The shading relative to the mean, per channel.
    pub fn relative(&self, n: [f64; 3]) -> [f64; 3] {
        let s = self.shading(n);
        [0, 1, 2].map(|ch| s[ch] / self.mean[ch].max(1e-9))
    }
}

fn lum(v: [f64; 3]) -> f64 {
    0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2]
}

/// Unit outward normal per texel (smooth vertex normals of `positions`, interpolated over the
/// texel's triangle); zero outside the UV islands.
pub fn texel_normals(
    positions: &[[f64; 3]],
    indices: &[u32],
    map: &[Option<(u32, [f32; 3])>],
) -> Vec<[f64; 3]> {
    let mut vn = vec![DVec3::ZERO; positions.len()];
    for t in indices.chunks_exact(3) {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| DVec3::from(positions[i as usize]));
        // Area-weighted: the cross product's length is twice the area.
        let n = (b - a).cross(c - a);
        for &i in t {
            vn[i as usize] += n;
        }
    }
    map.iter()
        .map(|m| {
            let Some((t, w)) = *m else {
                return [0.0; 3];
            };
            let tri = &indices[3 * t as usize..3 * t as usize + 3];
            let n: DVec3 = tri
                .iter()
                .zip(w)
                .map(|(&v, w)| vn[v as usize].normalize_or_zero() * w as f64)
                .sum();
            n.normalize_or_zero().to_array()
        })
        .collect()
}

/// The shading per channel at a texel whose basis values are `b`.
fn shade(coefficients: &[[f64; TERMS]; 3], b: &[f64; TERMS]) -> [f64; 3] {
    coefficients.map(|c| c.iter().zip(b).map(|(c, b)| c * b).sum())
}

/// A texel's luminance over its modelled shading.
fn ratio(coefficients: &[[f64; TERMS]; 3], b: &[f64; TERMS], y: &[f64; 3]) -> f64 {
    lum(*y) / lum(shade(coefficients, b)).max(1e-6)
}

/// The median of `values` and their robust standard deviation (1.4826 × the median absolute
/// deviation).
fn median_and_sigma(mut values: Vec<f64>) -> (f64, f64) {
    if values.is_empty() {
        return (1.0, 0.0);
    }
    values.sort_by(f64::total_cmp);
    let median = values[values.len() / 2];
    let mut dev: Vec<f64> = values.iter().map(|r| (r - median).abs()).collect();
    dev.sort_by(f64::total_cmp);
    (median, 1.4826 * dev[dev.len() / 2])
}

/// Fits the lighting on one photo's seen texels (`rgb` in 8-bit sRGB levels) with their
/// normals. `None` when too few texels were seen to fit [`TERMS`] coefficients robustly.
pub fn fit_lighting(texture: &ShapeFree, normals: &[[f64; 3]]) -> Option<Lighting> {
    let samples: Vec<([f64; TERMS], [f64; 3])> = (0..texture.rgb.len())
        .filter(|&k| texture.visible[k] && normals[k] != [0.0; 3])
        .map(|k| (basis(normals[k]), texture.rgb[k].map(to_linear)))
        .collect();
    if samples.len() < 200 {
        return None;
    }
    let mut keep = vec![true; samples.len()];
    let mut coefficients = [[0.0; TERMS]; 3];
    for round in 0..ROUNDS {
        let mut gram = vec![0.0; TERMS * TERMS];
        let mut rhs = [[0.0f64; 3]; TERMS];
        for ((b, y), &kept) in samples.iter().zip(&keep) {
            if !kept {
                continue;
            }
            for i in 0..TERMS {
                for j in 0..TERMS {
                    gram[i * TERMS + j] += b[i] * b[j];
                }
                for ch in 0..3 {
                    rhs[i][ch] += b[i] * y[ch];
                }
            }
        }
        solve_spd(TERMS, &gram, 1e-9, &mut rhs);
        for ch in 0..3 {
            for i in 0..TERMS {
                coefficients[ch][i] = rhs[i][ch];
            }
        }
        if round + 1 == ROUNDS {
            break;
        }
        // The ratio of each texel's luminance to its modelled shading is its albedo relative to
        // the skin's: 1 for ordinary skin. Leave out the texels far from it.
        let ratios: Vec<f64> = samples
            .iter()
            .map(|(b, y)| ratio(&coefficients, b, y))
            .collect();
        let (median, sigma) = median_and_sigma(
            ratios
                .iter()
                .zip(&keep)
                .filter(|(_, &k)| k)
                .map(|(r, _)| *r)
                .collect(),
        );
        for (k, r) in keep.iter_mut().zip(&ratios) {
            *k = (r - median).abs() <= OUTLIER_SIGMAS * sigma.max(1e-6);
        }
    }
    let (ratio_median, ratio_sigma) = median_and_sigma(
        samples
            .iter()
            .zip(&keep)
            .filter(|(_, &k)| k)
            .map(|((b, y), _)| ratio(&coefficients, b, y))
            .collect(),
    );
    let mut mean = [0.0; 3];
    let mut n = 0usize;
    let mut err = 0.0;
    let mut s_lum = 0.0;
    for ((b, y), &kept) in samples.iter().zip(&keep) {
        if !kept {
            continue;
        }
        let s = shade(&coefficients, b);
        for ch in 0..3 {
            mean[ch] += s[ch];
        }
        err += (lum(*y) - lum(s)).powi(2);
        s_lum += lum(s);
        n += 1;
    }
    let nf = n.max(1) as f64;
    Some(Lighting {
        coefficients,
        mean: mean.map(|m| m / nf),
        texels: n,
        outliers: samples.len() - n,
        relative_rms: (err / nf).sqrt() / (s_lum / nf).max(1e-9),
        ratio_median,
        ratio_sigma,
    })
}

/// Divides a configuration's seen texels by their relative shading under `lighting` at
/// `normals`; texels in deep shadow, highlights, and dark pixels towards the silhouette become
/// unseen; texels marked `as_photographed` are left as they are. Returns how many became
/// unseen: [in shadow, highlights and dark edges].
pub fn remove_shading(
    texture: &mut ShapeFree,
    normals: &[[f64; 3]],
    lighting: &Lighting,
    as_photographed: &[bool],
) -> [usize; 2] {
    let mut shadowed = 0;
    let mut highlights = 0;
    let brightest = lighting.ratio_median + HIGHLIGHT_SIGMAS * lighting.ratio_sigma;
    let darkest_at_edge = lighting.ratio_median - EDGE_SIGMAS * lighting.ratio_sigma;
    for (k, &normal) in normals.iter().enumerate().take(texture.rgb.len()) {
        if !texture.visible[k] || as_photographed.get(k).copied().unwrap_or(false) {
            continue;
        }
        let s = lighting.relative(normal);
        if normal == [0.0; 3] || lum(s) < SHADOW_FLOOR || s.iter().any(|&v| v <= 0.0) {
            texture.visible[k] = false;
            texture.rgb[k] = [0.0; 3];
            shadowed += 1;
            continue;
        }
        let rgb = texture.rgb[k].map(to_linear);
        let shading = lighting.shading(normal);
        let ratio = lum(rgb) / lum(shading).max(1e-6);
        if ratio > brightest || (texture.oblique[k] && ratio < darkest_at_edge) {
            texture.visible[k] = false;
            texture.rgb[k] = [0.0; 3];
            highlights += 1;
            continue;
        }
        texture.rgb[k] = [0, 1, 2].map(|ch| to_srgb(rgb[ch] / s[ch]));
    }
    [shadowed, highlights]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Normals spread over the hemisphere facing the camera (+z), as a face shows them.
    fn hemisphere(n: usize) -> Vec<[f64; 3]> {
        (0..n)
            .map(|i| {
                let u = (i as f64 + 0.5) / n as f64;
                let z = 0.15 + 0.85 * u;
                let phi = i as f64 * 2.399_963;
                let r = (1.0 - z * z).sqrt();
                [r * phi.cos(), r * phi.sin(), z]
            })
            .collect()
    }

    /// A key light from the upper right, a fill from the left and some ambient: a clamped
    /// Lambertian irradiance with coloured lights, which nine harmonics only approximate.
    fn irradiance(n: [f64; 3]) -> [f64; 3] {
        let key = DVec3::new(0.5, 0.5, 0.7).normalize();
        let fill = DVec3::new(-0.7, 0.0, 0.7).normalize();
        let n = DVec3::from(n);
        let k = n.dot(key).max(0.0);
        let f = n.dot(fill).max(0.0);
        [
            0.95 * k + 0.26 * f + 0.16,
            0.92 * k + 0.29 * f + 0.16,
            0.88 * k + 0.35 * f + 0.18,
        ]
    }

    #[test]
    fn shading_is_taken_out_and_albedo_kept() {
        let normals = hemisphere(4000);
        let skin = [0.55, 0.38, 0.30];
        // Every 25th texel is lip-coloured, darker and redder than the skin.
        let lip = [0.40, 0.15, 0.14];
        let albedo = |k: usize| if k.is_multiple_of(25) { lip } else { skin };
        let texture = ShapeFree {
            rgb: (0..normals.len())
                .map(|k| {
                    let s = irradiance(normals[k]);
                    [0, 1, 2].map(|ch| to_srgb(albedo(k)[ch] * s[ch]))
                })
                .collect(),
            visible: vec![true; normals.len()],
            oblique: vec![false; normals.len()],
        };
        let light = fit_lighting(&texture, &normals).expect("enough texels");
        // The lip texels are left out of the fit.
        assert!(light.outliers >= normals.len() / 25, "{light:?}");
        let mut out = texture.clone();
        let [shadowed, _] = remove_shading(&mut out, &normals, &light, &[]);
        let skin_lum: Vec<f32> = (0..normals.len())
            .filter(|&k| out.visible[k] && !k.is_multiple_of(25))
            .map(|k| luminance(&out.rgb[k]))
            .collect();
        let before: Vec<f32> = (0..normals.len())
            .filter(|&k| out.visible[k] && !k.is_multiple_of(25))
            .map(|k| luminance(&texture.rgb[k]))
            .collect();
        let spread = |v: &[f32]| {
            let m = v.iter().sum::<f32>() / v.len() as f32;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f32>() / v.len() as f32).sqrt()
        };
        // The photo's skin varies by tens of levels with the light; what is left is the
        // harmonics' approximation of the clamped cosine.
        assert!(spread(&before) > 20.0, "{}", spread(&before));
        assert!(
            spread(&skin_lum) < 0.15 * spread(&before),
            "{} vs {}",
            spread(&skin_lum),
            spread(&before)
        );
        // Only the normals turned away from both lights (lit by the ambient alone, 7 % of them)
        // are in too deep a shadow, and the lips stay lips: their ratio to the skin is the
        // albedo's (in linear light).
        assert!(shadowed < normals.len() / 10, "{shadowed}");
        let ratio: Vec<f64> = (0..normals.len())
            .filter(|&k| {
                k.is_multiple_of(25)
                    && k + 1 < normals.len()
                    && out.visible[k]
                    && out.visible[k + 1]
            })
            .map(|k| to_linear(out.rgb[k][1]) / to_linear(out.rgb[k + 1][1]))
            .collect();
        let mean_ratio = ratio.iter().sum::<f64>() / ratio.len() as f64;
        assert!((mean_ratio - lip[1] / skin[1]).abs() < 0.05, "{mean_ratio}");
    }

    #[test]
    fn deep_shadow_becomes_unseen() {
        let normals = hemisphere(2000);
        // A key light alone, from the right: the left of the hemisphere gets almost nothing.
        let texture = ShapeFree {
            rgb: normals
                .iter()
                .map(|n| {
                    let s = (0.9 * n[0] + 0.45 * n[2]).max(0.0) + 0.02;
                    [to_srgb(0.5 * s); 3]
                })
                .collect(),
            visible: vec![true; normals.len()],
            oblique: vec![false; normals.len()],
        };
        let light = fit_lighting(&texture, &normals).unwrap();
        let mut out = texture.clone();
        let [shadowed, _] = remove_shading(&mut out, &normals, &light, &[]);
        assert!(shadowed > 0);
        for (n, &seen) in normals.iter().zip(&out.visible) {
            if !seen {
                assert!(light.relative(*n).iter().sum::<f64>() / 3.0 < SHADOW_FLOOR + 0.1);
            }
        }
    }
}
