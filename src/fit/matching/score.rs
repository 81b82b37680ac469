//! Building a [`MatchInput`](super::MatchInput) from a session's neutral markers, and scoring a
//! match against a known true surface (a synthetic session's truth).

use std::collections::BTreeMap;

use super::project::Surface;
use super::{Fleshpoint, MatchError, Pair};
use crate::model::generic::GenericHead;
use crate::session::session::Session;

/// Fleshpoints, pairs, and each fleshpoint's label.
pub type SessionPoints = (Vec<Fleshpoint>, Vec<Pair>, Vec<String>);

/// The fleshpoints of one frame of a session (`labels[m]` at `frame[m]`, bite-plane frame) and
/// the feature-point pairs: the upper-teeth markers of the bite plane lie on `upper_teeth`, the
/// `teeth` markers on `lower_teeth`, every other marker (skull, lips, beads) on the skin; each
/// FDP of `session.feature_points` that the generic head also names gives a pair with its skin
/// vertex. Markers that are NaN in this frame are left out (and so are their pairs). Returns
/// also each fleshpoint's label.
pub fn session_fleshpoints(
    generic: &GenericHead,
    session: &Session,
    labels: &[String],
    frame: &[[f64; 3]],
) -> Result<SessionPoints, MatchError> {
    let part = |name: &str| {
        generic
            .mesh
            .parts
            .iter()
            .position(|p| p.name == name)
            .ok_or_else(|| MatchError::Missing(format!("the generic head has no `{name}` part")))
    };
    let (skin, upper, lower) = (part("skin")?, part("upper_teeth")?, part("lower_teeth")?);
    let bite = [
        &session.bite_plane.incisor,
        &session.bite_plane.left_molar,
        &session.bite_plane.right_molar,
    ];
    let mut fleshpoints = Vec::new();
    let mut names = Vec::new();
    let mut by_label = BTreeMap::new();
    let groups = session
        .skull
        .iter()
        .chain(&session.teeth)
        .chain(&session.lips)
        .chain(&session.beads);
    for label in groups {
        if by_label.contains_key(label.as_str()) {
            continue;
        }
        let m = labels.iter().position(|l| l == label).ok_or_else(|| {
            MatchError::Missing(format!("marker `{label}` is not in the marker data"))
        })?;
        let p = *frame.get(m).ok_or_else(|| {
            MatchError::Missing(format!("marker `{label}` has no position in the frame"))
        })?;
        if p.iter().any(|x| !x.is_finite()) {
            continue;
        }
        let on = if bite.contains(&label) {
            upper
        } else if session.teeth.contains(label) {
            lower
        } else {
            skin
        };
        by_label.insert(label.as_str(), fleshpoints.len());
        fleshpoints.push(Fleshpoint {
            position: p,
            part: on,
        });
        names.push(label.clone());
    }
    let mut pairs = Vec::new();
    for (fdp, label) in &session.feature_points {
        let (Some(&v), Some(&f)) = (
            generic.file.feature_points.get(fdp),
            by_label.get(label.as_str()),
        ) else {
            continue;
        };
        pairs.push(Pair {
            fleshpoint: f,
            part: skin,
            vertex: v,
        });
    }
    Ok((fleshpoints, pairs, names))
}

/// Errors of a matched surface against the true one (mm).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Score {
    /// Matched skin vertices within `near_mm` of a true skin marker: distance to the true skin.
    pub skin_mean_mm: f64,
    pub skin_max_mm: f64,
    pub skin_vertices: usize,
    /// The skin vertex with the largest error.
    pub skin_worst_vertex: u32,
    /// True markers: distance to the matched surface of their part.
    pub markers_mean_mm: f64,
    pub markers_max_mm: f64,
    /// Matched feature-point vertices to the true ones (same topology).
    pub feature_mean_mm: f64,
    pub feature_max_mm: f64,
}

fn stats(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    (
        v.iter().sum::<f64>() / v.len() as f64,
        v.iter().copied().fold(0.0, f64::max),
    )
}

fn d2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum()
}

/// Scores `matched` (positions per part) against `truth` (same topology, `indices` per part):
/// `markers` are the true marker positions with their part, `skin` the skin's part index,
/// `near` the points whose `near_mm` neighbourhood on the skin is scored, `features` the
/// (part, vertex) of the feature points.
#[allow(clippy::too_many_arguments)]
pub fn score(
    matched: &[Vec<[f64; 3]>],
    truth: &[Vec<[f64; 3]>],
    indices: &[&[u32]],
    markers: &[Fleshpoint],
    skin: usize,
    near: &[[f64; 3]],
    features: &[(usize, u32)],
    near_mm: f64,
) -> Score {
    let surf = |pos: &[Vec<[f64; 3]>], p: usize| Surface::new(&pos[p], indices[p]);
    let true_skin = surf(truth, skin);
    let near2 = near_mm * near_mm;
    let mut skin_d = Vec::new();
    let mut skin_worst_vertex = 0;
    if let Some(ts) = &true_skin {
        for (i, v) in matched[skin].iter().enumerate() {
            if near.iter().any(|m| d2(*m, *v) <= near2) {
                if let Some(h) = ts.project(*v) {
                    if skin_d.iter().all(|&e| e < h.distance) {
                        skin_worst_vertex = i as u32;
                    }
                    skin_d.push(h.distance);
                }
            }
        }
    }
    let mut marker_d = Vec::new();
    let mut surfaces: BTreeMap<usize, Option<Surface>> = BTreeMap::new();
    for m in markers {
        let s = surfaces
            .entry(m.part)
            .or_insert_with(|| surf(matched, m.part));
        if let Some(h) = s.as_ref().and_then(|s| s.project(m.position)) {
            marker_d.push(h.distance);
        }
    }
    let feature_d: Vec<f64> = features
        .iter()
        .map(|&(p, v)| d2(matched[p][v as usize], truth[p][v as usize]).sqrt())
        .collect();
    let (skin_mean_mm, skin_max_mm) = stats(&skin_d);
    let (markers_mean_mm, markers_max_mm) = stats(&marker_d);
    let (feature_mean_mm, feature_max_mm) = stats(&feature_d);
    Score {
        skin_mean_mm,
        skin_max_mm,
        skin_vertices: skin_d.len(),
        skin_worst_vertex,
        markers_mean_mm,
        markers_max_mm,
        feature_mean_mm,
        feature_max_mm,
    }
}
