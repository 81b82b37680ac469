//! The Face Units that the non-articulatory channels drive (eyelids and eye rotation), taken from a
//! clone's ARKit rig, and how a [`Pose`] becomes their weights.
//!
//! The rig's `eyeLook*` units turn the eyeballs (and let the lids follow) by morph targets. How
//! many degrees a unit's full weight turns an eye is measured on the eye mesh itself: the largest
//! displacement `d` of the eye's vertices against the eye's radius `r` is a rotation of
//! `2·asin(d / 2r)`. Which way a unit turns (up, down, towards the speaker's left or right) is
//! read from the displacement of the pupil (the eye's frontmost vertex), so the mapping does not depend on the rig's naming of "in"
//! and "out".

use crate::channels::{Pose, N_UNITS, UNITS};
use crate::model::MeshSet;

/// The part that holds the eyeballs.
pub const EYES: &str = "eyes";

/// How one `eyeLook*` unit is driven by the gaze.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Look {
    /// 0: yaw (towards the speaker's left), 1: pitch (up).
    pub axis: usize,
    /// +1 when the unit turns the eye towards positive yaw or pitch, −1 otherwise.
    pub sign: f32,
    /// Degrees the eye turns at weight 1.
    pub degrees: f32,
}

/// Per unit of [`UNITS`], its deltas on one part (mm), when the part has it.
pub type PartUnits = Vec<Option<Vec<[f32; 3]>>>;

/// The channel units of one clone, laid out per part.
#[derive(Clone, Debug, PartialEq)]
pub struct FaceUnits {
    /// Per part of the clone (by name): the deltas of each of [`UNITS`] it carries (mm).
    pub parts: Vec<(String, PartUnits)>,
    /// The gaze mapping of `UNITS[2..]`, when the rig moves the eyeballs.
    pub look: Option<[Look; N_UNITS - 2]>,
}

impl FaceUnits {
    /// The channel units of a clone whose ARKit rig is `rig` (same parts and vertices as
    /// `clone`). Fails when the rig has neither eyelid unit.
    pub fn from_rig(rig: &MeshSet, clone: &MeshSet) -> Result<FaceUnits, String> {
        let mut parts = Vec::new();
        for part in &clone.parts {
            let Some(r) = rig.part(&part.name) else {
                continue;
            };
            if r.vertex_count() != part.vertex_count() {
                return Err(format!(
                    "the rig's {} has {} vertices, the clone's {}",
                    part.name,
                    r.vertex_count(),
                    part.vertex_count()
                ));
            }
            let deltas: PartUnits = UNITS
                .iter()
                .map(|u| r.target(u).map(|t| t.deltas.clone()))
                .collect();
            if deltas.iter().any(Option::is_some) {
                parts.push((part.name.clone(), deltas));
            }
        }
        let has = |u: usize| parts.iter().any(|(_, d)| d[u].is_some());
        if !has(0) || !has(1) {
            return Err(
                "the rig has no eyeBlinkLeft and eyeBlinkRight Face Units (its arkit.glb lacks them)"
                    .into(),
            );
        }
        let look = rig.part(EYES).and_then(calibrate);
        Ok(FaceUnits { parts, look })
    }

    /// The deltas of unit `u` (an index into [`UNITS`]) on the part `name`.
    pub fn deltas(&self, name: &str, u: usize) -> Option<&[[f32; 3]]> {
        self.parts
            .iter()
            .find(|(n, _)| n == name)
            .and_then(|(_, d)| d[u].as_deref())
    }

    /// Whether the rig turns the eyeballs (gaze can be drawn).
    pub fn has_gaze(&self) -> bool {
        self.look.is_some()
    }

    /// The unit weights for a pose: the blinks as they are, each look unit the share of its full
    /// rotation that the gaze asks in its direction (0 to 1).
    pub fn weights(&self, pose: &Pose) -> [f32; N_UNITS] {
        let mut w = [0.0f32; N_UNITS];
        w[0] = pose.blink[0].clamp(0.0, 1.0);
        w[1] = pose.blink[1].clamp(0.0, 1.0);
        if let Some(look) = &self.look {
            for (j, l) in look.iter().enumerate() {
                if l.degrees > 0.0 {
                    w[2 + j] = (pose.gaze_deg[l.axis] * l.sign / l.degrees).clamp(0.0, 1.0);
                }
            }
        }
        w
    }
}

/// The direction and size of each `eyeLook*` unit on the eye part (left eye: x > 0, the
/// speaker's left).
fn calibrate(eyes: &crate::model::Part) -> Option<[Look; N_UNITS - 2]> {
    let mut out = [Look {
        axis: 0,
        sign: 1.0,
        degrees: 0.0,
    }; N_UNITS - 2];
    for (j, slot) in out.iter_mut().enumerate() {
        let name = UNITS[2 + j];
        let left = name.ends_with("Left");
        let t = eyes.target(name)?;
        let verts: Vec<usize> = (0..eyes.vertex_count())
            .filter(|&v| (eyes.positions[v][0] > 0.0) == left)
            .collect();
        if verts.is_empty() {
            return None;
        }
        let n = verts.len() as f64;
        let mut centre = [0.0f64; 3];
        for &v in &verts {
            for (acc, x) in centre.iter_mut().zip(eyes.positions[v]) {
                *acc += x as f64 / n;
            }
        }
        let dist = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        let radius = verts
            .iter()
            .map(|&v| {
                dist(std::array::from_fn(|c| {
                    eyes.positions[v][c] as f64 - centre[c]
                }))
            })
            .fold(0.0, f64::max);
        // The pupil: the eye's frontmost vertex (z forward); a rotation moves it most.
        let front = *verts
            .iter()
            .max_by(|&&a, &&b| eyes.positions[a][2].total_cmp(&eyes.positions[b][2]))?;
        let d = t.deltas[front].map(f64::from);
        let moved = dist(d);
        if radius <= 0.0 || moved <= 0.0 {
            return None;
        }
        let (axis, component) = if d[1].abs() > d[0].abs() {
            (1, d[1])
        } else {
            (0, d[0])
        };
        *slot = Look {
            axis,
            sign: if component >= 0.0 { 1.0 } else { -1.0 },
            degrees: (2.0 * (moved / (2.0 * radius)).min(1.0).asin()).to_degrees() as f32,
        };
    }
    Some(out)
}
