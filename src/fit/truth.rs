//! Scoring a fit against the ground truth of a synthetic session (`--truth DIR`, the session's
//! `truth/` folder). Nothing here feeds the fit: it only measures it.
//!
//! Our bite-plane frame is built from the recorded upper-teeth markers, the truth's from the
//! generic head's teeth; the two differ by a small rigid motion, found by fitting our neutral
//! skull markers onto the true ones (Kabsch) and applied to our meshes before measuring.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::align::Aligned;
use super::appearance::{at_texels, INSIDE_MOUTH};
use super::matching::project::Surface;
use super::report::{ParameterRecovery, Stat, TextureScore, TruthScores, Worst, FAR_LEVELS};
use crate::linalg::rigid::rigid;
use crate::linalg::sym_eigen;
use crate::model::clone::CloneTextures;
use crate::model::mesh::Part;
use crate::model::read_glb;
use crate::params::{Params, NAMES, N_PARAMS};
use crate::session::read_trc;
use crate::session::TruthFile;

#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    #[error("{path}: {what}")]
    Bad { path: PathBuf, what: String },
}

/// What the scoring needs of the fit.
pub struct Fitted<'a> {
    pub aligned: &'a Aligned,
    /// The matched neutral skin, and the skin's linear model `base + Σ a_k slope_k`.
    pub neutral_skin: &'a [[f64; 3]],
    pub skin_base: &'a [[f64; 3]],
    pub skin_slopes: &'a [Vec<[f64; 3]>],
    pub skin_indices: &'a [u32],
    pub skin_part_name: &'a str,
    /// FDP name → skin vertex: the generic head's, and those the session pairs with a marker.
    pub feature_points: &'a BTreeMap<String, u32>,
    pub paired_feature_points: &'a [u32],
    pub params: &'a [Params],
    pub variance_explained: f64,
    /// The clone's textures, scored against the true ones.
    pub textures: &'a CloneTextures,
}

/// The clone's textures against the true ones in `dir` (`clone/textures/*.png`), compared at
/// the truth's size over the texels of `skin`'s UV islands (`skin` in the bite-plane frame). A
/// clone texture of a larger size is box-averaged onto the truth's texels when the sizes divide,
/// else sampled at their centres.
///
/// Texels inside the mouth (the renderer's cavity factor of `skin` above [`INSIDE_MOUTH`]) are
/// left out and counted apart: no photo sees them, the renderer draws them as the mouth's dark
/// inside whatever their colour, and the fit paints them as mucosa for other viewers, while a
/// synthetic truth keeps its skin colour there.
pub fn texture_scores(
    ours: &CloneTextures,
    dir: &Path,
    skin: &Part,
) -> Result<Vec<TextureScore>, TruthError> {
    let bad = |path: PathBuf, what: String| TruthError::Bad { path, what };
    let truth_dir = dir.join("clone/textures");
    let truth = crate::model::clone::load_textures(&truth_dir)
        .map_err(|e| bad(truth_dir.clone(), e.to_string()))?;
    let lum =
        |p: &image::Rgba<u8>| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
    // Which texels lie in the UV islands, made again only if a texture's size differs from the
    // one before (the four textures of a clone share one size).
    // (size, texel map, each texel's depth inside the mouth).
    let mut map = (0usize, Vec::new(), Vec::new());
    let mut out = Vec::new();
    let mut as_skin = skin.clone();
    as_skin.name = "skin".into();
    let cavity = crate::render::cavity::cavity_factors(&crate::model::MeshSet {
        parts: vec![as_skin],
    });
    for ((name, mine), theirs) in CloneTextures::NAMES.iter().zip(ours.all()).zip(truth.all()) {
        let (w, h) = theirs.dimensions();
        if w != h {
            return Err(bad(
                truth_dir.join(format!("{name}.png")),
                format!("is {w}×{h}; textures are square"),
            ));
        }
        let (mw, mh) = mine.dimensions();
        let (kx, ky) = (mw / w.max(1), mh / h.max(1));
        let divides = kx >= 1 && ky >= 1 && mw == kx * w && mh == ky * h;
        let ours_at = |x: u32, y: u32| -> f64 {
            if divides {
                let mut sum = 0.0;
                for j in 0..ky {
                    for i in 0..kx {
                        sum += lum(mine.get_pixel(x * kx + i, y * ky + j));
                    }
                }
                sum / (kx * ky) as f64
            } else {
                let sx = (((x as f64 + 0.5) / w as f64 * mw as f64) as u32).min(mw - 1);
                let sy = (((y as f64 + 0.5) / h as f64 * mh as f64) as u32).min(mh - 1);
                lum(mine.get_pixel(sx, sy))
            }
        };
        if map.0 != w as usize {
            let texels = crate::model::raster::texel_map(skin, w as usize);
            let depth = at_texels(&texels, &skin.indices, |v| cavity[v]);
            map = (w as usize, texels, depth);
        }
        let mut diffs = Vec::new();
        let mut inside_mouth = 0;
        for (k, hit) in map.1.iter().enumerate() {
            if hit.is_none() {
                continue;
            }
            if map.2[k] > INSIDE_MOUTH {
                inside_mouth += 1;
                continue;
            }
            let (x, y) = ((k % w as usize) as u32, (k / w as usize) as u32);
            diffs.push(ours_at(x, y) - lum(theirs.get_pixel(x, y)));
        }
        let mut abs: Vec<f64> = diffs.iter().map(|d| d.abs()).collect();
        abs.sort_by(f64::total_cmp);
        let n = abs.len();
        out.push(TextureScore {
            texture: name.to_string(),
            texels: n,
            mean_abs: if n > 0 {
                abs.iter().sum::<f64>() / n as f64
            } else {
                0.0
            },
            p99_abs: if n > 0 { abs[(n - 1) * 99 / 100] } else { 0.0 },
            far_darker: diffs.iter().filter(|&&d| d < -FAR_LEVELS).count(),
            far_brighter: diffs.iter().filter(|&&d| d > FAR_LEVELS).count(),
            inside_mouth,
        });
    }
    Ok(out)
}

/// Scores `fit` against the truth in `dir`.
pub fn score(dir: &Path, fit: &Fitted) -> Result<TruthScores, TruthError> {
    let bad = |path: PathBuf, what: String| TruthError::Bad { path, what };
    let glb = dir.join("configurations.glb");
    let mesh = read_glb(&glb).map_err(|e| bad(glb.clone(), e.to_string()))?;
    let skin = mesh
        .parts
        .iter()
        .find(|p| p.name == fit.skin_part_name)
        .ok_or_else(|| bad(glb.clone(), format!("has no `{}` part", fit.skin_part_name)))?;
    if skin.vertex_count() != fit.neutral_skin.len() {
        return Err(bad(
            glb.clone(),
            format!(
                "has {} skin vertices but the fit has {}: not the same generic head",
                skin.vertex_count(),
                fit.neutral_skin.len()
            ),
        ));
    }
    let trc = dir.join("markers.trc");
    let true_markers = read_trc(&trc).map_err(|e| bad(trc.clone(), e.to_string()))?;
    let ron_path = dir.join("truth.ron");
    let text =
        std::fs::read_to_string(&ron_path).map_err(|e| bad(ron_path.clone(), e.to_string()))?;
    let truth: TruthFile =
        ron::from_str(&text).map_err(|e| bad(ron_path.clone(), e.to_string()))?;

    let al = fit.aligned;
    let column = |label: &str| true_markers.index(label);
    let true_at = |frame: usize, i: usize| -> Option<[f64; 3]> {
        let c = column(&al.labels[i])?;
        true_markers.frames.get(frame).map(|f| f[c])
    };
    // Our frame → the truth's, from the skull markers of the neutral.
    let neutral_frame = al.configurations[al.neutral].frame;
    let skull = al.indices(|g| {
        matches!(
            g,
            super::align::Group::Skull | super::align::Group::UpperTeeth
        )
    });
    let (ours, theirs): (Vec<[f64; 3]>, Vec<[f64; 3]>) = skull
        .iter()
        .filter_map(|&i| Some((al.neutral_markers()[i], true_at(neutral_frame, i)?)))
        .unzip();
    let to_truth = rigid(&ours, &theirs).map_err(|e| {
        bad(
            trc.clone(),
            format!("its skull markers do not match the session's: {e}"),
        )
    })?;
    let map = |p: &[[f64; 3]]| -> Vec<[f64; 3]> { p.iter().map(|&v| to_truth.apply(v)).collect() };

    let skin_markers = al.indices(|g| g.on_skin());
    // The scored region: skin within 10 mm of a bead (the session's `beads`, throat included;
    // not the lip-contour or skull markers).
    let beads =
        al.indices(|g| matches!(g, super::align::Group::Bead | super::align::Group::Throat));
    let f64s =
        |p: &[[f32; 3]]| -> Vec<[f64; 3]> { p.iter().map(|v| v.map(|c| c as f64)).collect() };
    let true_neutral = f64s(&skin.positions);
    let near_beads = |true_pts: &[[f64; 3]], verts: &[[f64; 3]]| -> Vec<usize> {
        // Vertices within 10 mm of a bead (a brute-force pass is cheap at this size).
        (0..verts.len())
            .filter(|&v| {
                true_pts
                    .iter()
                    .any(|m| DVec3::from(*m).distance(verts[v].into()) < 10.0)
            })
            .collect()
    };
    // Per measure: the fleshpoints' distances, the skin's, and the skin vertex farthest off.
    let measure = |ours: &[[f64; 3]],
                   truth_pos: &[[f64; 3]],
                   frame: usize|
     -> (Vec<f64>, Vec<f64>, Option<(usize, f64)>) {
        let our_surface = Surface::new(ours, fit.skin_indices);
        let true_surface = Surface::new(truth_pos, fit.skin_indices);
        let (Some(our_grid), Some(true_grid)) = (our_surface, true_surface) else {
            return (Vec::new(), Vec::new(), None);
        };
        let pts: Vec<[f64; 3]> = skin_markers
            .iter()
            .filter_map(|&i| true_at(frame, i))
            .collect();
        let flesh: Vec<f64> = pts
            .iter()
            .filter_map(|p| our_grid.project(*p).map(|h| h.distance))
            .collect();
        let bead_pts: Vec<[f64; 3]> = beads.iter().filter_map(|&i| true_at(frame, i)).collect();
        let near = near_beads(&bead_pts, ours);
        let skin_v: Vec<(usize, f64)> = near
            .iter()
            .filter_map(|&v| true_grid.project(ours[v]).map(|h| (v, h.distance)))
            .collect();
        let worst = skin_v.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1));
        (flesh, skin_v.into_iter().map(|(_, d)| d).collect(), worst)
    };
    // The skin's border vertices (the neck's cut, the rim deep in the mouth), every vertex at a
    // welded corner of an open edge.
    let border: Vec<bool> = {
        use crate::render::deform::{open_edges, welded};
        let triangles = fit.skin_indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]);
        let rim: std::collections::BTreeSet<usize> = open_edges(&skin.positions, triangles)
            .into_iter()
            .flat_map(|(a, b)| [a as usize, b as usize])
            .collect();
        welded(&skin.positions)
            .iter()
            .map(|w| rim.contains(w))
            .collect()
    };
    // Where a skin vertex lies, told by the feature point nearest it on the true skin.
    let worst_at =
        |configuration: Option<&str>, (vertex, error_mm): (usize, f64), truth_pos: &[[f64; 3]]| {
            let at = DVec3::from(truth_pos[vertex]);
            let (name, d) = fit
                .feature_points
                .iter()
                .map(|(n, &v)| (n.clone(), at.distance(DVec3::from(truth_pos[v as usize]))))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or_default();
            Worst {
                configuration: configuration.map(str::to_string),
                vertex,
                error_mm,
                at_mm: at.to_array(),
                nearest_feature_point: name,
                feature_point_distance_mm: d,
                on_border: border[vertex],
            }
        };
    let ours_neutral = map(fit.neutral_skin);
    let (nf, ns, neutral_worst) = measure(&ours_neutral, &true_neutral, neutral_frame);
    let neutral_skin_worst = neutral_worst.map(|w| worst_at(None, w, &true_neutral));
    let mut articulated_skin_worst: Option<Worst> = None;
    let fdp_error =
        |v: u32| DVec3::from(ours_neutral[v as usize]).distance(true_neutral[v as usize].into());
    let fdp: Vec<f64> = fit
        .paired_feature_points
        .iter()
        .map(|&v| fdp_error(v))
        .collect();
    let feature_point_errors_mm: BTreeMap<String, f64> = fit
        .feature_points
        .iter()
        .map(|(name, &v)| (name.clone(), fdp_error(v)))
        .collect();
    let all_fdp: Vec<f64> = feature_point_errors_mm.values().copied().collect();

    let mut af = Vec::new();
    let mut ask = Vec::new();
    let mut per = BTreeMap::new();
    for (c, conf) in al.configurations.iter().enumerate() {
        let Some(target) = skin.targets.iter().find(|t| t.name == conf.label) else {
            return Err(bad(
                glb.clone(),
                format!("has no morph target for configuration `{}`", conf.label),
            ));
        };
        let true_c: Vec<[f64; 3]> = true_neutral
            .iter()
            .zip(&target.deltas)
            .map(|(p, d)| [p[0] + d[0] as f64, p[1] + d[1] as f64, p[2] + d[2] as f64])
            .collect();
        let a = fit.params[c];
        let model: Vec<[f64; 3]> = (0..fit.skin_base.len())
            .map(|v| {
                let mut p = fit.skin_base[v];
                for (k, s) in fit.skin_slopes.iter().enumerate() {
                    for x in 0..3 {
                        p[x] += a[k] * s[v][x];
                    }
                }
                to_truth.apply(p)
            })
            .collect();
        let (f, s, worst) = measure(&model, &true_c, conf.frame);
        if let Some(w) = worst {
            if articulated_skin_worst
                .as_ref()
                .is_none_or(|a| w.1 > a.error_mm)
            {
                articulated_skin_worst = Some(worst_at(Some(&conf.label), w, &true_c));
            }
        }
        per.insert(conf.label.clone(), Stat::of(&s).mean_mm);
        af.extend(f);
        ask.extend(s);
    }
    let mut pairs = Vec::new();
    for (c, conf) in al.configurations.iter().enumerate() {
        let t = truth
            .configurations
            .iter()
            .find(|t| t.label == conf.label)
            .ok_or_else(|| {
                bad(
                    ron_path.clone(),
                    format!("has no configuration `{}`", conf.label),
                )
            })?;
        pairs.push((fit.params[c], t.params));
    }
    Ok(TruthScores {
        parameters: parameter_recovery(&pairs),
        truth: dir.display().to_string(),
        neutral_fleshpoints: Stat::of(&nf),
        neutral_skin: Stat::of(&ns),
        neutral_skin_worst,
        neutral_feature_points: Stat::of(&fdp),
        neutral_all_feature_points: Stat::of(&all_fdp),
        feature_point_errors_mm,
        articulated_fleshpoints: Stat::of(&af),
        articulated_skin: Stat::of(&ask),
        articulated_skin_worst,
        per_configuration_skin_mean_mm: per,
        true_variance_explained_markers: truth.variance_explained_markers,
        true_variance_explained_skin: truth.variance_explained_skin,
        fitted_variance_explained: fit.variance_explained,
        frame_rotation_deg: to_truth.angle_degrees(),
        frame_shift_mm: DVec3::from(to_truth.translation).length(),
        textures: texture_scores(fit.textures, dir, skin)?,
    })
}

/// Pearson's correlation of two series (NaN when either is constant).
fn correlation(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    sxy / (sxx * syy).sqrt()
}

/// How well the fitted parameters say the true ones, over the configurations `(fitted, true)`:
/// the least-squares affine map from the six fitted parameters to each true one (guided PCA may
/// mix parameters, e.g. turn lip opening against lip raising, and fixes its own units), its R²,
/// and the plain correlation of each fitted parameter with its true namesake.
pub fn parameter_recovery(pairs: &[(Params, Params)]) -> ParameterRecovery {
    const K: usize = N_PARAMS + 1;
    // Normal equations of [fitted, 1] → true, solved through the pseudo-inverse (a fitted
    // parameter that never moves leaves a null direction).
    let row = |f: &Params| -> [f64; K] {
        let mut r = [1.0; K];
        r[..N_PARAMS].copy_from_slice(f);
        r
    };
    let mut ata = vec![0.0; K * K];
    for (f, _) in pairs {
        let r = row(f);
        for i in 0..K {
            for j in 0..K {
                ata[i * K + j] += r[i] * r[j];
            }
        }
    }
    let (vals, vecs) = sym_eigen(K, ata);
    let top = vals.first().copied().unwrap_or(0.0).abs();
    let solve = |b: &[f64; K]| -> [f64; K] {
        let mut x = [0.0; K];
        for (l, v) in vals.iter().zip(&vecs) {
            if *l > 1e-12 * top {
                let c = (0..K).map(|i| v[i] * b[i]).sum::<f64>() / l;
                for i in 0..K {
                    x[i] += c * v[i];
                }
            }
        }
        x
    };
    let mut r2 = BTreeMap::new();
    let mut corr = BTreeMap::new();
    let mut map = Vec::new();
    for (k, name) in NAMES.iter().enumerate() {
        let mut atb = [0.0; K];
        for (f, t) in pairs {
            let r = row(f);
            for i in 0..K {
                atb[i] += r[i] * t[k];
            }
        }
        let beta = solve(&atb);
        let truth: Vec<f64> = pairs.iter().map(|(_, t)| t[k]).collect();
        let fitted: Vec<f64> = pairs.iter().map(|(f, _)| f[k]).collect();
        let mean = truth.iter().sum::<f64>() / truth.len().max(1) as f64;
        let (mut res, mut tot) = (0.0, 0.0);
        for ((f, _), t) in pairs.iter().zip(&truth) {
            let r = row(f);
            let pred: f64 = (0..K).map(|i| beta[i] * r[i]).sum();
            res += (t - pred).powi(2);
            tot += (t - mean).powi(2);
        }
        r2.insert(name.to_string(), 1.0 - res / tot);
        corr.insert(name.to_string(), correlation(&fitted, &truth));
        map.push(beta.to_vec());
    }
    ParameterRecovery {
        configurations: pairs.len(),
        r2,
        correlation: corr,
        map,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovery_sees_through_a_mixing_but_not_through_noise() {
        // Fitted = a rotation of lip opening against lip raise, other units, an offset.
        let mut pairs = Vec::new();
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _ in 0..50 {
            let t: Params = std::array::from_fn(|_| rnd());
            let mut f = t;
            f[3] = 0.8 * t[3] + 0.6 * t[4];
            f[4] = -0.6 * t[3] + 0.8 * t[4];
            f[0] = 2.5 * t[0] + 0.3;
            f[5] = rnd(); // a parameter the fit lost
            pairs.push((f, t));
        }
        let r = parameter_recovery(&pairs);
        for name in &NAMES[..5] {
            assert!(r.r2[*name] > 0.999, "{name}: {}", r.r2[*name]);
        }
        assert!(r.r2[NAMES[5]] < 0.3, "{}", r.r2[NAMES[5]]);
        assert!(r.correlation[NAMES[0]] > 0.999);
        assert!(
            r.correlation[NAMES[3]] < 0.9,
            "mixed: the plain correlation drops"
        );
        // Swapping two parameters keeps R² (the map is any linear map) but not the correlation.
        let swapped: Vec<(Params, Params)> = pairs
            .iter()
            .map(|(f, t)| {
                let mut g = *f;
                g.swap(0, 2);
                (g, *t)
            })
            .collect();
        let s = parameter_recovery(&swapped);
        assert!(s.r2[NAMES[0]] > 0.999);
        assert!(s.correlation[NAMES[0]].abs() < 0.5 && s.correlation[NAMES[2]].abs() < 0.5);
    }
}
