//! Step 1 of the fit: the session's markers, checked, with head motion removed and expressed in
//! the bite-plane frame.
//!
//! The bite-plane frame comes from the neutral configuration's three upper-teeth markers, built
//! as docs/ARCHITECTURE.md defines it (x from the right to the left molar, z from their midpoint towards the
//! incisor made orthogonal to x, y = z × x, origin at the incisor). Each configuration's skull
//! markers (which include the upper teeth) are then fitted rigidly onto the neutral's by least
//! squares (Kabsch, `rigid::rigid`), and that motion is undone on all its markers.
//!
//! Gaps: a marker that is not seen (NaN) in some configuration's frame is left out of the whole
//! fit, with a warning that names it and the configurations where it is missing; a bite-plane
//! marker with a gap is an error, as is a skull left with fewer than three markers.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use glam::DVec3;

use crate::linalg::rigid::{rigid, Similarity};
use crate::session::{MarkerData, Session};

/// What a marker is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// Rigid with the skull, on the skin (forehead, temples, head band).
    Skull,
    /// On the upper teeth (the bite-plane markers and any other skull marker on them).
    UpperTeeth,
    /// On the lower teeth.
    LowerTeeth,
    /// On the lip contours.
    Lip,
    /// A skin bead.
    Bead,
    /// A skin bead on the front of the neck.
    Throat,
}

impl Group {
    /// Markers whose surface is the skin.
    pub fn on_skin(self) -> bool {
        matches!(
            self,
            Group::Skull | Group::Lip | Group::Bead | Group::Throat
        )
    }
}

/// One configuration, aligned.
#[derive(Clone, Debug)]
pub struct AlignedConfiguration {
    pub label: String,
    pub frame: usize,
    /// The photo or shape-free texture, resolved against the session directory.
    pub texture: Option<PathBuf>,
    /// Kept markers, bite-plane frame, head motion removed (order of [`Aligned::labels`]).
    pub markers: Vec<[f64; 3]>,
    /// The head motion that was removed (recorded frame → neutral's skull).
    pub head: Similarity,
    /// RMS of the skull markers after the rigid fit, mm (how rigid the skull markers were).
    pub skull_rms_mm: f64,
}

/// The session after step 1.
#[derive(Clone, Debug)]
pub struct Aligned {
    pub labels: Vec<String>,
    pub groups: Vec<Group>,
    pub configurations: Vec<AlignedConfiguration>,
    /// Index of the neutral configuration.
    pub neutral: usize,
    /// (FDP name, marker index).
    pub feature_points: Vec<(String, usize)>,
    /// Markers left out, with why.
    pub dropped: Vec<(String, String)>,
    /// The recording's coordinates (the lab's) to the bite-plane frame, from the neutral's
    /// upper-teeth markers.
    pub bite_plane: Similarity,
}

impl Aligned {
    pub fn indices(&self, keep: impl Fn(Group) -> bool) -> Vec<usize> {
        (0..self.labels.len())
            .filter(|&i| keep(self.groups[i]))
            .collect()
    }

    pub fn neutral_markers(&self) -> &[[f64; 3]] {
        &self.configurations[self.neutral].markers
    }

    /// Configuration `c`'s bite-plane frame to the lab's coordinates where its frame was
    /// recorded: where the head stood, as a camera calibrated in the lab saw it.
    pub fn to_lab(&self, c: usize) -> Similarity {
        self.configurations[c]
            .head
            .inverse()
            .then(&self.bite_plane.inverse())
    }
}

/// Why a session cannot be aligned. Each names the session file.
#[derive(Debug, thiserror::Error)]
pub enum AlignError {
    #[error("{path}: {what}")]
    Bad { path: PathBuf, what: String },
}

/// The bite-plane frame of three upper-teeth points: the transformation from the recording's
/// coordinates into the frame.
pub fn bite_plane(incisor: [f64; 3], left: [f64; 3], right: [f64; 3]) -> Option<Similarity> {
    let unit = |a: DVec3| {
        let l = a.length();
        (l > 1e-9).then(|| a / l)
    };
    let (incisor, left, right) = (DVec3::from(incisor), DVec3::from(left), DVec3::from(right));
    let x = unit(left - right)?;
    let z0 = incisor - (left + right) / 2.0;
    let z = unit(z0 - z0.dot(x) * x)?;
    let y = z.cross(x);
    let t = [x, y, z].map(|axis| -axis.dot(incisor));
    let rotation = [x, y, z].map(|v| v.to_array());
    Some(Similarity {
        rotation,
        translation: t,
        scale: 1.0,
    })
}

/// A skull marker further than this (mm) from the others after a configuration's rigid fit is
/// not rigid with the skull.
pub const SKULL_OUTLIER_MM: f64 = 3.0;

/// A face or lower-teeth marker further than this (mm) from its rest, head motion removed, has
/// left its bead: speech opens the jaw by 25 mm at the chin at most.
pub const MAX_EXCURSION_MM: f64 = 45.0;

/// The session.ron field of the first group the fit needs that has no marker in `groups`.
fn lacking_group(groups: &[Group]) -> Option<&'static str> {
    [(Group::LowerTeeth, "teeth"), (Group::Lip, "lips")]
        .into_iter()
        .find(|(g, _)| !groups.contains(g))
        .map(|(_, name)| name)
}

/// Records that marker `label` is left out of the fit, and why, with a warning.
fn leave_out(session: &Path, label: &str, why: String, dropped: &mut Vec<(String, String)>) {
    log::warn!(
        "{}: marker `{label}` is left out of the fit ({why})",
        session.display()
    );
    dropped.push((label.to_string(), why));
}

/// Step 1: checks the session's markers, drops those with gaps, builds the bite-plane frame from
/// the neutral and removes each configuration's head motion.
pub fn align(
    session: &Session,
    data: &MarkerData,
    session_path: &Path,
) -> Result<Aligned, AlignError> {
    let bad = |what: String| AlignError::Bad {
        path: session_path.to_path_buf(),
        what,
    };
    let dir = session_path.parent().unwrap_or(Path::new("."));
    let throat: BTreeSet<&str> = session.throat.iter().map(String::as_str).collect();
    let bp = &session.bite_plane;
    let upper: BTreeSet<&str> = [&bp.incisor, &bp.left_molar, &bp.right_molar]
        .into_iter()
        .map(String::as_str)
        .collect();
    let mut labels = Vec::new();
    let mut groups = Vec::new();
    for (list, g) in [
        (&session.skull, Group::Skull),
        (&session.teeth, Group::LowerTeeth),
        (&session.lips, Group::Lip),
        (&session.beads, Group::Bead),
    ] {
        for m in list {
            let g = match g {
                Group::Skull if upper.contains(m.as_str()) => Group::UpperTeeth,
                Group::Bead if throat.contains(m.as_str()) => Group::Throat,
                g => g,
            };
            labels.push(m.clone());
            groups.push(g);
        }
    }
    let column: Vec<usize> = labels
        .iter()
        .map(|l| {
            data.index(l)
                .ok_or_else(|| bad(format!("the marker file lacks `{l}`")))
        })
        .collect::<Result<_, _>>()?;
    // Gaps.
    let mut missing: BTreeMap<usize, Vec<String>> = BTreeMap::new();
    for c in &session.configurations {
        let frame = data.frames.get(c.frame).ok_or_else(|| {
            bad(format!(
                "`{}` is at frame {}, but the marker file has {} frames",
                c.label,
                c.frame,
                data.frames.len()
            ))
        })?;
        for (i, &col) in column.iter().enumerate() {
            if frame[col].iter().any(|v| !v.is_finite()) {
                missing.entry(i).or_default().push(c.label.clone());
            }
        }
    }
    let mut dropped = Vec::new();
    for (&i, where_) in &missing {
        if upper.contains(labels[i].as_str()) {
            return Err(bad(format!(
                "the bite-plane marker `{}` is not seen in configuration{} {}; the bite plane needs it in every frame",
                labels[i],
                if where_.len() > 1 { "s" } else { "" },
                where_.join(", ")
            )));
        }
        let why = format!("not seen in {}", where_.join(", "));
        leave_out(session_path, &labels[i], why, &mut dropped);
    }
    let keep: Vec<usize> = (0..labels.len())
        .filter(|i| !missing.contains_key(i))
        .collect();
    let labels: Vec<String> = keep.iter().map(|&i| labels[i].clone()).collect();
    let groups: Vec<Group> = keep.iter().map(|&i| groups[i]).collect();
    let column: Vec<usize> = keep.iter().map(|&i| column[i]).collect();
    if let Some(name) = lacking_group(&groups) {
        return Err(bad(format!(
            "no `{name}` marker is seen in every configuration"
        )));
    }
    let skull: Vec<usize> = (0..labels.len())
        .filter(|&i| matches!(groups[i], Group::Skull | Group::UpperTeeth))
        .collect();
    if skull.len() < 3 {
        return Err(bad(format!(
            "only {} skull markers are seen in every configuration; removing head motion needs 3",
            skull.len()
        )));
    }
    let neutral = session
        .configurations
        .iter()
        .position(|c| c.label == "neutral")
        .ok_or_else(|| bad("has no `neutral` configuration (it is required)".into()))?;
    let at = |c: usize, label: &str| -> [f64; 3] {
        let col = data.index(label).unwrap_or(0);
        data.frames[session.configurations[c].frame][col]
    };
    let frame = bite_plane(
        at(neutral, &bp.incisor),
        at(neutral, &bp.left_molar),
        at(neutral, &bp.right_molar),
    )
    .ok_or_else(|| {
        bad(format!(
            "the bite-plane markers {}, {}, {} are collinear in the neutral frame",
            bp.incisor, bp.left_molar, bp.right_molar
        ))
    })?;
    let raw = |c: usize| -> Vec<[f64; 3]> {
        let f = &data.frames[session.configurations[c].frame];
        column.iter().map(|&col| frame.apply(f[col])).collect()
    };
    let reference = raw(neutral);
    // Each configuration's head pose from the skull markers in `skull`, and its markers with the
    // head motion removed; per skull marker, its largest residual after the rigid fit.
    let poses = |skull: &[usize]| -> Result<(Vec<AlignedConfiguration>, Vec<f64>), AlignError> {
        let ref_skull: Vec<[f64; 3]> = skull.iter().map(|&i| reference[i]).collect();
        let mut worst = vec![0.0f64; skull.len()];
        let mut configurations = Vec::new();
        for (c, conf) in session.configurations.iter().enumerate() {
            let m = raw(c);
            let from: Vec<[f64; 3]> = skull.iter().map(|&i| m[i]).collect();
            let head = rigid(&from, &ref_skull).map_err(|e| {
                bad(format!(
                    "the skull markers of `{}` (frame {}) give no head pose: {e}",
                    conf.label, conf.frame
                ))
            })?;
            let markers: Vec<[f64; 3]> = m.iter().map(|&p| head.apply(p)).collect();
            let mut ss = 0.0;
            for (k, (&i, r)) in skull.iter().zip(&ref_skull).enumerate() {
                let d = DVec3::from(markers[i]).distance((*r).into());
                ss += d * d;
                worst[k] = worst[k].max(d);
            }
            configurations.push(AlignedConfiguration {
                label: conf.label.clone(),
                frame: conf.frame,
                texture: conf.texture.as_ref().map(|t| dir.join(t)),
                markers,
                head,
                skull_rms_mm: (ss / skull.len() as f64).sqrt(),
            });
        }
        Ok((configurations, worst))
    };
    // A skull marker that leaves the others (a slipped head band marker, a swap with a ghost)
    // would tilt every head pose it takes part in: the worst one is left out while it is off
    // by more than `SKULL_OUTLIER_MM` somewhere and more than three remain.
    let mut skull = skull;
    let mut outliers: Vec<usize> = Vec::new();
    let (mut configurations, mut worst) = poses(&skull)?;
    while let Some((k, &off)) = worst
        .iter()
        .enumerate()
        .filter(|&(k, _)| !upper.contains(labels[skull[k]].as_str()))
        .max_by(|a, b| a.1.total_cmp(b.1))
        .filter(|&(_, &off)| off > SKULL_OUTLIER_MM && skull.len() > 3)
    {
        let i = skull.remove(k);
        let why = format!(
            "off the other skull markers by {off:.1} mm after the head's rigid fit (over {SKULL_OUTLIER_MM} mm): not rigid with the skull in every configuration"
        );
        leave_out(session_path, &labels[i], why, &mut dropped);
        outliers.push(i);
        (configurations, worst) = poses(&skull)?;
    }
    // A marker on the face or the lower teeth that jumps further from its rest than speech
    // moves any skin (a swap with a neighbour's trajectory, a ghost) is left out like a gap.
    for i in 0..labels.len() {
        if matches!(groups[i], Group::Skull | Group::UpperTeeth) {
            continue;
        }
        let rest = DVec3::from(configurations[neutral].markers[i]);
        let far: Vec<(f64, &str)> = configurations
            .iter()
            .map(|c| (DVec3::from(c.markers[i]).distance(rest), c.label.as_str()))
            .filter(|(d, _)| *d > MAX_EXCURSION_MM)
            .collect();
        if far.is_empty() {
            continue;
        }
        let most = far.iter().map(|f| f.0).fold(0.0, f64::max);
        let names: Vec<&str> = far.iter().map(|f| f.1).collect();
        let why = format!(
            "{most:.0} mm from its rest in {} (over {MAX_EXCURSION_MM} mm, further than speech moves the face): a swapped or ghost trajectory",
            names.join(", ")
        );
        leave_out(session_path, &labels[i], why, &mut dropped);
        outliers.push(i);
    }
    let (labels, groups) = if outliers.is_empty() {
        (labels, groups)
    } else {
        let keep: Vec<usize> = (0..labels.len())
            .filter(|i| !outliers.contains(i))
            .collect();
        for c in &mut configurations {
            c.markers = keep.iter().map(|&i| c.markers[i]).collect();
        }
        let groups: Vec<Group> = keep.iter().map(|&i| groups[i]).collect();
        if let Some(name) = lacking_group(&groups) {
            return Err(bad(format!(
                "no `{name}` marker is left once the trajectories that jump are left out"
            )));
        }
        (keep.iter().map(|&i| labels[i].clone()).collect(), groups)
    };
    let feature_points = session
        .feature_points
        .iter()
        .filter_map(|(fdp, m)| labels.iter().position(|l| l == m).map(|i| (fdp.clone(), i)))
        .collect();
    Ok(Aligned {
        labels,
        groups,
        configurations,
        neutral,
        feature_points,
        dropped,
        bite_plane: frame,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bite_plane_frame_puts_the_teeth_where_design_says() {
        // A head turned and shifted: incisor forward, molars behind on either side.
        let r = Similarity {
            rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            translation: [10.0, 20.0, 30.0],
            scale: 1.0,
        };
        let (inc, l, rt) = ([0.0, 0.0, 0.0], [22.0, 3.0, -40.0], [-22.0, 3.0, -40.0]);
        let f = bite_plane(r.apply(inc), r.apply(l), r.apply(rt)).unwrap();
        let p = |q: [f64; 3]| f.apply(r.apply(q));
        let close = |a: [f64; 3], b: [f64; 3]| (0..3).all(|k| (a[k] - b[k]).abs() < 1e-9);
        assert!(close(p(inc), [0.0; 3]));
        let pl = p(l);
        assert!(
            pl[0] > 0.0 && pl[2] < 0.0,
            "left molar at +x, behind: {pl:?}"
        );
        // Both molars and the incisor lie in y = 0 by construction... up to the tilt of the
        // molars above the incisor, which is what makes y = z × x "up".
        assert!(p([0.0, 10.0, 0.0])[1] > 9.0);
        assert!(bite_plane(inc, inc, rt).is_none());
    }
}
