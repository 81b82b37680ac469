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

/// One vertex of the fitting region: its six-parameter and ARKit deltas (mm), per axis.
struct Row {
    a: [f64; N_PARAMS],
    u: [f64; N_ARKIT],
}

/// Appends the rows of `vertices` of the part `name`: the clone's six deltas and the rig's ARKit
/// deltas (0 for a target the part lacks).
fn push_rows(
    rows: &mut Vec<Row>,
    clone: &SpeakerClone,
    rig: &ArkitRig,
    name: &str,
    vertices: &[usize],
) -> Result<(), ArkitError> {
    let Some(part) = clone.mesh.part(name) else {
        return Ok(());
    };
    let arkit = rig.mesh.part(name);
    if let Some(r) = arkit {
        if r.vertex_count() != part.vertex_count() {
            return Err(mesh_error(
                &clone.dir.join(FILE),
                format!(
                    "the {name} has {} vertices, clone.glb's {}",
                    r.vertex_count(),
                    part.vertex_count()
                ),
            ));
        }
    }
    let six: Vec<Option<&MorphTarget>> = crate::params::NAMES
        .iter()
        .map(|n| part.target(n))
        .collect();
    let units: Vec<Option<&MorphTarget>> = NAMES
        .iter()
        .map(|n| arkit.and_then(|r| r.target(n)))
        .collect();
    for &v in vertices {
        for axis in 0..3 {
            let a = std::array::from_fn(|k| six[k].map_or(0.0, |t| t.deltas[v][axis] as f64));
            let u = std::array::from_fn(|k| units[k].map_or(0.0, |t| t.deltas[v][axis] as f64));
            rows.push(Row { a, u });
        }
    }
    Ok(())
}

/// The six parameters to ARKit weights and back, for one clone (see the module documentation).
pub struct Solver {
    /// 3 rows per vertex: first the lower-face skin vertices, then the lower teeth and tongue.
    rows: Vec<Row>,
    /// Rows `0..error_rows` are the lower-face skin, on which errors are measured.
    error_rows: usize,
    gram: Vec<f64>,
    /// Uᵀ·A, 52 × 6.
    cross: Vec<[f64; N_PARAMS]>,
    /// The normal equations of the weights: UᵀU and UᵀA plus the round-trip term.
    fit_gram: Vec<f64>,
    fit_cross: Vec<[f64; N_PARAMS]>,
    /// The mouth and jaw blendshapes (the others stay at 0).
    usable: [bool; N_ARKIT],
    /// (AᵀA)⁺·AᵀU, 6 × 52.
    inverse: [[f64; N_ARKIT]; N_PARAMS],
    /// Mean squared displacement (mm², summed over the region) of one unit of an imported
    /// parameter: what a unit of round-trip error costs, times [`Solver::consistency`].
    param_scale: f64,
    /// The weight of the round trip in the fit of the weights.
    pub consistency: f64,
    /// What the region is, in words.
    pub region: String,
    /// Number of lower-face skin vertices.
    pub lower_face_vertices: usize,
}

/// How well the ARKit weights reproduce the six-parameter face, over frames and the lower-face
/// skin vertices: distances in mm between the two faces, and for scale the six-parameter face's
/// own displacement from the neutral.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Reconstruction {
    pub frames: usize,
    pub vertices: usize,
    pub mean_mm: f64,
    pub max_mm: f64,
    pub rms_mm: f64,
    /// Mean distance of the six-parameter face from the neutral, same vertices and frames.
    pub displacement_mean_mm: f64,
    pub displacement_max_mm: f64,
}

impl Solver {
    /// The solver of a clone (its six targets) and its ARKit rig.
    pub fn new(clone: &SpeakerClone, rig: &ArkitRig) -> Result<Solver, ArkitError> {
        let skin = clone.skin();
        let mut fdps = Vec::new();
        for f in MOUTH_FDPS {
            let v = *clone.file.feature_points.get(f).ok_or_else(|| {
                mesh_error(
                    &clone.dir.join("speaker.ron"),
                    format!(
                        "has no feature point {f}; the mouth region is taken around FDPs 8.1–8.4"
                    ),
                )
            })?;
            fdps.push(skin.positions[v as usize]);
        }
        let near = |p: &[f32; 3]| {
            fdps.iter().any(|f| {
                let d2: f32 = (0..3).map(|k| (p[k] - f[k]).powi(2)).sum();
                (d2 as f64).sqrt() <= LOWER_FACE_RADIUS_MM
            })
        };
        let lower: Vec<usize> = (0..skin.vertex_count())
            .filter(|&v| near(&skin.positions[v]))
            .collect();
        let mut rows = Vec::new();
        push_rows(&mut rows, clone, rig, crate::model::clone::SKIN, &lower)?;
        let error_rows = rows.len();
        for name in ["lower_teeth", "tongue"] {
            let n = clone.mesh.part(name).map_or(0, Part::vertex_count);
            let all: Vec<usize> = (0..n).collect();
            push_rows(&mut rows, clone, rig, name, &all)?;
        }
        if error_rows == 0 {
            return Err(mesh_error(
                &clone.dir,
                format!("no skin vertex lies within {LOWER_FACE_RADIUS_MM} mm of the mouth's feature points"),
            ));
        }
        let mut gram = vec![0.0; N_ARKIT * N_ARKIT];
        let mut cross = vec![[0.0; N_PARAMS]; N_ARKIT];
        let mut aa = vec![0.0; N_PARAMS * N_PARAMS];
        for r in &rows {
            for i in 0..N_ARKIT {
                if r.u[i] == 0.0 {
                    continue;
                }
                for j in 0..N_ARKIT {
                    gram[i * N_ARKIT + j] += r.u[i] * r.u[j];
                }
                for (c, a) in cross[i].iter_mut().zip(&r.a) {
                    *c += r.u[i] * a;
                }
            }
            for k in 0..N_PARAMS {
                for l in 0..N_PARAMS {
                    aa[k * N_PARAMS + l] += r.a[k] * r.a[l];
                }
            }
        }
        // The mouth and jaw blendshapes: those with at least half their displacement (squared)
        // on the region. The others (eyes, brows, cheek squints) only graze it, and letting them
        // patch millimetre residuals would make a jaw movement look down or raise the brows.
        let usable = std::array::from_fn(|i| {
            let total: f64 = rig
                .mesh
                .parts
                .iter()
                .filter_map(|p| p.target(NAMES[i]))
                .flat_map(|t| t.deltas.iter())
                .map(|d| d.iter().map(|&x| (x as f64).powi(2)).sum::<f64>())
                .sum();
            let inside = gram[i * N_ARKIT + i];
            inside > 0.0 && inside >= MOUTH_SHARE * total
        });
        // (AᵀA)⁺ over the imported parameters, by its eigen-decomposition (a direction the region
        // does not see dropped). The larynx is not imported: no ARKit blendshape moves the throat.
        let m = IMPORTED.len();
        let mut sub = vec![0.0; m * m];
        for (a, pa) in IMPORTED.iter().enumerate() {
            for (b, pb) in IMPORTED.iter().enumerate() {
                sub[a * m + b] = aa[pa.index() * N_PARAMS + pb.index()];
            }
        }
        let (vals, vecs) = sym_eigen(m, sub);
        let top = vals.first().copied().unwrap_or(0.0).max(1e-300);
        let mut pinv = vec![0.0; m * m];
        for (lambda, v) in vals.iter().zip(&vecs) {
            if *lambda > 1e-6 * top {
                for a in 0..m {
                    for b in 0..m {
                        pinv[a * m + b] += v[a] * v[b] / lambda;
                    }
                }
            }
        }
        let mut inverse = [[0.0; N_ARKIT]; N_PARAMS];
        for (a, pa) in IMPORTED.iter().enumerate() {
            for (i, x) in inverse[pa.index()].iter_mut().enumerate() {
                *x = IMPORTED
                    .iter()
                    .enumerate()
                    .map(|(b, pb)| pinv[a * m + b] * cross[i][pb.index()])
                    .sum();
            }
        }
        let region = format!(
            "the {} skin vertices within {LOWER_FACE_RADIUS_MM} mm of the mouth's feature points {} (lips' mid-points and corners), the lower teeth and the tongue",
            lower.len(),
            MOUTH_FDPS.join(", ")
        );
        let param_scale = IMPORTED
            .iter()
            .map(|p| aa[p.index() * N_PARAMS + p.index()])
            .sum::<f64>()
            / IMPORTED.len() as f64;
        let solver = Solver {
            rows,
            error_rows,
            gram: gram.clone(),
            cross: cross.clone(),
            fit_gram: gram,
            fit_cross: cross,
            usable,
            inverse,
            param_scale,
            consistency: 0.0,
            region,
            lower_face_vertices: lower.len(),
        };
        Ok(solver.with_consistency(CONSISTENCY))
    }

    /// The same solver with the weight `mu` on the round trip (see [`CONSISTENCY`]).
    pub fn with_consistency(mut self, mu: f64) -> Solver {
        let scale = mu * self.param_scale;
        self.fit_gram = self.gram.clone();
        self.fit_cross = self.cross.clone();
        for p in IMPORTED {
            let row = &self.inverse[p.index()];
            for i in 0..N_ARKIT {
                for j in 0..N_ARKIT {
                    self.fit_gram[i * N_ARKIT + j] += scale * row[i] * row[j];
                }
                self.fit_cross[i][p.index()] += scale * row[i];
            }
        }
        self.consistency = mu;
        self
    }

    /// The blendshapes that move the mouth and jaw region (the rest are always 0).
    pub fn usable(&self) -> Vec<&'static str> {
        (0..N_ARKIT)
            .filter(|&i| self.usable[i])
            .map(|i| NAMES[i])
            .collect()
    }

    /// The weights in [0, 1] that best reproduce the face at `a` on the region.
    pub fn weights(&self, a: &Params) -> [f64; N_ARKIT] {
        let c: Vec<f64> = self
            .fit_cross
            .iter()
            .map(|row| row.iter().zip(a).map(|(x, y)| x * y).sum())
            .collect();
        let w = bounded_least_squares(N_ARKIT, &self.fit_gram, &c, &self.usable);
        std::array::from_fn(|i| w[i])
    }

    /// The six parameters whose face best matches the ARKit weights `w` on the region.
    pub fn params(&self, w: &[f64; N_ARKIT]) -> Params {
        std::array::from_fn(|k| self.inverse[k].iter().zip(w).map(|(x, y)| x * y).sum())
    }

    /// Adds frame (`a`, `w`) to the distances of `acc` (per lower-face vertex, mm).
    pub fn accumulate(&self, a: &Params, w: &[f64; N_ARKIT], acc: &mut ReconstructionSum) {
        for rows in self.rows[..self.error_rows].chunks_exact(3) {
            let mut d2 = 0.0;
            let mut m2 = 0.0;
            for r in rows {
                let six: f64 = r.a.iter().zip(a).map(|(x, y)| x * y).sum();
                let ark: f64 = r.u.iter().zip(w).map(|(x, y)| x * y).sum();
                d2 += (six - ark).powi(2);
                m2 += six * six;
            }
            let (d, m) = (d2.sqrt(), m2.sqrt());
            acc.sum += d;
            acc.sum2 += d2;
            acc.max = acc.max.max(d);
            acc.disp_sum += m;
            acc.disp_max = acc.disp_max.max(m);
            acc.count += 1;
        }
        acc.frames += 1;
    }

    /// The weights of every frame and how well they reproduce the face.
    pub fn solve_all(&self, frames: &[Params]) -> (Vec<[f64; N_ARKIT]>, Reconstruction) {
        let mut acc = ReconstructionSum::default();
        let weights: Vec<[f64; N_ARKIT]> = frames
            .iter()
            .map(|a| {
                let w = self.weights(a);
                self.accumulate(a, &w, &mut acc);
                w
            })
            .collect();
        (weights, acc.finish(self.lower_face_vertices))
    }
}

/// Running sums of [`Reconstruction`].
#[derive(Clone, Debug, Default)]
pub struct ReconstructionSum {
    sum: f64,
    sum2: f64,
    max: f64,
    disp_sum: f64,
    disp_max: f64,
    count: usize,
    frames: usize,
}

impl ReconstructionSum {
    pub fn finish(&self, vertices: usize) -> Reconstruction {
        let n = self.count.max(1) as f64;
        Reconstruction {
            frames: self.frames,
            vertices,
            mean_mm: self.sum / n,
            max_mm: self.max,
            rms_mm: (self.sum2 / n).sqrt(),
            displacement_mean_mm: self.disp_sum / n,
            displacement_max_mm: self.disp_max,
        }
    }
}

/// argmin over 0 ≤ w ≤ 1 of ½·wᵀGw − cᵀw (G = UᵀU, c = Uᵀy: the least squares |Uw − y|²), the
/// variables not `usable` held at 0. An active-set method after Stark and Parker's BVLS: free the
/// bound variable whose gradient points inside most, solve on the free set, step back to the
/// box where that solution leaves it, until no bound variable wants to move.
pub fn bounded_least_squares(n: usize, g: &[f64], c: &[f64], usable: &[bool]) -> Vec<f64> {
    #[derive(Clone, Copy, PartialEq)]
    enum State {
        Lower,
        Upper,
        Free,
        Off,
    }
    let mut w = vec![0.0; n];
    let mut state: Vec<State> = (0..n)
        .map(|i| if usable[i] { State::Lower } else { State::Off })
        .collect();
    let scale = c
        .iter()
        .map(|x| x.abs())
        .chain((0..n).map(|i| g[i * n + i]))
        .fold(0.0, f64::max)
        .max(1e-300);
    let tol = 1e-10 * scale;
    for _outer in 0..4 * n + 10 {
        // The negative gradient c − Gw.
        let grad: Vec<f64> = (0..n)
            .map(|i| c[i] - (0..n).map(|j| g[i * n + j] * w[j]).sum::<f64>())
            .collect();
        let pick = (0..n)
            .filter(|&i| {
                (state[i] == State::Lower && grad[i] > tol)
                    || (state[i] == State::Upper && grad[i] < -tol)
            })
            .max_by(|&a, &b| grad[a].abs().total_cmp(&grad[b].abs()));
        let Some(enter) = pick else { break };
        state[enter] = State::Free;
        for _inner in 0..n + 1 {
            let free: Vec<usize> = (0..n).filter(|&i| state[i] == State::Free).collect();
            let m = free.len();
            let mut gff = vec![0.0; m * m];
            let mut rhs = vec![0.0; m];
            for (a, &i) in free.iter().enumerate() {
                rhs[a] = c[i]
                    - (0..n)
                        .filter(|&j| state[j] == State::Upper)
                        .map(|j| g[i * n + j])
                        .sum::<f64>();
                for (b, &j) in free.iter().enumerate() {
                    gff[a * m + b] = g[i * n + j];
                }
            }
            let mut z: Vec<[f64; 1]> = rhs.iter().map(|&v| [v]).collect();
            // A ridge of 1e-12 of the mean diagonal against round-off.
            solve_spd(m, &gff, 1e-12, &mut z);
            let z: Vec<f64> = z.into_iter().map(|[v]| v).collect();
            if z.iter().all(|&x| (0.0..=1.0).contains(&x)) {
                for (a, &i) in free.iter().enumerate() {
                    w[i] = z[a];
                }
                break;
            }
            // Step from w towards z as far as the box allows; the variables that reach a bound
            // leave the free set.
            let mut alpha = 1.0f64;
            for (a, &i) in free.iter().enumerate() {
                let (from, to) = (w[i], z[a]);
                if to < 0.0 {
                    alpha = alpha.min(from / (from - to));
                } else if to > 1.0 {
                    alpha = alpha.min((1.0 - from) / (to - from));
                }
            }
            let alpha = alpha.clamp(0.0, 1.0);
            for (a, &i) in free.iter().enumerate() {
                w[i] += alpha * (z[a] - w[i]);
                if w[i] <= 1e-12 {
                    w[i] = 0.0;
                    state[i] = State::Lower;
                } else if w[i] >= 1.0 - 1e-12 {
                    w[i] = 1.0;
                    state[i] = State::Upper;
                }
            }
        }
    }
    w
}

/// ARKit weights over time.
#[derive(Clone, Debug, PartialEq)]
pub struct ArkitFrames {
    pub times: Vec<f64>,
    pub weights: Vec<[f64; N_ARKIT]>,
}

/// The Live Link Face timecode of time `t` at `fps`: `HH:MM:SS:FF.mmm`.
pub fn timecode(t: f64, fps: f64) -> String {
    let t = t.max(0.0);
    let mut secs = (t + 1e-9).floor();
    let mut within = (t - secs) * fps;
    if within < 0.0 {
        within = 0.0;
    }
    let mut frame = (within + 1e-6).floor();
    let mut milli = ((within - frame) * 1000.0).round();
    if milli >= 1000.0 {
        milli = 0.0;
        frame += 1.0;
    }
    if frame >= fps.ceil() {
        frame = 0.0;
        secs += 1.0;
    }
    let s = secs as u64;
    format!(
        "{:02}:{:02}:{:02}:{:02}.{:03}",
        s / 3600,
        (s / 60) % 60,
        s % 60,
        frame as u64,
        milli as u64
    )
}

/// Writes Live Link Face's CSV: `Timecode,BlendShapeCount`, the 52 weights, the 9 angles at 0.
pub fn write_live_link_csv<W: Write>(
    frames: &ArkitFrames,
    fps: f64,
    mut out: W,
) -> std::io::Result<()> {
    writeln!(
        out,
        "Timecode,BlendShapeCount,{}",
        LIVE_LINK_COLUMNS.join(",")
    )?;
    let order: Vec<usize> = LIVE_LINK_COLUMNS[..N_ARKIT]
        .iter()
        .map(|n| index_of(n).expect("every Live Link weight column is an ARKit name"))
        .collect();
    for (t, w) in frames.times.iter().zip(&frames.weights) {
        write!(out, "{},{}", timecode(*t, fps), LIVE_LINK_COLUMNS.len())?;
        for &i in &order {
            write!(out, ",{:.6}", w[i])?;
        }
        for _ in N_ARKIT..LIVE_LINK_COLUMNS.len() {
            write!(out, ",0")?;
        }
        writeln!(out)?;
    }
    out.flush()
}

/// The JSON form: names in Apple's order, the frame rate, one weight array per frame, and
/// (when given) how well the weights reproduce the clone's face.
pub fn to_json(
    frames: &ArkitFrames,
    fps: f64,
    speaker: &str,
    reconstruction: Option<&Reconstruction>,
) -> serde_json::Value {
    let rows: Vec<serde_json::Value> = frames
        .times
        .iter()
        .zip(&frames.weights)
        .map(|(t, w)| {
            let w: Vec<f64> = w.iter().map(|x| (x * 1e6).round() / 1e6).collect();
            serde_json::json!({"time": (t * 1e6).round() / 1e6, "weights": w})
        })
        .collect();
    let mut doc = serde_json::json!({
        "format": "ARKit blendshape weights",
        "speaker": speaker,
        "fps": fps,
        "names": NAMES.to_vec(),
        "frames": rows,
    });
    if let Some(r) = reconstruction {
        doc["reconstruction"] = serde_json::to_value(r).unwrap_or(serde_json::Value::Null);
    }
    doc
}

/// How to read a Live Link Face CSV.
#[derive(Clone, Debug)]
pub struct ReadOptions {
    /// The frame rate the timecodes' frame numbers count in.
    pub fps: f64,
    /// Blendshape columns the file lacks are read as 0 instead of being an error.
    pub missing_as_zero: bool,
}

fn csv_error(path: &Path, line: usize, what: String) -> ArkitError {
    ArkitError::Csv {
        at: At::new(path, line),
        what,
    }
}

/// Seconds of a timecode `HH:MM:SS:FF[.fff]` (or `HH:MM:SS.sss`) at `fps`.
fn parse_timecode(text: &str, fps: f64) -> Result<f64, String> {
    let bad = || {
        format!(
            "`{text}` in column Timecode is not a timecode HH:MM:SS:FF.mmm (e.g. 00:00:01:12.000)"
        )
    };
    let parts: Vec<&str> = text.trim().split(':').collect();
    let num = |s: &str| -> Result<f64, String> {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(bad)
    };
    match parts.as_slice() {
        [h, m, s, f] => {
            let frame = num(f)?;
            if frame.floor() >= fps.ceil() {
                return Err(format!(
                    "the timecode `{text}` has frame {} but a second has {} frames at --fps {fps}; give the frame rate of the capture with --fps",
                    frame.floor(),
                    fps.ceil()
                ));
            }
            Ok(num(h)? * 3600.0 + num(m)? * 60.0 + num(s)?.floor() + frame / fps)
        }
        [h, m, s] => Ok(num(h)? * 3600.0 + num(m)? * 60.0 + num(s)?),
        _ => Err(bad()),
    }
}

/// Reads a Live Link Face CSV (the app's export, or any CSV with a `Timecode` column and ARKit
/// blendshape columns named in Apple's or Live Link's spelling); times start at 0.
pub fn read_live_link_csv(path: &Path, opts: &ReadOptions) -> Result<ArkitFrames, ArkitError> {
    let file = std::fs::File::open(path).map_err(|source| ArkitError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    read_live_link_from(path, std::io::BufReader::new(file), opts)
}

/// As [`read_live_link_csv`], from any reader (`path` names it in messages).
pub fn read_live_link_from<R: BufRead>(
    path: &Path,
    input: R,
    opts: &ReadOptions,
) -> Result<ArkitFrames, ArkitError> {
    let io = |source| ArkitError::Read {
        path: path.to_path_buf(),
        source,
    };
    let mut lines = input.lines();
    let head = lines.next().transpose().map_err(io)?.unwrap_or_default();
    let columns: Vec<String> = head
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let time_col = columns
        .iter()
        .position(|c| c.eq_ignore_ascii_case("timecode"))
        .ok_or_else(|| {
            csv_error(
                path,
                1,
                format!(
                    "the header has no column Timecode (found `{}`); expected Live Link Face's header Timecode,BlendShapeCount,EyeBlinkLeft,…",
                    head.chars().take(80).collect::<String>()
                ),
            )
        })?;
    let mut of_shape: BTreeMap<usize, usize> = BTreeMap::new();
    for (c, name) in columns.iter().enumerate() {
        if let Some(i) = index_of(name) {
            if of_shape.insert(i, c).is_some() {
                return Err(csv_error(
                    path,
                    1,
                    format!("the column {name} appears twice"),
                ));
            }
        }
    }
    if !opts.missing_as_zero {
        if let Some(i) = (0..N_ARKIT).find(|i| !of_shape.contains_key(i)) {
            let live = LIVE_LINK_COLUMNS
                .iter()
                .find(|c| index_of(c) == Some(i))
                .copied()
                .unwrap_or(NAMES[i]);
            return Err(csv_error(
                path,
                1,
                format!(
                    "the header has no column {live} ({} of ARKit's 52 blendshapes are there); give --missing-as-zero to read absent ones as 0",
                    of_shape.len()
                ),
            ));
        }
    }
    let mut times = Vec::new();
    let mut weights = Vec::new();
    for (k, line) in lines.enumerate() {
        let line_no = k + 2;
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != columns.len() {
            return Err(csv_error(
                path,
                line_no,
                format!(
                    "{} columns, but the header has {}",
                    fields.len(),
                    columns.len()
                ),
            ));
        }
        let t = parse_timecode(fields[time_col], opts.fps)
            .map_err(|what| csv_error(path, line_no, what))?;
        if let Some(&prev) = times.last() {
            if t <= prev {
                return Err(csv_error(
                    path,
                    line_no,
                    format!(
                        "the timecode {} is not after the previous row's; timecodes must increase",
                        fields[time_col]
                    ),
                ));
            }
        }
        let mut w = [0.0; N_ARKIT];
        for (&i, &c) in &of_shape {
            let text = fields[c];
            let v: f64 = text.parse().map_err(|_| {
                csv_error(
                    path,
                    line_no,
                    format!("`{text}` in column {} is not a number", columns[c]),
                )
            })?;
            if !v.is_finite() {
                return Err(csv_error(
                    path,
                    line_no,
                    format!("`{text}` in column {} is not a finite number", columns[c]),
                ));
            }
            // A little slack for writers that round or add noise (1e-3 outside [0, 1]).
            if !(-1e-3..=1.0 + 1e-3).contains(&v) {
                return Err(csv_error(
                    path,
                    line_no,
                    format!(
                        "the weight {v} in column {} is outside 0..1 (ARKit weights are from 0 to 1)",
                        columns[c]
                    ),
                ));
            }
            w[i] = v.clamp(0.0, 1.0);
        }
        times.push(t);
        weights.push(w);
    }
    if times.is_empty() {
        return Err(csv_error(path, 0, "no rows after the header".into()));
    }
    let t0 = times[0];
    for t in &mut times {
        *t -= t0;
    }
    Ok(ArkitFrames { times, weights })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_apples_52_and_live_link_has_them_all() {
        let mut sorted = NAMES.to_vec();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 52);
        for n in NAMES {
            assert_eq!(
                LIVE_LINK_COLUMNS[..52]
                    .iter()
                    .filter(|c| index_of(c) == Some(index_of(n).unwrap()))
                    .count(),
                1,
                "{n}"
            );
        }
        assert_eq!(index_of("JawOpen"), Some(17));
        assert_eq!(index_of("jawopen"), Some(17));
        assert_eq!(index_of("HeadYaw"), None);
    }

    #[test]
    fn generic_head_has_all_52_under_apples_names() {
        let dir = crate::model::clone::assets_dir().join("generic");
        let g = GenericHead::load(&dir).unwrap();
        for n in NAMES {
            assert!(g.mesh.parts.iter().any(|p| p.target(n).is_some()), "{n}");
        }
    }

    #[test]
    fn timecodes_round_trip() {
        for fps in [60.0, 30.0, 25.0, 29.97] {
            for k in [0u32, 1, 59, 60, 61, 3599, 3600 * 60 + 7] {
                let t = k as f64 / fps;
                let back = parse_timecode(&timecode(t, fps), fps).unwrap();
                assert!(
                    (back - t).abs() < 2e-3 / fps,
                    "{fps} {k}: {} → {back}",
                    timecode(t, fps)
                );
            }
        }
        assert_eq!(timecode(1.5, 60.0), "00:00:01:30.000");
        assert!(parse_timecode("00:00:01:45.000", 30.0)
            .unwrap_err()
            .contains("--fps"));
    }

    #[test]
    fn bounded_least_squares_matches_brute_force() {
        // Three columns in 4-space; the unbounded optimum is outside the box.
        let u = [
            [1.0, 0.2, 0.0],
            [0.0, 1.0, 0.5],
            [0.3, 0.0, 1.0],
            [0.1, 0.4, 0.2],
        ];
        let y = [2.0, -0.5, 0.4, 0.3];
        let n = 3;
        let mut g = vec![0.0; 9];
        let mut c = vec![0.0; 3];
        for r in 0..4 {
            for i in 0..n {
                c[i] += u[r][i] * y[r];
                for j in 0..n {
                    g[i * n + j] += u[r][i] * u[r][j];
                }
            }
        }
        let w = bounded_least_squares(n, &g, &c, &[true; 3]);
        let cost = |w: &[f64]| -> f64 {
            (0..4)
                .map(|r| ((0..n).map(|i| u[r][i] * w[i]).sum::<f64>() - y[r]).powi(2))
                .sum()
        };
        let best = cost(&w);
        let steps = 50;
        for a in 0..=steps {
            for b in 0..=steps {
                for d in 0..=steps {
                    let v = [
                        a as f64 / steps as f64,
                        b as f64 / steps as f64,
                        d as f64 / steps as f64,
                    ];
                    assert!(cost(&v) >= best - 1e-9, "{v:?} beats {w:?}");
                }
            }
        }
        assert!(w.iter().all(|x| (0.0..=1.0).contains(x)));
        assert_eq!(w[0], 1.0, "{w:?}");
    }

    #[test]
    fn jacobians_of_a_similarity_are_exact() {
        // A tetrahedron rotated about z by 30°, scaled by 1.2 and moved.
        let src = [
            [0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [0.0, 10.0, 0.0],
            [0.0, 0.0, 10.0f32],
        ];
        let idx = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3];
        let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
        let m = [
            [1.2 * c, -1.2 * s, 0.0],
            [1.2 * s, 1.2 * c, 0.0],
            [0.0, 0.0, 1.2],
        ];
        let dst: Vec<[f32; 3]> = src
            .iter()
            .map(|p| {
                std::array::from_fn(|r| {
                    (m[r][0] * p[0] as f64 + m[r][1] * p[1] as f64 + m[r][2] * p[2] as f64) as f32
                        + 5.0
                })
            })
            .collect();
        for j in vertex_jacobians(&src, &dst, &idx) {
            for r in 0..3 {
                for k in 0..3 {
                    assert!((j[r][k] - m[r][k]).abs() < 1e-5, "{j:?}");
                }
            }
        }
    }

    fn csv(text: &str, missing: bool) -> Result<ArkitFrames, ArkitError> {
        read_live_link_from(
            Path::new("take.csv"),
            text.as_bytes(),
            &ReadOptions {
                fps: 60.0,
                missing_as_zero: missing,
            },
        )
    }

    #[test]
    fn live_link_csv_round_trips() {
        let mut w = [0.0; N_ARKIT];
        w[17] = 0.5;
        w[15] = 0.25;
        w[22] = 1.0;
        let frames = ArkitFrames {
            times: vec![0.0, 1.0 / 60.0, 2.0 / 60.0],
            weights: vec![[0.0; N_ARKIT], w, w],
        };
        let mut bytes = Vec::new();
        write_live_link_csv(&frames, 60.0, &mut bytes).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        assert!(
            text.starts_with("Timecode,BlendShapeCount,EyeBlinkLeft,"),
            "{text}"
        );
        let back = csv(&text, false).unwrap();
        assert_eq!(back.weights.len(), 3);
        for (a, b) in back.times.iter().zip(&frames.times) {
            assert!((a - b).abs() < 1e-6);
        }
        assert_eq!(back.weights[1], w);
    }

    #[test]
    fn bad_csvs_say_where_and_what() {
        let err = csv("Time,JawOpen\n0,0.5\n", true).unwrap_err().to_string();
        assert!(
            err.starts_with("take.csv:1:") && err.contains("Timecode"),
            "{err}"
        );
        let err = csv(
            "Timecode,BlendShapeCount,JawOpen\n00:00:00:00.000,61,0.5\n",
            false,
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.starts_with("take.csv:1:") && err.contains("no column EyeBlinkLeft"),
            "{err}"
        );
        let good = "Timecode,BlendShapeCount,JawOpen\n00:00:00:00.000,61,0.5\n";
        assert_eq!(csv(good, true).unwrap().weights[0][17], 0.5);
        let err = csv(&format!("{good}00:00:00:01.000,61,NaN\n"), true)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("take.csv:3:") && err.contains("JawOpen") && err.contains("finite"),
            "{err}"
        );
        let err = csv(&format!("{good}00:00:00:01.000,61,1.7\n"), true)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("take.csv:3:") && err.contains("outside 0..1"),
            "{err}"
        );
        let err = csv(&format!("{good}00:00:00:01.000,61\n"), true)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("take.csv:3:") && err.contains("columns"),
            "{err}"
        );
        let err = csv(&format!("{good}00:00:00:00.000,61,0.2\n"), true)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("take.csv:3:") && err.contains("increase"),
            "{err}"
        );
        let err = csv(&format!("{good}yesterday,61,0.2\n"), true)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("take.csv:3:") && err.contains("timecode"),
            "{err}"
        );
    }
}
