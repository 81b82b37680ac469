//! ARKit's 52 blendshapes on a speaker clone, and the six parameters in and out of them.
//!
//! **On the clone.** The generic head carries MakeHuman's Face Units under ARKit's names (51 on
//! the skin, `tongueOut` on the tongue, the jaw units on the lower teeth and the tongue, the
//! gaze units on the eyes). [`transfer`] carries them over to a clone through the neutral
//! match: the clone's neutral is the generic mesh deformed onto the speaker, vertex for vertex,
//! so each Face Unit's displacement is mapped by the local linear part of that deformation
//! (per triangle, the deformation gradient of Sumner and Popović's deformation transfer; per
//! vertex, their area-weighted mean). A speaker with a longer face gets a longer `jawOpen`; a
//! hand-rigged clone, whose neutral is the generic head's, gets the Face Units unchanged. `fit`
//! and `rig` write the result as `arkit.glb` beside `clone.glb` (the same parts and vertices,
//! the ARKit targets under Apple's names), so the six-target `clone.glb` loads as before.
//!
//! **Out.** [`Solver::weights`] finds, for one frame's six parameters `a`, the weights
//! `w ∈ [0, 1]^52` that minimise `|U·w − A·a|²` over the mouth and jaw (the skin within
//! [`LOWER_FACE_RADIUS_MM`] of the mouth's feature points 8.1–8.4, the lower teeth and the
//! tongue), `A` the clone's six targets and `U` its ARKit targets: a bounded least-squares
//! problem, solved exactly by an active-set method on its normal equations. Only the mouth and
//! jaw blendshapes take part (at least [`MOUTH_SHARE`] of their displacement on the region); the
//! eyes, brows and cheek squints stay at 0. A second term, weighted by [`CONSISTENCY`], asks that
//! the weights read back ([`Solver::params`]) give the parameters: the blendshapes cannot
//! reproduce every millimetre of a speaker's own movements, and without it what they miss
//! would come back on the parameters that move the mouth least.
//!
//! **In.** [`Solver::params`] is the unbounded least-squares inverse on the same vertices:
//! `a = (AᵀA)⁺ Aᵀ U w`, so that a face captured as ARKit weights (an iPhone's Live Link Face
//! CSV) drives any clone. The larynx, which no blendshape moves, stays at rest (0).
//!
//! **Files.** The CSV is Live Link Face's export: `Timecode,BlendShapeCount`, the 52 weights and
//! the 9 head and eye angles (written 0), one row per frame, timecode `HH:MM:SS:FF.mmm` (frame
//! FF within the second, mmm its thousandths). The JSON form holds the names, the frame rate and
//! one array of 52 weights per frame.

use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3};
use serde::Serialize;

use super::At;
use crate::linalg::{solve_spd, sym_eigen};
use crate::model::generic::GenericHead;
use crate::model::mesh::{MeshSet, MorphTarget, Part};
use crate::model::mouth::{LOWER_FACE_RADIUS_MM, MOUTH_FDPS};
use crate::model::{read_glb, write_glb, SpeakerClone};
use crate::params::{Param, Params, N_PARAMS};

/// Number of ARKit blendshapes.
pub const N_ARKIT: usize = 52;

/// Apple's 52 blendshape names (ARKit's `ARFaceAnchor.BlendShapeLocation` constants), in the
/// order the Live Link protocol numbers them (Unreal Engine's `EARFaceBlendShape`, values 0–51).
pub const NAMES: [&str; N_ARKIT] = [
    "eyeBlinkLeft",
    "eyeLookDownLeft",
    "eyeLookInLeft",
    "eyeLookOutLeft",
    "eyeLookUpLeft",
    "eyeSquintLeft",
    "eyeWideLeft",
    "eyeBlinkRight",
    "eyeLookDownRight",
    "eyeLookInRight",
    "eyeLookOutRight",
    "eyeLookUpRight",
    "eyeSquintRight",
    "eyeWideRight",
    "jawForward",
    "jawLeft",
    "jawRight",
    "jawOpen",
    "mouthClose",
    "mouthFunnel",
    "mouthPucker",
    "mouthLeft",
    "mouthRight",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthFrownLeft",
    "mouthFrownRight",
    "mouthDimpleLeft",
    "mouthDimpleRight",
    "mouthStretchLeft",
    "mouthStretchRight",
    "mouthRollLower",
    "mouthRollUpper",
    "mouthShrugLower",
    "mouthShrugUpper",
    "mouthPressLeft",
    "mouthPressRight",
    "mouthLowerDownLeft",
    "mouthLowerDownRight",
    "mouthUpperUpLeft",
    "mouthUpperUpRight",
    "browDownLeft",
    "browDownRight",
    "browInnerUp",
    "browOuterUpLeft",
    "browOuterUpRight",
    "cheekPuff",
    "cheekSquintLeft",
    "cheekSquintRight",
    "noseSneerLeft",
    "noseSneerRight",
    "tongueOut",
];

/// The columns of a Live Link Face CSV after `Timecode,BlendShapeCount`, as the app writes them:
/// the 52 weights (in the app's order, which puts `JawRight` before `JawLeft` and `MouthRight`
/// before `MouthLeft`), then the head and eye angles.
pub const LIVE_LINK_COLUMNS: [&str; N_ARKIT + 9] = [
    "EyeBlinkLeft",
    "EyeLookDownLeft",
    "EyeLookInLeft",
    "EyeLookOutLeft",
    "EyeLookUpLeft",
    "EyeSquintLeft",
    "EyeWideLeft",
    "EyeBlinkRight",
    "EyeLookDownRight",
    "EyeLookInRight",
    "EyeLookOutRight",
    "EyeLookUpRight",
    "EyeSquintRight",
    "EyeWideRight",
    "JawForward",
    "JawRight",
    "JawLeft",
    "JawOpen",
    "MouthClose",
    "MouthFunnel",
    "MouthPucker",
    "MouthRight",
    "MouthLeft",
    "MouthSmileLeft",
    "MouthSmileRight",
    "MouthFrownLeft",
    "MouthFrownRight",
    "MouthDimpleLeft",
    "MouthDimpleRight",
    "MouthStretchLeft",
    "MouthStretchRight",
    "MouthRollLower",
    "MouthRollUpper",
    "MouthShrugLower",
    "MouthShrugUpper",
    "MouthPressLeft",
    "MouthPressRight",
    "MouthLowerDownLeft",
    "MouthLowerDownRight",
    "MouthUpperUpLeft",
    "MouthUpperUpRight",
    "BrowDownLeft",
    "BrowDownRight",
    "BrowInnerUp",
    "BrowOuterUpLeft",
    "BrowOuterUpRight",
    "CheekPuff",
    "CheekSquintLeft",
    "CheekSquintRight",
    "NoseSneerLeft",
    "NoseSneerRight",
    "TongueOut",
    "HeadYaw",
    "HeadPitch",
    "HeadRoll",
    "LeftEyeYaw",
    "LeftEyePitch",
    "LeftEyeRoll",
    "RightEyeYaw",
    "RightEyePitch",
    "RightEyeRoll",
];

/// The parameters an ARKit face gives back ([`Solver::params`]): all but the larynx, which no
/// blendshape carries (it stays at rest, 0).
pub const IMPORTED: [Param; 5] = crate::params::FACE;

/// A blendshape is a mouth-and-jaw one when at least this share of its squared displacement
/// lies on the region the weights are fitted on.
pub const MOUTH_SHARE: f64 = 0.5;

/// The default weight of the round trip in the fit of the weights: besides the distance between
/// the two faces, each unit (σ) by which the weights' face, read back by [`Solver::params`],
/// misses a parameter costs this many times the squared displacement of a unit of a parameter.
/// Without it, a parameter that moves the mouth little (a few tenths of a millimetre per σ)
/// comes back with whatever the blendshapes cannot reproduce of the others.
pub const CONSISTENCY: f64 = 3.0;

/// The file beside `clone.glb` that holds the ARKit targets.
pub const FILE: &str = "arkit.glb";

/// The index in [`NAMES`] of a blendshape name, in Apple's camelCase or Live Link's PascalCase
/// (any case).
pub fn index_of(name: &str) -> Option<usize> {
    NAMES
        .iter()
        .position(|n| n.eq_ignore_ascii_case(name.trim()))
}

/// What can go wrong with ARKit targets and files.
#[derive(Debug, thiserror::Error)]
pub enum ArkitError {
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {}: {why}", path.display())]
    Write { path: PathBuf, why: String },
    #[error(transparent)]
    Glb(#[from] crate::model::GlbError),
    #[error(transparent)]
    Generic(#[from] crate::model::generic::GenericError),
    #[error("{}: {what}", path.display())]
    Mesh { path: PathBuf, what: String },
    #[error("{at}: {what}")]
    Csv { at: At, what: String },
}

fn mesh_error(path: &Path, what: String) -> ArkitError {
    ArkitError::Mesh {
        path: path.to_path_buf(),
        what,
    }
}

/// The generic head's ARKit targets carried over to a clone whose neutral is `neutral` (the
/// generic mesh after the neutral match: same parts, same vertices, same triangles). The result
/// has `neutral`'s parts and geometry, each part with the ARKit targets the generic head gives
/// it, in the order of [`NAMES`].
pub fn transfer(generic: &GenericHead, neutral: &MeshSet) -> Result<MeshSet, ArkitError> {
    let here = Path::new("the clone's neutral mesh");
    let mut out = MeshSet::default();
    for part in &neutral.parts {
        let mut p = part.clone();
        p.targets.clear();
        if let Some(g) = generic.mesh.part(&part.name) {
            if g.vertex_count() != part.vertex_count() || g.indices != part.indices {
                return Err(mesh_error(
                    here,
                    format!(
                        "the part `{}` has {} vertices and {} triangles but the generic head's has {} and {}: the clone is not the generic mesh matched",
                        part.name,
                        part.vertex_count(),
                        part.triangle_count(),
                        g.vertex_count(),
                        g.triangle_count()
                    ),
                ));
            }
            let jac = vertex_jacobians(&g.positions, &part.positions, &part.indices);
            for name in NAMES {
                let Some(t) = g.target(name) else { continue };
                let deltas = t
                    .deltas
                    .iter()
                    .zip(&jac)
                    .map(|(d, j)| {
                        let d = d.map(f64::from);
                        std::array::from_fn(|r| {
                            (j[r][0] * d[0] + j[r][1] * d[1] + j[r][2] * d[2]) as f32
                        })
                    })
                    .collect();
                p.targets.push(MorphTarget {
                    name: name.to_string(),
                    deltas,
                });
            }
        }
        out.parts.push(p);
    }
    if out.parts.iter().all(|p| p.targets.is_empty()) {
        return Err(mesh_error(
            here,
            "no part shares a name with a generic head part that has ARKit targets".into(),
        ));
    }
    Ok(out)
}

/// Transfers the generic head's ARKit targets onto `neutral` ([`transfer`]) and writes them to
/// `dir/arkit.glb`: what `fit` and `rig` call beside writing `clone.glb`.
pub fn write_transfer(
    dir: &Path,
    generic: &GenericHead,
    neutral: &MeshSet,
) -> Result<(), ArkitError> {
    let mesh = transfer(generic, neutral)?;
    write(dir, &mesh)
}

/// Writes the ARKit targets to `dir/arkit.glb`.
pub fn write(dir: &Path, mesh: &MeshSet) -> Result<(), ArkitError> {
    let path = dir.join(FILE);
    write_glb(mesh, &path).map_err(|e| ArkitError::Write {
        path: path.clone(),
        why: e.to_string(),
    })
}

/// A 3×3 matrix, row-major (`m[row][col]`).
type Mat3 = [[f64; 3]; 3];

/// Columns e1, e2 and the normal scaled to √|e1 × e2| of a triangle, and its doubled area.
fn triangle_frame(p: &[[f32; 3]], t: &[u32]) -> (DMat3, f64) {
    let v = |i: u32| DVec3::from(p[i as usize].map(f64::from));
    let (a, b, c) = (v(t[0]), v(t[1]), v(t[2]));
    let (e1, e2) = (b - a, c - a);
    let n = e1.cross(e2);
    let len = n.length();
    let s = if len > 0.0 { 1.0 / len.sqrt() } else { 0.0 };
    (DMat3::from_cols(e1, e2, n * s), len)
}

/// Per vertex, the local linear map from `src` to `dst` (same triangles): the area-weighted mean
/// of the deformation gradients of the triangles around it; the identity for a vertex on no
/// triangle with an area.
pub fn vertex_jacobians(src: &[[f32; 3]], dst: &[[f32; 3]], indices: &[u32]) -> Vec<Mat3> {
    let n = src.len();
    let mut acc = vec![DMat3::ZERO; n];
    let mut weight = vec![0.0f64; n];
    for t in indices.chunks_exact(3) {
        let (s, area) = triangle_frame(src, t);
        let (d, _) = triangle_frame(dst, t);
        // A degenerate source triangle has no deformation gradient.
        let scale = s.to_cols_array().iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let det = s.determinant();
        if !det.is_finite() || det.abs() <= 1e-12 * scale.powi(3) {
            continue;
        }
        let j = d * s.inverse();
        for &v in t {
            acc[v as usize] += j * area;
            weight[v as usize] += area;
        }
    }
    acc.iter()
        .zip(&weight)
        .map(|(m, &w)| {
            let m = if w > 0.0 {
                *m * (1.0 / w)
            } else {
                DMat3::IDENTITY
            };
            m.transpose().to_cols_array_2d()
        })
        .collect()
}

/// Where a clone's ARKit targets came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RigSource {
    /// Its `arkit.glb`.
    File,
    /// Transferred from the generic head when loaded (the clone predates `arkit.glb`).
    Transferred,
}

/// A clone's ARKit targets: its parts (same names and vertices as `clone.glb`), each with the
/// ARKit targets it has.
#[derive(Clone, Debug)]
pub struct ArkitRig {
    pub mesh: MeshSet,
    pub source: RigSource,
}

impl ArkitRig {
    /// The ARKit names some part of the rig carries, in Apple's order.
    pub fn names(&self) -> Vec<&'static str> {
        NAMES
            .iter()
            .copied()
            .filter(|n| self.mesh.parts.iter().any(|p| p.target(n).is_some()))
            .collect()
    }
}

/// The clone's ARKit targets: `arkit.glb` when the clone has one (checked against `clone.glb`),
/// else transferred now from the generic head in `generic_dir` (a clone written before `fit` and
/// `rig` wrote `arkit.glb`).
pub fn load(clone: &SpeakerClone, generic_dir: &Path) -> Result<ArkitRig, ArkitError> {
    let path = clone.dir.join(FILE);
    if !path.is_file() {
        let generic = GenericHead::load(generic_dir)?;
        let mesh = transfer(&generic, &clone.mesh)?;
        return Ok(ArkitRig {
            mesh,
            source: RigSource::Transferred,
        });
    }
    let mesh = read_glb(&path)?;
    validate(&mesh, &clone.mesh, &path)?;
    Ok(ArkitRig {
        mesh,
        source: RigSource::File,
    })
}

/// Checks an `arkit.glb` against the clone's mesh: every part is one of the clone's with its
/// vertex count, every target an ARKit name (once per part) with finite deltas.
pub fn validate(rig: &MeshSet, clone: &MeshSet, path: &Path) -> Result<(), ArkitError> {
    for part in &rig.parts {
        let Some(c) = clone.part(&part.name) else {
            let names: Vec<&str> = clone.parts.iter().map(|p| p.name.as_str()).collect();
            return Err(mesh_error(
                path,
                format!(
                    "has a part `{}` that clone.glb lacks (its parts: {})",
                    part.name,
                    names.join(", ")
                ),
            ));
        };
        if c.vertex_count() != part.vertex_count() {
            return Err(mesh_error(
                path,
                format!(
                    "the {} has {} vertices but clone.glb's has {}: refit or rerig the clone",
                    part.name,
                    part.vertex_count(),
                    c.vertex_count()
                ),
            ));
        }
        let mut seen = Vec::new();
        for t in &part.targets {
            if index_of(&t.name).is_none() || !NAMES.contains(&t.name.as_str()) {
                return Err(mesh_error(
                    path,
                    format!(
                        "the {} has a target `{}`, which is not one of ARKit's 52 blendshape names (e.g. jawOpen)",
                        part.name, t.name
                    ),
                ));
            }
            if seen.contains(&t.name) {
                return Err(mesh_error(
                    path,
                    format!("the {} has the target `{}` twice", part.name, t.name),
                ));
            }
            seen.push(t.name.clone());
            if let Some(v) = t
                .deltas
                .iter()
                .position(|d| d.iter().any(|x| !x.is_finite()))
            {
                return Err(mesh_error(
                    path,
                    format!(
                        "the {}'s `{}` delta of vertex {v} is not a finite number",
                        part.name, t.name
                    ),
                ));
            }
        }
    }
    Ok(())
}

mod live_link;
mod solve;

pub use live_link::*;
pub use solve::*;

#[cfg(test)]
mod tests;
