//! Speaker-specific versus speaker-independent articulation: a multilinear
//! analysis of several clones' linear models `P_s = M_s + A_s·a` on the common mesh.
//!
//! For each parameter k the S skin actions `A_sk` (3V numbers each, mm per unit of the speaker's
//! own parameter) are split three ways, nested so that the shares add up to 1:
//! - *common*: the speaker-independent action Ā_k = mean_s A_sk; its share is
//!   `S‖Ā_k‖² / Σ_s‖A_sk‖²` (the rest, `Σ_s‖A_sk − Ā_k‖²`, is what the speakers do differently);
//! - *gain-shared*: what the rank-1 model `A_sk ≈ g_sk·B_k` (the first singular vector of the
//!   S×3V matrix, PARAFAC/Tucker rank 1 per parameter) explains beyond the mean — one pattern,
//!   a speaker-specific amplitude. The rank-1 share `σ₁²/Σ σ²` is never below the common share,
//!   since the mean model is the rank-1 model with all gains equal;
//! - *specific*: the rest, `1 − rank-1 share`.
//!
//! Everything is computed from the inner products `⟨A_sk, A_tl⟩` over a set of vertices (the whole
//! skin, or the lower face around the mouth), so the three-way HOSVD of the speakers × parameters ×
//! coordinates tensor comes from the same (6S)×(6S) matrix.
//!
//! *Length.* About 735 lines besides the tests.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Once;

use glam::DVec3;

use plotters::prelude::*;
use plotters::style::FontStyle;
use serde::{Deserialize, Serialize};

use crate::linalg::sym_eigen;
pub use crate::model::mouth::{LOWER_FACE_RADIUS_MM, MOUTH_FDPS};
use crate::model::SpeakerClone;
use crate::params::{NAMES, N_PARAMS};

/// What can be wrong with the speakers to compare.
#[derive(Debug, thiserror::Error)]
pub enum SpeakersError {
    #[error("the analysis needs at least 2 speakers, got {0}")]
    TooFew(usize),
    #[error("{name} ({}): the skin has {found} vertices but {first} ({}) has {expected}: the clones are not on the same generic mesh", dir.display(), first_dir.display())]
    VertexCount {
        name: String,
        dir: PathBuf,
        found: usize,
        first: String,
        first_dir: PathBuf,
        expected: usize,
    },
    #[error("{name} ({}): the skin's triangles differ from those of {first}: the clones are not on the same generic mesh", dir.display())]
    Topology {
        name: String,
        dir: PathBuf,
        first: String,
    },
    #[error("{name} ({}): speaker.ron has no feature point {fdp}; the lower face is taken around FDPs 8.1–8.4", dir.display())]
    MissingFeaturePoint {
        name: String,
        dir: PathBuf,
        fdp: &'static str,
    },
    #[error("speaker {name}: action {what} has {found} vertices, expected {expected}")]
    Shape {
        name: String,
        what: String,
        found: usize,
        expected: usize,
    },
    #[error("no skin vertex lies within {radius_mm} mm of the mouth feature points 8.1–8.4")]
    EmptyRegion { radius_mm: f64 },
    #[error("cannot draw the figure {}: {message}", path.display())]
    Draw { path: PathBuf, message: String },
}

/// One speaker's linear skin model, in f64: the neutral shape and the six actions.
#[derive(Clone, Debug)]
pub struct SpeakerModel {
    pub name: String,
    pub dir: PathBuf,
    /// M_s, mm, bite-plane frame.
    pub neutral: Vec<[f64; 3]>,
    /// A_sk in parameter order: mm per unit of the parameter (one s.d. of this speaker).
    pub actions: Vec<Vec<[f64; 3]>>,
    /// MPEG-4 FDP name → skin vertex.
    pub feature_points: BTreeMap<String, u32>,
}

impl SpeakerModel {
    /// The skin model of a loaded clone (validation guarantees the six targets in order).
    pub fn from_clone(clone: &SpeakerClone) -> SpeakerModel {
        let skin = clone.skin();
        let to64 = |v: &[[f32; 3]]| -> Vec<[f64; 3]> {
            v.iter()
                .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
                .collect()
        };
        SpeakerModel {
            name: clone.file.name.clone(),
            dir: clone.dir.clone(),
            neutral: to64(&skin.positions),
            actions: skin.targets.iter().map(|t| to64(&t.deltas)).collect(),
            feature_points: clone.file.feature_points.clone(),
        }
    }
}

/// Checks that the clones are on the same mesh: same skin vertex count and triangles.
pub fn check_same_mesh(clones: &[SpeakerClone]) -> Result<(), SpeakersError> {
    if clones.len() < 2 {
        return Err(SpeakersError::TooFew(clones.len()));
    }
    let first = clones[0].skin();
    for c in &clones[1..] {
        let skin = c.skin();
        if skin.vertex_count() != first.vertex_count() {
            return Err(SpeakersError::VertexCount {
                name: c.file.name.clone(),
                dir: c.dir.clone(),
                found: skin.vertex_count(),
                first: clones[0].file.name.clone(),
                first_dir: clones[0].dir.clone(),
                expected: first.vertex_count(),
            });
        }
        if skin.indices != first.indices {
            return Err(SpeakersError::Topology {
                name: c.file.name.clone(),
                dir: c.dir.clone(),
                first: clones[0].file.name.clone(),
            });
        }
    }
    Ok(())
}

/// A set of skin vertices the analysis is restricted to.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Region {
    pub name: String,
    /// What the region is, in words.
    pub definition: String,
    pub vertex_count: usize,
    #[serde(skip)]
    pub vertices: Vec<usize>,
}

impl Region {
    /// Every vertex.
    pub fn whole(vertex_count: usize) -> Region {
        Region {
            name: "whole skin".into(),
            definition: format!("all {vertex_count} skin vertices"),
            vertex_count,
            vertices: (0..vertex_count).collect(),
        }
    }

    /// The skin vertices within `radius_mm` of the nearest of the mouth FDPs 8.1–8.4, distances
    /// measured on the speakers' mean neutral shape (the FDPs placed at the mean of the speakers'
    /// FDP vertices).
    pub fn lower_face(models: &[SpeakerModel], radius_mm: f64) -> Result<Region, SpeakersError> {
        if models.len() < 2 {
            return Err(SpeakersError::TooFew(models.len()));
        }
        let n = models[0].neutral.len();
        let mean = mean_shape(models, n);
        let mut fdps = Vec::new();
        for fdp in MOUTH_FDPS {
            let mut p = [0.0; 3];
            for m in models {
                let idx = m
                    .feature_points
                    .get(fdp)
                    .map(|&i| i as usize)
                    .filter(|&i| i < n)
                    .ok_or_else(|| SpeakersError::MissingFeaturePoint {
                        name: m.name.clone(),
                        dir: m.dir.clone(),
                        fdp,
                    })?;
                for (c, pc) in p.iter_mut().enumerate() {
                    *pc += m.neutral[idx][c] / models.len() as f64;
                }
            }
            fdps.push(p);
        }
        let vertices: Vec<usize> = (0..n)
            .filter(|&v| {
                fdps.iter()
                    .any(|f| DVec3::from(mean[v]).distance((*f).into()) <= radius_mm)
            })
            .collect();
        if vertices.is_empty() {
            return Err(SpeakersError::EmptyRegion { radius_mm });
        }
        Ok(Region {
            name: "lower face".into(),
            definition: format!(
                "the {} skin vertices within {radius_mm} mm of the nearest of the mouth feature points {} (FDP 8.1–8.4, lip mid-points and corners) on the speakers' mean neutral shape",
                vertices.len(),
                MOUTH_FDPS.join(", ")
            ),
            vertex_count: vertices.len(),
            vertices,
        })
    }
}

fn mean_shape(models: &[SpeakerModel], n: usize) -> Vec<[f64; 3]> {
    let mut mean = vec![[0.0; 3]; n];
    let w = 1.0 / models.len() as f64;
    for m in models {
        for (acc, p) in mean.iter_mut().zip(&m.neutral) {
            for c in 0..3 {
                acc[c] += w * p[c];
            }
        }
    }
    mean
}

fn dot(a: &[[f64; 3]], b: &[[f64; 3]], vertices: &[usize]) -> f64 {
    vertices
        .iter()
        .map(|&v| DVec3::from(a[v]).dot(b[v].into()))
        .sum()
}

/// How one parameter's actions split across the speakers, on one region.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ActionShares {
    /// Share of Σ_s‖A_sk‖² that the common action Ā_k explains (`S‖Ā_k‖²/Σ_s‖A_sk‖²`).
    pub common_share: f64,
    /// Share that the rank-1 model g_sk·B_k explains (σ₁²/Σσ²); ≥ `common_share`.
    pub rank1_share: f64,
    /// `rank1_share − common_share`: what a speaker-specific gain on the shared pattern adds.
    pub gain_share: f64,
    /// `1 − rank1_share`: the speaker-specific remainder.
    pub specific_share: f64,
    /// g_sk, one per speaker, scaled to a root mean square of 1 and signed so their sum is ≥ 0.
    pub gains: Vec<f64>,
    /// RMS over the region's vertices of the shared pattern B_k (mm per unit of the parameter);
    /// g_sk·B_k is speaker s's rank-1 action.
    pub pattern_rms_mm: f64,
    /// RMS over the region's vertices of each speaker's action ‖A_sk‖ (mm per unit).
    pub action_rms_mm: Vec<f64>,
    /// RMS over the region's vertices of the common action Ā_k (mm per unit).
    pub common_rms_mm: f64,
    /// `cosine[s][t]`: the cosine similarity of speakers s and t's actions.
    pub cosine: Vec<Vec<f64>>,
}

/// The split of one parameter from its S×S Gram matrix `g` (row-major) of the actions' inner
/// products over `vertex_count` vertices.
pub fn shares_from_gram(s: usize, g: &[f64], vertex_count: usize) -> ActionShares {
    let trace: f64 = (0..s).map(|i| g[i * s + i]).sum();
    let sum: f64 = g.iter().sum();
    let vc = vertex_count.max(1) as f64;
    let action_rms_mm: Vec<f64> = (0..s)
        .map(|i| (g[i * s + i].max(0.0) / vc).sqrt())
        .collect();
    let cosine = (0..s)
        .map(|i| {
            (0..s)
                .map(|j| {
                    let d = (g[i * s + i] * g[j * s + j]).sqrt();
                    if d > 0.0 {
                        g[i * s + j] / d
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    if trace <= 0.0 {
        // No speaker moves this region with this parameter: nothing to split.
        return ActionShares {
            common_share: 0.0,
            rank1_share: 0.0,
            gain_share: 0.0,
            specific_share: 0.0,
            gains: vec![0.0; s],
            pattern_rms_mm: 0.0,
            action_rms_mm,
            common_rms_mm: 0.0,
            cosine,
        };
    }
    // ‖Ā‖² = Σ_st G_st / S², so S‖Ā‖²/Σ‖A_s‖² = Σ G / (S·trace).
    let common_share = (sum / (s as f64 * trace)).clamp(0.0, 1.0);
    let (vals, vecs) = sym_eigen(s, g.to_vec());
    let l1 = vals[0].max(0.0);
    let rank1_share = (l1 / trace).clamp(common_share, 1.0);
    // X ≈ σ u vᵀ with u the Gram's first eigenvector; g = √S·u, B = σ v/√S so ‖B‖² = λ₁/S.
    let mut u = vecs[0].clone();
    if u.iter().sum::<f64>() < 0.0 {
        u.iter_mut().for_each(|x| *x = -*x);
    }
    let gains = u.iter().map(|x| x * (s as f64).sqrt()).collect();
    ActionShares {
        common_share,
        rank1_share,
        gain_share: rank1_share - common_share,
        specific_share: 1.0 - rank1_share,
        gains,
        pattern_rms_mm: (l1 / s as f64 / vc).sqrt(),
        action_rms_mm,
        common_rms_mm: (sum.max(0.0) / (s * s) as f64 / vc).sqrt(),
        cosine,
    }
}

/// The split of one parameter's actions (one slice per speaker) over `vertices`.
pub fn action_shares(actions: &[&[[f64; 3]]], vertices: &[usize]) -> ActionShares {
    let s = actions.len();
    let mut g = vec![0.0; s * s];
    for i in 0..s {
        for j in i..s {
            let d = dot(actions[i], actions[j], vertices);
            g[i * s + j] = d;
            g[j * s + i] = d;
        }
    }
    shares_from_gram(s, &g, vertices.len())
}

/// Each speaker's neutral shape against the mean one, on a region.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct NeutralDeviation {
    /// RMS over the region's vertices of ‖M_s,v − M̄_v‖, mm, one per speaker.
    pub rms_mm: Vec<f64>,
    /// Largest ‖M_s,v − M̄_v‖ over the region, mm, one per speaker.
    pub max_mm: Vec<f64>,
    /// RMS over the region's vertices of ‖M̄_v‖'s spread: √(mean_s rms_mm²), mm.
    pub spread_rms_mm: f64,
}

/// The neutral shapes' deviations from their mean over `vertices`.
pub fn neutral_deviation(neutrals: &[&[[f64; 3]]], vertices: &[usize]) -> NeutralDeviation {
    let s = neutrals.len();
    let mut rms = vec![0.0; s];
    let mut max = vec![0.0f64; s];
    for &v in vertices {
        let mut m = [0.0; 3];
        for n in neutrals {
            for c in 0..3 {
                m[c] += n[v][c] / s as f64;
            }
        }
        for (i, n) in neutrals.iter().enumerate() {
            let d = DVec3::from(n[v]).distance(m.into());
            rms[i] += d * d;
            max[i] = max[i].max(d);
        }
    }
    let vc = vertices.len().max(1) as f64;
    let rms_mm: Vec<f64> = rms.iter().map(|x| (x / vc).sqrt()).collect();
    let spread_rms_mm = (rms_mm.iter().map(|x| x * x).sum::<f64>() / s.max(1) as f64).sqrt();
    NeutralDeviation {
        rms_mm,
        max_mm: max,
        spread_rms_mm,
    }
}

/// The higher-order SVD of the speakers × parameters × coordinates tensor of actions: for each
/// mode, the shares of the total Σ_sk‖A_sk‖² that its singular vectors explain (descending).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ThreeWay {
    /// Mode 1 (speakers): the first share is what one gain per speaker, common to all six
    /// parameters, explains (A_sk ≈ g_s·C_k).
    pub speaker_mode_shares: Vec<f64>,
    /// The first speaker-mode singular vector, scaled to an RMS of 1 and signed to a sum ≥ 0.
    pub speaker_gains: Vec<f64>,
    /// Mode 2 (parameters): how many independent action patterns the six parameters span.
    pub parameter_mode_shares: Vec<f64>,
    /// Mode 3 (coordinates): rank at most 6S.
    pub coordinate_mode_shares: Vec<f64>,
    /// Σ_k S‖Ā_k‖² / total: the speaker-independent model (one action per parameter).
    pub common_share: f64,
    /// Σ_k σ₁(k)² / total: one pattern per parameter with speaker-specific gains.
    pub rank1_share: f64,
}

/// The HOSVD shares from the (S·K)×(S·K) Gram `h` of all actions, index `s*K + k`.
pub fn three_way(s: usize, k: usize, h: &[f64]) -> ThreeWay {
    let n = s * k;
    let total: f64 = (0..n).map(|i| h[i * n + i]).sum::<f64>().max(1e-300);
    let at = |s1: usize, k1: usize, s2: usize, k2: usize| h[(s1 * k + k1) * n + s2 * k + k2];
    let mut g1 = vec![0.0; s * s];
    for a in 0..s {
        for b in 0..s {
            g1[a * s + b] = (0..k).map(|kk| at(a, kk, b, kk)).sum();
        }
    }
    let mut g2 = vec![0.0; k * k];
    for a in 0..k {
        for b in 0..k {
            g2[a * k + b] = (0..s).map(|ss| at(ss, a, ss, b)).sum();
        }
    }
    let shares = |vals: Vec<f64>| -> Vec<f64> { vals.iter().map(|v| v.max(0.0) / total).collect() };
    let (v1, e1) = sym_eigen(s, g1);
    let (v2, _) = sym_eigen(k, g2);
    let (v3, _) = sym_eigen(n, h.to_vec());
    let mut u = e1[0].clone();
    if u.iter().sum::<f64>() < 0.0 {
        u.iter_mut().for_each(|x| *x = -*x);
    }
    let speaker_gains = u.iter().map(|x| x * (s as f64).sqrt()).collect();
    let mut common = 0.0;
    let mut rank1 = 0.0;
    for kk in 0..k {
        let mut g = vec![0.0; s * s];
        for a in 0..s {
            for b in 0..s {
                g[a * s + b] = at(a, kk, b, kk);
            }
        }
        common += g.iter().sum::<f64>() / s as f64;
        rank1 += sym_eigen(s, g).0[0].max(0.0);
    }
    ThreeWay {
        speaker_mode_shares: shares(v1),
        speaker_gains,
        parameter_mode_shares: shares(v2),
        coordinate_mode_shares: shares(v3),
        common_share: common / total,
        rank1_share: rank1 / total,
    }
}

/// The analysis on one region.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct RegionAnalysis {
    pub region: Region,
    /// Per parameter, in parameter order.
    pub parameters: Vec<ParameterShares>,
    pub neutral: NeutralDeviation,
    pub three_way: ThreeWay,
}

/// One parameter's shares, with its name.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ParameterShares {
    pub parameter: String,
    #[serde(flatten)]
    pub shares: ActionShares,
}

/// The report of `talkinghead speakers`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SpeakersReport {
    /// Speaker names, in the order of every per-speaker list.
    pub speakers: Vec<String>,
    pub dirs: Vec<PathBuf>,
    /// What the shares mean.
    pub method: String,
    /// Radius of the lower-face region around the mouth FDPs, mm.
    pub lower_face_radius_mm: f64,
    pub whole: RegionAnalysis,
    pub lower_face: RegionAnalysis,
}

/// The analysis of `models` on `region`.
pub fn analyse_region(
    models: &[SpeakerModel],
    region: Region,
) -> Result<RegionAnalysis, SpeakersError> {
    let s = models.len();
    if s < 2 {
        return Err(SpeakersError::TooFew(s));
    }
    let nv = models[0].neutral.len();
    for m in models {
        let bad = |what: String, found: usize| SpeakersError::Shape {
            name: m.name.clone(),
            what,
            found,
            expected: nv,
        };
        if m.neutral.len() != nv {
            return Err(bad("neutral".into(), m.neutral.len()));
        }
        if m.actions.len() != N_PARAMS {
            return Err(SpeakersError::Shape {
                name: m.name.clone(),
                what: "count (parameters)".into(),
                found: m.actions.len(),
                expected: N_PARAMS,
            });
        }
        for (k, a) in m.actions.iter().enumerate() {
            if a.len() != nv {
                return Err(bad(NAMES[k].into(), a.len()));
            }
        }
    }
    if let Some(&v) = region.vertices.iter().find(|&&v| v >= nv) {
        return Err(SpeakersError::Shape {
            name: region.name.clone(),
            what: format!("region vertex {v}"),
            found: v,
            expected: nv,
        });
    }
    let k = N_PARAMS;
    let n = s * k;
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in i..n {
            let d = dot(
                &models[i / k].actions[i % k],
                &models[j / k].actions[j % k],
                &region.vertices,
            );
            h[i * n + j] = d;
            h[j * n + i] = d;
        }
    }
    let parameters = (0..k)
        .map(|kk| {
            let mut g = vec![0.0; s * s];
            for a in 0..s {
                for b in 0..s {
                    g[a * s + b] = h[(a * k + kk) * n + b * k + kk];
                }
            }
            ParameterShares {
                parameter: NAMES[kk].into(),
                shares: shares_from_gram(s, &g, region.vertices.len()),
            }
        })
        .collect();
    let neutrals: Vec<&[[f64; 3]]> = models.iter().map(|m| m.neutral.as_slice()).collect();
    Ok(RegionAnalysis {
        neutral: neutral_deviation(&neutrals, &region.vertices),
        three_way: three_way(s, k, &h),
        parameters,
        region,
    })
}

/// The whole analysis: on every skin vertex and on the lower face within `radius_mm` of the
/// mouth FDPs.
pub fn analyse(models: &[SpeakerModel], radius_mm: f64) -> Result<SpeakersReport, SpeakersError> {
    if models.len() < 2 {
        return Err(SpeakersError::TooFew(models.len()));
    }
    let whole = analyse_region(models, Region::whole(models[0].neutral.len()))?;
    let lower_face = analyse_region(models, Region::lower_face(models, radius_mm)?)?;
    Ok(SpeakersReport {
        speakers: models.iter().map(|m| m.name.clone()).collect(),
        dirs: models.iter().map(|m| m.dir.clone()).collect(),
        method: "For each parameter k, the skin actions A_sk (mm per unit of speaker s's own parameter) of the S speakers: common_share = S·|mean_s A_sk|^2 / sum_s |A_sk|^2 (speaker-independent action); rank1_share = sigma_1^2 / sum sigma^2 of the S x 3V matrix (one pattern B_k, speaker-specific gains g_sk); gain_share = rank1_share - common_share; specific_share = 1 - rank1_share. Gains have an RMS of 1 over the speakers. three_way: HOSVD of the speakers x parameters x coordinates tensor, shares of the total per mode.".into(),
        lower_face_radius_mm: radius_mm,
        whole,
        lower_face,
    })
}

/// One line per parameter: shares on the whole skin and on the lower face, and the gains.
pub fn summary_lines(report: &SpeakersReport) -> Vec<String> {
    let mut lines = vec![format!(
        "{:<15} {:>27}   {:>27}   gains ({})",
        "",
        "whole skin: common/gain/spec",
        "lower face: common/gain/spec",
        report.speakers.join(", ")
    )];
    for (w, l) in report
        .whole
        .parameters
        .iter()
        .zip(&report.lower_face.parameters)
    {
        let pct = |s: &ActionShares| {
            format!(
                "{:>7.1}% {:>7.1}% {:>7.1}%",
                100.0 * s.common_share,
                100.0 * s.gain_share,
                100.0 * s.specific_share
            )
        };
        let gains: Vec<String> = l.shares.gains.iter().map(|g| format!("{g:.2}")).collect();
        lines.push(format!(
            "{:<15} {}   {}   {}",
            w.parameter,
            pct(&w.shares),
            pct(&l.shares),
            gains.join(" ")
        ));
    }
    for r in [&report.whole, &report.lower_face] {
        let dev: Vec<String> = report
            .speakers
            .iter()
            .zip(&r.neutral.rms_mm)
            .map(|(n, d)| format!("{n} {d:.2}"))
            .collect();
        lines.push(format!(
            "neutral shapes, {}: RMS deviation from the mean (mm): {}",
            r.region.name,
            dev.join(", ")
        ));
    }
    lines
}

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Embedded in the program; a parse failure shows as a drawing error below.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

const SHARE_COLOURS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 160, 60),
    RGBColor(170, 170, 170),
];
const SHARE_NAMES: [&str; 3] = [
    "common action (speaker-independent)",
    "shared pattern, speaker-specific gain",
    "speaker-specific",
];

/// Draws the stacked shares per parameter, whole skin and lower face side by side, to a PNG.
pub fn plot_shares(report: &SpeakersReport, path: &Path) -> Result<(), SpeakersError> {
    register_font();
    let err = |e: &dyn std::fmt::Display| SpeakersError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let root = BitMapBackend::new(path, (1400, 620)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let title = format!(
        "Shares of each parameter's action across speakers ({})",
        report.speakers.join(", ")
    );
    let (top, rest) = root.split_vertically(46);
    top.draw(&Text::new(
        title,
        (20, 12),
        ("sans-serif", 24).into_font().color(&BLACK),
    ))
    .map_err(|e| err(&e))?;
    let (body, legend) = rest.split_vertically(520);
    let panels = body.split_evenly((1, 2));
    for (panel, analysis) in panels.iter().zip([&report.whole, &report.lower_face]) {
        let caption = if analysis.region.name == "whole skin" {
            format!("whole skin ({} vertices)", analysis.region.vertex_count)
        } else {
            format!(
                "lower face: {} vertices within {} mm of FDP 8.1–8.4",
                analysis.region.vertex_count, report.lower_face_radius_mm
            )
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, ("sans-serif", 20))
            .margin(14)
            .x_label_area_size(60)
            .y_label_area_size(56)
            .build_cartesian_2d((0..N_PARAMS as i32 - 1).into_segmented(), 0.0..100.0)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .y_desc("share of Σ_s ‖A_sk‖² (%)")
            .x_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => NAMES
                    .get(*i as usize)
                    .map_or(String::new(), |n| n.replace('_', " ")),
                SegmentValue::Last => String::new(),
            })
            .y_labels(11)
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style(("sans-serif", 15))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(|e| err(&e))?;
        for (k, p) in analysis.parameters.iter().enumerate() {
            let parts = [
                p.shares.common_share,
                p.shares.gain_share,
                p.shares.specific_share,
            ];
            let mut y0 = 0.0;
            for (i, part) in parts.iter().enumerate() {
                let y1 = y0 + 100.0 * part;
                let x0 = SegmentValue::Exact(k as i32);
                let x1 = SegmentValue::Exact(k as i32 + 1);
                let mut rect = Rectangle::new([(x0, y0), (x1, y1)], SHARE_COLOURS[i].filled());
                rect.set_margin(0, 0, 12, 12);
                chart
                    .draw_series(std::iter::once(rect))
                    .map_err(|e| err(&e))?;
                if 100.0 * part >= 6.0 {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            format!("{:.0}%", 100.0 * part),
                            (SegmentValue::CenterOf(k as i32), 0.5 * (y0 + y1)),
                            ("sans-serif", 15).into_font().color(&BLACK).pos(
                                plotters::style::text_anchor::Pos::new(
                                    plotters::style::text_anchor::HPos::Center,
                                    plotters::style::text_anchor::VPos::Center,
                                ),
                            ),
                        )))
                        .map_err(|e| err(&e))?;
                }
                y0 = y1;
            }
        }
    }
    let mut x = 80;
    for (colour, name) in SHARE_COLOURS.iter().zip(SHARE_NAMES) {
        legend
            .draw(&Rectangle::new([(x, 14), (x + 22, 34)], colour.filled()))
            .map_err(|e| err(&e))?;
        legend
            .draw(&Text::new(
                name,
                (x + 30, 15),
                ("sans-serif", 17).into_font().color(&BLACK),
            ))
            .map_err(|e| err(&e))?;
        x += 420;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn approx(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-9, "{a} != {b}");
    }

    #[test]
    fn scaled_copies_are_rank_one_but_not_common() {
        let base: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 1.0, -0.5 * i as f64]).collect();
        let scaled = |g: f64| -> Vec<[f64; 3]> {
            base.iter()
                .map(|p| [g * p[0], g * p[1], g * p[2]])
                .collect()
        };
        let (a, b) = (scaled(1.0), scaled(3.0));
        let all: Vec<usize> = (0..10).collect();
        let s = action_shares(&[&a, &b], &all);
        approx(s.rank1_share, 1.0);
        approx(s.specific_share, 0.0);
        // S‖Ā‖²/Σ‖A‖² = 2·4/(1+9) = 0.8 in units of ‖base‖².
        approx(s.common_share, 0.8);
        approx(s.gain_share, 0.2);
        // Gains 1:3 with RMS 1: √2·(1, 3)/√10.
        approx(s.gains[0], (2.0f64 / 10.0).sqrt());
        approx(s.gains[1], 3.0 * (2.0f64 / 10.0).sqrt());
        approx(s.cosine[0][1], 1.0);
    }

    #[test]
    fn orthogonal_actions_split_by_hand() {
        // ‖A_1‖² = 9, ‖A_2‖² = 16, orthogonal: mean share (9+16)/2/25 = 0.5, rank-1 16/25.
        let a = vec![[3.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
        let b = vec![[0.0, 0.0, 0.0], [0.0, 4.0, 0.0]];
        let s = action_shares(&[&a, &b], &[0, 1]);
        approx(s.common_share, 0.5);
        approx(s.rank1_share, 0.64);
        approx(s.specific_share, 0.36);
        approx(s.cosine[0][1], 0.0);
        approx(s.action_rms_mm[0], (9.0f64 / 2.0).sqrt());
        approx(s.gains[0], 0.0);
        approx(s.gains[1], 2f64.sqrt());
        // On vertex 0 only, speaker 2 does not move: all of it is speaker 1's.
        let s0 = action_shares(&[&a, &b], &[0]);
        approx(s0.rank1_share, 1.0);
        approx(s0.common_share, 0.5);
    }

    #[test]
    fn neutral_deviation_by_hand() {
        let a = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let b = vec![[2.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let d = neutral_deviation(&[&a, &b], &[0, 1]);
        // Vertex 0 is 1 mm from the mean for both, vertex 1 is 0: RMS √(1/2).
        approx(d.rms_mm[0], 0.5f64.sqrt());
        approx(d.max_mm[1], 1.0);
    }

    fn model(name: &str, scale: [f64; N_PARAMS], twist: f64) -> SpeakerModel {
        let n = 8;
        let neutral = (0..n).map(|i| [i as f64 * 10.0, 0.0, 0.0]).collect();
        let actions = (0..N_PARAMS)
            .map(|k| {
                (0..n)
                    .map(|i| {
                        let on = if i % N_PARAMS == k { 1.0 } else { 0.0 };
                        let side = if (i + 1) % N_PARAMS == k { twist } else { 0.0 };
                        [scale[k] * on, side, 0.0]
                    })
                    .collect()
            })
            .collect();
        SpeakerModel {
            name: name.into(),
            dir: PathBuf::from(name),
            neutral,
            actions,
            feature_points: MOUTH_FDPS.iter().map(|f| (f.to_string(), 0u32)).collect(),
        }
    }

    #[test]
    fn three_way_of_one_gain_per_speaker() {
        // Speaker 2 is speaker 1 scaled by 2 in every parameter: one speaker factor explains all.
        let m1 = model("a", [1.0; N_PARAMS], 0.0);
        let m2 = model("b", [2.0; N_PARAMS], 0.0);
        let r = analyse_region(&[m1, m2], Region::whole(8)).unwrap();
        approx(r.three_way.speaker_mode_shares[0], 1.0);
        approx(r.three_way.rank1_share, 1.0);
        approx(r.three_way.common_share, 2.0 * 2.25 / 5.0);
        approx(r.three_way.parameter_mode_shares.iter().sum::<f64>(), 1.0);
        for p in &r.parameters {
            approx(p.shares.rank1_share, 1.0);
            approx(p.shares.common_share, 0.9);
        }
        // A speaker-specific twist (an orthogonal component) lowers the rank-1 share.
        let m3 = model("c", [1.0; N_PARAMS], 1.0);
        let m4 = model("d", [1.0; N_PARAMS], -1.0);
        let r = analyse_region(&[m3, m4], Region::whole(8)).unwrap();
        // jaw_open (k=0): speaker c moves vertices 0 and 6 by 1 in x and vertex 5 by 1 in y (the
        // twist); d the same with −1 in y. ‖A‖² = 3 each, ⟨A_c, A_d⟩ = 2 − 1 = 1: common share
        // (3+3+1+1)/(2·6) = 2/3, rank-1 λ₁/trace = 4/6 = 2/3 too (equal gains).
        let p = &r.parameters[0].shares;
        approx(p.common_share, 2.0 / 3.0);
        approx(p.rank1_share, 2.0 / 3.0);
        approx(p.cosine[0][1], 1.0 / 3.0);
    }

    #[test]
    fn too_few_and_bad_shapes_are_errors() {
        let m1 = model("a", [1.0; N_PARAMS], 0.0);
        assert!(matches!(
            analyse(std::slice::from_ref(&m1), 45.0),
            Err(SpeakersError::TooFew(1))
        ));
        let mut m2 = model("b", [1.0; N_PARAMS], 0.0);
        m2.actions[3].pop();
        let e = analyse(&[m1.clone(), m2], 45.0).unwrap_err();
        assert!(e.to_string().contains("lip_opening"), "{e}");
        let mut m3 = model("c", [1.0; N_PARAMS], 0.0);
        m3.feature_points.remove("8.2");
        let e = analyse(&[m1, m3], 45.0).unwrap_err();
        assert!(e.to_string().contains("8.2"), "{e}");
    }
}
