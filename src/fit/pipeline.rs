//! The whole fit, step by step: session → aligned markers → guided PCA → neutral match
//! (for each `rw`, the last one kept) → configuration meshes → regression → appearance → clone
//! directory and report.
//!
//! *Length.* About 820 lines: the fit's steps in the order they run, each a function of its own;
//! the stages they call live in the sibling modules.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use image::RgbaImage;

use super::align::{align, Aligned, Group};
use super::appearance::{build_appearance, AppearanceInput, ConfigurationImage};
use super::articulate::{configuration_meshes, regress, regression_operator, Anchor, SkinField};
use super::gpca::{guided_pca, GuidedPca, Subset};
use super::matching::prior::{fit_prior, Prior, PriorOptions};
use super::matching::{
    match_mesh, Fleshpoint, MatchInput, MatchIteration, MatchOptions, MatchResult, Pair, Projection,
};
use super::report::{ConfigurationFit, Report};
use crate::model::clone::CloneTextures;
use crate::model::generic::GenericHead;
use crate::model::mesh::{MeshSet, MorphTarget, Part};
use crate::model::speaker::{ranges_of, targets_of, Provenance, SpeakerFile};
use crate::model::write_glb;
use crate::params::{Params, NAMES, N_PARAMS};
use crate::phonetics::targets::complete;
use crate::session::Session;

/// A part's linear model: the vertices at `a = 0` and one slope per parameter.
type PartModel = (Vec<[f64; 3]>, Vec<Vec<[f64; 3]>>);

/// How to fit.
#[derive(Clone, Debug)]
pub struct FitOptions {
    pub generic: PathBuf,
    /// The `rw` of each neutral match, in order; the last is the one the clone uses.
    pub rw: Vec<f64>,
    /// μ of the configurations' skin field.
    pub smooth: f64,
    pub texture_size: u32,
    /// Take the photos' lighting out of the textures (and keep a configuration's own colour only
    /// where its skin strains).
    pub remove_lighting: bool,
    /// Shape the generic head by its anatomy targets (`anatomy.glb` beside `head.glb`) before
    /// the octree matching. On by default: it halves the error of the feature points that no
    /// marker names and carries the shape between sparse beads. Off, the octree starts from the
    /// generic head itself (the better start only where the speaker's shape is far outside what
    /// the targets span).
    pub shape_prior: bool,
    pub truth: Option<PathBuf>,
    /// Where the report will be written (recorded in `speaker.ron`).
    pub report_path: Option<PathBuf>,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            generic: crate::model::clone::assets_dir().join("generic"),
            rw: vec![0.0, 10.0, 1.0],
            smooth: 1.0,
            texture_size: 1024,
            remove_lighting: true,
            shape_prior: true,
            truth: None,
            report_path: None,
        }
    }
}

/// Why a fit failed.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error(transparent)]
    Session(#[from] crate::session::SessionError),
    #[error(transparent)]
    Align(#[from] super::align::AlignError),
    #[error("{path}: {source}")]
    Gpca {
        path: PathBuf,
        source: super::gpca::GpcaError,
    },
    #[error(transparent)]
    Generic(#[from] crate::model::generic::GenericError),
    #[error("matching the generic head onto {path}: {why}")]
    Match { path: PathBuf, why: String },
    #[error("{path}: {what}")]
    Session2 { path: PathBuf, what: String },
    #[error(transparent)]
    Articulate(#[from] super::articulate::ArticulateError),
    #[error("appearance: {0}")]
    Appearance(String),
    #[error(transparent)]
    Truth(#[from] super::truth::TruthError),
    #[error("cannot write {path}: {why}")]
    Write { path: PathBuf, why: String },
    #[error("cannot read {path}: {why}")]
    Read { path: PathBuf, why: String },
}

/// A stage of the fit, for progress reports.
pub enum Progress<'a> {
    Stage(&'a str),
    Match(&'a MatchIteration),
    Image(usize, usize),
}

/// What the fit produced besides the files.
pub struct Fitted {
    pub report: Report,
    pub clone_dir: PathBuf,
}

/// `session.ron` of a session directory (or the file itself).
pub fn session_file(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join("session.ron")
    } else {
        path.to_path_buf()
    }
}

fn subsets(al: &Aligned) -> Result<Vec<Subset>, String> {
    let n = al.labels.len();
    let cols = |ids: &[usize], axes: &[usize]| -> Vec<Vec<(usize, f64)>> {
        ids.iter()
            .flat_map(|&i| axes.iter().map(move |&x| vec![(3 * i + x, 1.0)]))
            .collect()
    };
    let dir = |ids: &[usize], f: &dyn Fn(usize) -> [f64; 3]| -> Vec<f64> {
        let mut d = vec![0.0; 3 * n];
        for &i in ids {
            let v = f(i);
            d[3 * i..3 * i + 3].copy_from_slice(&v);
        }
        d
    };
    let teeth = al.indices(|g| g == Group::LowerTeeth);
    let lips = al.indices(|g| g == Group::Lip);
    let throat = al.indices(|g| g == Group::Throat);
    if throat.is_empty() {
        return Err(
            "no `throat` bead is seen in every configuration, so the larynx cannot be estimated"
                .into(),
        );
    }
    // Upper and lower lip: above or below the lip markers' mean height in the neutral.
    let q0 = al.neutral_markers();
    let mid_y = lips.iter().map(|&i| q0[i][1]).sum::<f64>() / lips.len() as f64;
    let all3 = [0, 1, 2];
    // Lip opening is driven by the aperture alone; without it, the vertical lip residual's first
    // component is the raising of both lips, which moves more markers further.
    let upper = |i: usize| if q0[i][1] > mid_y { 1.0 } else { -1.0 };
    let aperture: Vec<(usize, f64)> = lips.iter().map(|&i| (3 * i + 1, upper(i))).collect();
    Ok(vec![
        Subset {
            variables: cols(&teeth, &all3),
            what: "the lower-teeth markers".into(),
            sign: dir(&teeth, &|_| [0.0, -1.0, 0.0]),
        },
        Subset {
            variables: cols(&teeth, &all3),
            what: "the lower-teeth markers".into(),
            sign: dir(&teeth, &|_| [0.0, 0.0, 1.0]),
        },
        Subset {
            variables: cols(&lips, &[2]),
            what: "the lip markers (forward)".into(),
            sign: dir(&lips, &|_| [0.0, 0.0, 1.0]),
        },
        Subset {
            variables: vec![aperture.clone()],
            what: "the lip aperture (upper-lip minus lower-lip heights)".into(),
            sign: dir(&lips, &|i| [0.0, upper(i), 0.0]),
        },
        Subset {
            variables: cols(&lips, &[1]),
            what: "the lip markers (vertical)".into(),
            sign: dir(&lips, &|_| [0.0, 1.0, 0.0]),
        },
        Subset {
            variables: cols(&throat, &[1]),
            what: "the throat beads".into(),
            sign: dir(&throat, &|_| [0.0, 1.0, 0.0]),
        },
    ])
}

/// The RMS distance of the lower-teeth markers from their centroid in the sagittal plane (mm)
/// below which the jaw's turn is not estimated from them.
pub const MIN_JAW_SPREAD_MM: f64 = 3.0;

/// The RMS distance of points (y, z) from their centroid (mm): how far a set of markers spreads
/// in the sagittal plane.
pub fn sagittal_spread(points: &[[f64; 2]]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let n = points.len() as f64;
    let c = centroid_2d(points);
    (points
        .iter()
        .map(|q| (q[0] - c[0]).powi(2) + (q[1] - c[1]).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}

/// The centroid of points in a plane.
fn centroid_2d(points: &[[f64; 2]]) -> [f64; 2] {
    let n = points.len() as f64;
    let s = points
        .iter()
        .fold([0.0, 0.0], |a, q| [a[0] + q[0], a[1] + q[1]]);
    [s[0] / n, s[1] / n]
}

/// Takes the jaw's arc out of the lower-teeth markers of `x` (configurations × 3·markers), so
/// that the guided PCA sees the rotation's tangent, as the linear model moves the teeth. The jaw
/// turns about its condyles: each configuration's lower-teeth markers are the neutral's turned
/// about the x axis through `pivot` and shifted (a rigid fit in the sagittal plane), and a
/// turn by θ moves a marker at r from the pivot by (R(θ) − I)·r, whose part beyond the tangent
/// θ·J·r grows with θ². Left in, that curvature would drive the jaw's advance at wide openings.
/// Each marker keeps what the rigid motion does not explain (noise, a loose marker). Nothing is
/// done unless the neutral's lower-teeth markers spread at least [`MIN_JAW_SPREAD_MM`] in the
/// sagittal plane: markers along the incisors' edge alone, one behind the other seen from the
/// side, cannot tell a turn from their noise.
fn linearise_jaw(x: &mut [Vec<f64>], teeth: &[usize], neutral: usize, pivot: [f64; 3]) {
    if teeth.len() < 2 {
        return;
    }
    let yz = |row: &[f64], i: usize| [row[3 * i + 1] - pivot[1], row[3 * i + 2] - pivot[2]];
    let rest: Vec<[f64; 2]> = teeth.iter().map(|&i| yz(&x[neutral], i)).collect();
    let c0 = centroid_2d(&rest);
    if sagittal_spread(&rest) < MIN_JAW_SPREAD_MM {
        return;
    }
    for row in x.iter_mut() {
        let now: Vec<[f64; 2]> = teeth.iter().map(|&i| yz(row, i)).collect();
        let c1 = centroid_2d(&now);
        // The rotation that best turns the neutral's centred markers onto these (2-D Procrustes).
        let (mut cross, mut dot) = (0.0, 0.0);
        for (q, p) in rest.iter().zip(&now) {
            let (a, b) = ([q[0] - c0[0], q[1] - c0[1]], [p[0] - c1[0], p[1] - c1[1]]);
            cross += a[0] * b[1] - a[1] * b[0];
            dot += a[0] * b[0] + a[1] * b[1];
        }
        let theta = cross.atan2(dot);
        let (sin, cos) = theta.sin_cos();
        for (&i, q) in teeth.iter().zip(&rest) {
            // (R(θ) − I − θJ)·r, with J·(y, z) = (−z, y) as the rotation's tangent.
            let turned = [cos * q[0] - sin * q[1], sin * q[0] + cos * q[1]];
            let tangent = [q[0] - theta * q[1], q[1] + theta * q[0]];
            row[3 * i + 1] -= turned[0] - tangent[0];
            row[3 * i + 2] -= turned[1] - tangent[1];
        }
    }
}

/// Lip fleshpoints anchored on their own lip. Where the neutral rests with the lips closed, a
/// marker on one lip may lie closest to the other lip's surface; anchored there, it would drag
/// the wrong lip when the mouth opens. A marker's lip is told by how it moves: in the
/// configuration where the lower teeth drop most, a lower-lip marker drops with them and an
/// upper-lip marker does not. A marker anchored on the other lip is projected again onto its
/// own lip's triangles
/// ([`MouthRig::lip_sides_along`](crate::model::mouth::MouthRig::lip_sides_along) on the
/// generic head).
fn lip_sided(
    al: &Aligned,
    generic: &GenericHead,
    si: usize,
    neutral: &[[f64; 3]],
    mut anchors: Vec<Anchor>,
) -> Vec<Anchor> {
    use crate::model::mouth::{closest_on_triangle, MouthRig};
    let Ok(rig) = MouthRig::find_in(&generic.mesh, &generic.file.feature_points) else {
        return anchors;
    };
    let skin = &generic.mesh.parts[si];
    let sides = rig.lip_sides_along(&skin.positions, &skin.indices, &rig.pairs);
    let teeth = al.indices(|g| g == Group::LowerTeeth);
    if teeth.is_empty() {
        return anchors;
    }
    let q0 = al.neutral_markers();
    let drop = |c: &super::align::AlignedConfiguration, i: usize| c.markers[i][1] - q0[i][1];
    let Some(open) = al.configurations.iter().min_by(|a, b| {
        let ma: f64 = teeth.iter().map(|&i| drop(a, i)).sum();
        let mb: f64 = teeth.iter().map(|&i| drop(b, i)).sum();
        ma.total_cmp(&mb)
    }) else {
        return anchors;
    };
    let teeth_drop = teeth.iter().map(|&i| drop(open, i)).sum::<f64>() / teeth.len() as f64;
    if teeth_drop > -2.0 {
        return anchors;
    }
    let tri_side = |t: usize| -> i8 {
        let s: i32 = skin.indices[3 * t..3 * t + 3]
            .iter()
            .map(|&v| sides[v as usize] as i32)
            .sum();
        s.signum() as i8
    };
    for a in &mut anchors {
        let side = tri_side(a.triangle as usize);
        if side == 0 {
            continue;
        }
        let own = if drop(open, a.marker) < 0.5 * teeth_drop {
            -1
        } else {
            1
        };
        if own == side {
            continue;
        }
        let p = q0[a.marker];
        let best = (0..skin.indices.len() / 3)
            .filter(|&t| tri_side(t) == own)
            .map(|t| {
                let v = &skin.indices[3 * t..3 * t + 3];
                let (q, w) = closest_on_triangle(
                    p,
                    neutral[v[0] as usize],
                    neutral[v[1] as usize],
                    neutral[v[2] as usize],
                );
                let d: f64 = (0..3).map(|k| (q[k] - p[k]).powi(2)).sum();
                (d, t, w)
            })
            .min_by(|x, y| x.0.total_cmp(&y.0));
        if let Some((_, t, w)) = best {
            a.triangle = t as u32;
            a.barycentric = w;
        }
    }
    anchors
}

/// Per fleshpoint, the step from its bead's centre to the surface point under it: `radius`
/// inward along the normal of the surface that a first match (with `rw`) puts through the
/// centres. The same step serves every configuration (a bead turns little with the skin).
fn behind_beads(input: &MatchInput, radii: &[f64], rw: f64) -> Result<Vec<[f64; 3]>, String> {
    let options = MatchOptions {
        rw,
        ..MatchOptions::default()
    };
    let first = match_mesh(input, &options, &mut |_| {}).map_err(|e| e.to_string())?;
    let normals: Vec<Vec<[f32; 3]>> = first
        .positions
        .iter()
        .zip(&input.mesh.parts)
        .map(|(p, part)| Part::compute_normals(&f32s(p), &part.indices))
        .collect();
    Ok(first
        .projections
        .iter()
        .zip(radii)
        .map(|(pr, &r)| {
            if r == 0.0 {
                return [0.0; 3];
            }
            let part = &input.mesh.parts[pr.part];
            let t = &part.indices[3 * pr.triangle as usize..3 * pr.triangle as usize + 3];
            let mut n = [0.0f64; 3];
            for (k, &v) in t.iter().enumerate() {
                for x in 0..3 {
                    n[x] += pr.barycentric[k] * normals[pr.part][v as usize][x] as f64;
                }
            }
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if len < 1e-9 {
                return [0.0; 3];
            }
            n.map(|c| -r * c / len)
        })
        .collect())
}

fn f32s(p: &[[f64; 3]]) -> Vec<[f32; 3]> {
    p.iter().map(|v| v.map(|c| c as f32)).collect()
}

/// The index of the generic head's part called `name`.
fn part_of(generic: &GenericHead, name: &str) -> Option<usize> {
    generic.mesh.parts.iter().position(|p| p.name == name)
}

/// The neutral match's input: every aligned marker of the neutral as a fleshpoint on its part
/// (upper teeth, lower teeth, else skin), and a pair for every session feature point the generic
/// head also names. Also the paired generic vertices and the skin's part index.
fn match_input<'g>(
    generic: &'g GenericHead,
    al: &Aligned,
    session_path: &Path,
    generic_dir: &Path,
) -> Result<(MatchInput<'g>, Vec<u32>, usize), FitError> {
    let part_index = |name: &str| part_of(generic, name);
    let (Some(si), Some(ui), Some(li)) = (
        part_index("skin"),
        part_index("upper_teeth"),
        part_index("lower_teeth"),
    ) else {
        return Err(FitError::Session2 {
            path: generic_dir.join("head.glb"),
            what: "needs the parts skin, upper_teeth and lower_teeth".into(),
        });
    };
    let q0 = al.neutral_markers();
    let fleshpoints: Vec<Fleshpoint> = (0..al.labels.len())
        .map(|i| Fleshpoint {
            position: q0[i],
            part: match al.groups[i] {
                Group::UpperTeeth => ui,
                Group::LowerTeeth => li,
                _ => si,
            },
        })
        .collect();
    let mut unknown_fdp = Vec::new();
    let pairs: Vec<Pair> = al
        .feature_points
        .iter()
        .filter_map(|(fdp, m)| match generic.file.feature_points.get(fdp) {
            Some(&v) if al.groups[*m].on_skin() => Some(Pair {
                fleshpoint: *m,
                part: si,
                vertex: v,
            }),
            _ => {
                unknown_fdp.push(fdp.clone());
                None
            }
        })
        .collect();
    if !unknown_fdp.is_empty() {
        log::warn!(
            "{}: feature points the generic head lacks (or not on the skin) are not paired: {}",
            session_path.display(),
            unknown_fdp.join(", ")
        );
    }
    if pairs.len() < 3 {
        return Err(FitError::Session2 {
            path: session_path.to_path_buf(),
            what: format!(
                "pairs {} feature point{} with the generic head's FDPs; the initial alignment needs at least 3 (`feature_points`, e.g. (\"2.1\", \"B012\"))",
                pairs.len(),
                if pairs.len() == 1 { "" } else { "s" }
            ),
        });
    }
    let paired: Vec<u32> = pairs.iter().map(|p| p.vertex).collect();
    let input = MatchInput {
        mesh: &generic.mesh,
        fleshpoints,
        pairs,
    };
    Ok((input, paired, si))
}

/// The clone's parts regressed on the parameters: the skin and the parts that follow the jaw
/// get `P = M + A·a` over the configuration meshes (`op`, the regression operator), the static
/// parts (upper teeth, eyes) keep their matched neutral and no targets. Also each part's model.
fn regress_clone(
    generic: &MeshSet,
    neutral_pos: &[Vec<[f64; 3]>],
    meshes: &[Vec<Vec<[f64; 3]>>],
    op: &[[f64; 7]],
    si: usize,
    jaw_parts: &[usize],
) -> (MeshSet, Vec<PartModel>) {
    let mut clone = generic.clone();
    let mut models: Vec<PartModel> = Vec::new();
    for (pi, part) in clone.parts.iter_mut().enumerate() {
        let moving = pi == si || jaw_parts.contains(&pi);
        // Static parts (upper teeth, eyes) keep their matched neutral exactly and no targets.
        let (base, slopes) = if moving {
            regress(meshes, pi, op)
        } else {
            let n = neutral_pos[pi].len();
            (neutral_pos[pi].clone(), vec![vec![[0.0; 3]; n]; N_PARAMS])
        };
        part.positions = f32s(&base);
        part.normals = Part::compute_normals(&part.positions, &part.indices);
        part.targets = if moving {
            NAMES
                .iter()
                .zip(&slopes)
                .map(|(name, d)| MorphTarget {
                    name: name.to_string(),
                    deltas: f32s(d),
                })
                .collect()
        } else {
            Vec::new()
        };
        models.push((base, slopes));
    }
    (clone, models)
}

/// Each configuration's markers against their points on the clone at its parameters.
fn configuration_fits(
    al: &Aligned,
    scores: &[Params],
    projections: &[Projection],
    mesh: &MeshSet,
    models: &[PartModel],
) -> BTreeMap<String, ConfigurationFit> {
    let mut configurations = BTreeMap::new();
    for (c, conf) in al.configurations.iter().enumerate() {
        let a = scores[c];
        let mut ss = 0.0;
        for (i, pr) in projections.iter().enumerate() {
            let part = &mesh.parts[pr.part];
            let t = &part.indices[3 * pr.triangle as usize..3 * pr.triangle as usize + 3];
            let (base, slopes) = &models[pr.part];
            let mut p = [0.0; 3];
            for (k, &v) in t.iter().enumerate() {
                let v = v as usize;
                let mut q = base[v];
                for (j, s) in slopes.iter().enumerate() {
                    for x in 0..3 {
                        q[x] += a[j] * s[v][x];
                    }
                }
                for x in 0..3 {
                    p[x] += pr.barycentric[k] * q[x];
                }
            }
            let m = conf.markers[i];
            ss += (0..3).map(|x| (p[x] - m[x]).powi(2)).sum::<f64>();
        }
        configurations.insert(
            conf.label.clone(),
            ConfigurationFit {
                frame: conf.frame,
                params: a,
                rms_mm: (ss / projections.len() as f64).sqrt(),
            },
        );
    }
    configurations
}

/// What the clone's textures come from: the appearance model of the configurations that have a
/// photo or texture (their matched meshes, the session's camera), or flat textures, with a
/// warning, when none has. The textures, the blend matrix and the report's appearance entry.
#[allow(clippy::too_many_arguments)]
fn appearance_of(
    al: &Aligned,
    scores: &[Params],
    generic: &GenericHead,
    neutral_skin_pos: &[[f64; 3]],
    meshes: &[Vec<Vec<[f64; 3]>>],
    si: usize,
    session: &Session,
    session_path: &Path,
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<(CloneTextures, [[f64; 7]; 3], serde_json::Value), FitError> {
    let images: Vec<Option<RgbaImage>> = al
        .configurations
        .iter()
        .map(|c| match &c.texture {
            Some(p) => image::open(p)
                .map(|i| Some(i.to_rgba8()))
                .map_err(|e| FitError::Read {
                    path: p.clone(),
                    why: e.to_string(),
                }),
            None => Ok(None),
        })
        .collect::<Result<_, _>>()?;
    let with_image: Vec<usize> = (0..images.len()).filter(|&c| images[c].is_some()).collect();
    Ok(if with_image.is_empty() {
        log::warn!(
            "{}: no configuration has a photo or texture, so the clone's textures are flat",
            session_path.display()
        );
        let flat = RgbaImage::from_pixel(
            opts.texture_size,
            opts.texture_size,
            image::Rgba([200, 160, 140, 255]),
        );
        (
            CloneTextures {
                neutral: flat.clone(),
                u: flat.clone(),
                a: flat.clone(),
                i: flat,
            },
            [[0.0; 7]; 3],
            serde_json::json!({"none": "the session has no photos or textures"}),
        )
    } else {
        progress(Progress::Stage("appearance"));
        let occluders: Vec<(&[u32], usize)> = generic
            .mesh
            .parts
            .iter()
            .enumerate()
            .filter(|(pi, _)| *pi != si)
            .map(|(pi, p)| (p.indices.as_slice(), pi))
            .collect();
        // A photo was taken where the head stood in its frame, by a camera calibrated in the
        // lab: each configuration's matched meshes go back to the lab's coordinates through
        // that frame's head pose (shape-free textures need no camera, and no pose).
        let posed: Vec<Vec<Vec<[f64; 3]>>> = with_image
            .iter()
            .map(|&c| match session.camera {
                Some(_) => {
                    let pose = al.to_lab(c);
                    meshes[c]
                        .iter()
                        .map(|part| part.iter().map(|&p| pose.apply(p)).collect())
                        .collect()
                }
                None => meshes[c].clone(),
            })
            .collect();
        let configs: Vec<ConfigurationImage> = with_image
            .iter()
            .zip(&posed)
            .map(|(&c, mesh)| ConfigurationImage {
                label: &al.configurations[c].label,
                params: scores[c],
                skin_positions: &mesh[si],
                other_positions: occluders
                    .iter()
                    .map(|(_, pi)| mesh[*pi].as_slice())
                    .collect(),
                image: images[c].as_ref().expect("filtered"),
            })
            .collect();
        let mut neutral_skin = generic.mesh.parts[si].clone();
        neutral_skin.positions = f32s(neutral_skin_pos);
        // The generic head's UV-space lip mask, for the lip-region errors (optional).
        let lip_mask = image::open(opts.generic.join("masks/lips.png"))
            .ok()
            .map(|m| m.to_luma8());
        // How deep inside the mouth each skin vertex lies, from the neutral's own geometry.
        let inside_mouth = crate::render::cavity::cavity_factors(&crate::model::MeshSet {
            parts: vec![neutral_skin.clone()],
        });
        let input = AppearanceInput {
            inside_mouth: Some(&inside_mouth),
            lip_mask: lip_mask.as_ref(),
            skin: &neutral_skin,
            occluders: occluders.clone(),
            configurations: configs,
            camera: session.camera.as_ref(),
            texture_size: opts.texture_size,
            remove_lighting: opts.remove_lighting,
        };
        let model = build_appearance(&input, &mut |i, n| progress(Progress::Image(i, n)))
            .map_err(|e| FitError::Appearance(e.to_string()))?;
        let rep = serde_json::to_value(&model.report).unwrap_or(serde_json::Value::Null);
        (model.textures, model.blend, rep)
    })
}

/// Runs the fit of the session at `session_path` into the clone directory `out`.
pub fn fit(
    session_path: &Path,
    out: &Path,
    opts: &FitOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Fitted, FitError> {
    let start = Instant::now();
    let mut stages: BTreeMap<String, f64> = BTreeMap::new();
    let mut lap = Instant::now();
    let mut stage = |name: &str, lap: &mut Instant| {
        stages.insert(name.to_string(), lap.elapsed().as_secs_f64());
        *lap = Instant::now();
    };
    let session_path = session_file(session_path);
    progress(Progress::Stage("reading the session"));
    let session = Session::load(&session_path)?;
    let data = session.load_markers(&session_path)?;
    let mut al = align(&session, &data, &session_path)?;
    stage("align", &mut lap);

    progress(Progress::Stage("guided PCA"));
    let generic = GenericHead::load(&opts.generic)?;
    let sub = subsets(&al).map_err(|what| FitError::Session2 {
        path: session_path.clone(),
        what,
    })?;
    let mut x: Vec<Vec<f64>> = al
        .configurations
        .iter()
        .map(|c| c.markers.iter().flatten().copied().collect())
        .collect();
    linearise_jaw(
        &mut x,
        &al.indices(|g| g == Group::LowerTeeth),
        al.neutral,
        generic.file.jaw_pivot,
    );
    let gp: GuidedPca = guided_pca(&x, &sub, al.neutral).map_err(|source| FitError::Gpca {
        path: session_path.clone(),
        source,
    })?;
    stage("guided_pca", &mut lap);

    // The neutral match.
    let (mut input, paired, si) = match_input(&generic, &al, &session_path, &opts.generic)?;
    let part_index = |name: &str| part_of(&generic, name);
    let mut history = Vec::new();
    let mut table1 = Vec::new();
    let mut matched: Option<MatchResult> = None;
    let rws = if opts.rw.is_empty() {
        vec![1.0]
    } else {
        opts.rw.clone()
    };
    let match_error = |why: String| FitError::Match {
        path: session_path.clone(),
        why,
    };
    let basis = if opts.shape_prior {
        let path = opts.generic.join("anatomy.glb");
        Some(crate::model::read_glb(&path).map_err(|e| {
            match_error(format!(
                "{e} (fit --no-shape-prior matches without the anatomy targets)"
            ))
        })?)
    } else {
        None
    };
    let prior_options = PriorOptions {
        rw: rws[rws.len() - 1],
        // The lip contour's markers say how the lips rest (parted or closed), a posture and not
        // anatomy: fitted by the targets, the generic head's parted lips would be closed by
        // reshaping them, and the default speaker's upper lip hung into the open mouth at [a].
        left_out: al.indices(|g| g == Group::Lip),
        ..PriorOptions::default()
    };
    let shape = |input: &MatchInput,
                 progress: &mut dyn FnMut(Progress)|
     -> Result<Option<Prior>, FitError> {
        let Some(basis) = &basis else {
            return Ok(None);
        };
        progress(Progress::Stage(
            "shaping the generic head by its anatomy targets",
        ));
        fit_prior(input, basis, &prior_options)
            .map(Some)
            .map_err(|e| match_error(e.to_string()))
    };
    let mut prior = shape(&input, progress)?;
    // The truth is scored against the markers as recorded (bead centres).
    let recorded = al.clone();
    let radii: Vec<f64> = al.labels.iter().map(|l| session.radius_of(l)).collect();
    if radii.iter().any(|&r| r > 0.0) {
        progress(Progress::Stage(
            "placing the surface behind the bead centres",
        ));
        let mut through_centres = input.clone();
        if let Some(p) = &prior {
            through_centres.mesh = &p.mesh;
        }
        let shifts =
            behind_beads(&through_centres, &radii, rws[rws.len() - 1]).map_err(match_error)?;
        for conf in al.configurations.iter_mut() {
            for (m, d) in conf.markers.iter_mut().zip(&shifts) {
                for k in 0..3 {
                    m[k] += d[k];
                }
            }
        }
        for (f, p) in input.fleshpoints.iter_mut().zip(al.neutral_markers()) {
            f.position = *p;
        }
        stage("bead_radius", &mut lap);
        // Shaped again, on the skin behind the beads.
        prior = shape(&input, progress)?;
    }
    if let Some(p) = &prior {
        input.mesh = &p.mesh;
        stage("shape_prior", &mut lap);
    }
    for &rw in &rws {
        progress(Progress::Stage(&format!(
            "matching the generic head (rw = {rw})"
        )));
        let options = MatchOptions {
            rw,
            ..MatchOptions::default()
        };
        let r =
            match_mesh(&input, &options, &mut |it| progress(Progress::Match(it))).map_err(|e| {
                FitError::Match {
                    path: session_path.clone(),
                    why: e.to_string(),
                }
            })?;
        history.extend(r.history.iter().cloned());
        if let Some(last) = r.history.last() {
            table1.push(*last);
        }
        matched = Some(r);
    }
    let matched = matched.expect("at least one rw");
    stage("neutral_match", &mut lap);

    // Configurations.
    progress(Progress::Stage("matching the configurations"));
    let neutral_pos = &matched.positions;
    let anchors: Vec<Anchor> = matched
        .projections
        .iter()
        .enumerate()
        .filter(|(_, p)| p.part == si)
        .map(|(i, p)| Anchor {
            marker: i,
            triangle: p.triangle,
            barycentric: p.barycentric,
        })
        .collect();
    let skin_part = &generic.mesh.parts[si];
    let anchors = lip_sided(&al, &generic, si, &neutral_pos[si], anchors);
    let field = SkinField::new(&neutral_pos[si], &skin_part.indices, anchors, opts.smooth)?;
    let jaw_parts: Vec<usize> = ["lower_teeth", "tongue"]
        .iter()
        .filter_map(|n| part_index(n))
        .collect();
    let markers: Vec<Vec<[f64; 3]>> = al
        .configurations
        .iter()
        .map(|c| c.markers.clone())
        .collect();
    let labels: Vec<String> = al.configurations.iter().map(|c| c.label.clone()).collect();
    let teeth = al.indices(|g| g == Group::LowerTeeth);
    let meshes = configuration_meshes(
        neutral_pos,
        si,
        &jaw_parts,
        &field,
        &markers,
        &labels,
        al.neutral,
        &teeth,
    )?;
    stage("configurations", &mut lap);

    // Regression.
    progress(Progress::Stage("regressing the vertices on the parameters"));
    let op = regression_operator(&gp.scores)?;
    let (clone, models) = regress_clone(&generic.mesh, neutral_pos, &meshes, &op, si, &jaw_parts);
    let configurations = configuration_fits(
        &al,
        &gp.scores,
        &matched.projections,
        &generic.mesh,
        &models,
    );
    stage("regression", &mut lap);

    let (textures, blend, appearance) = appearance_of(
        &al,
        &gp.scores,
        &generic,
        &neutral_pos[si],
        &meshes,
        si,
        &session,
        &session_path,
        opts,
        progress,
    )?;
    stage("appearance", &mut lap);

    // speaker.ron.
    let mut targets = targets_of(&labels, &gp.scores);
    complete(&mut targets);
    let mut file = SpeakerFile {
        name: session.speaker.clone(),
        ranges: ranges_of(&gp.scores),
        texture_blend: blend,
        targets,
        coarticulation: None,
        feature_points: generic.file.feature_points.clone(),
        fapu: None,
        provenance: Provenance::Fitted {
            session: session_path.display().to_string(),
            report: opts.report_path.as_ref().map(|p| p.display().to_string()),
        },
    };
    // FAPU measured on the clone's own neutral (the generic head's would be another face's).
    file.fapu = clone
        .part(crate::model::clone::SKIN)
        .and_then(|skin| crate::mpeg4::map::measure_fapu(&file, skin, out).ok())
        .or(Some(generic.file.fapu));
    write_clone(out, &clone, &textures, &file)?;
    // The generic head's ARKit targets, carried over through the neutral match (arkit.glb).
    crate::interop::arkit::write_transfer(out, &generic, &clone).map_err(|e| FitError::Write {
        path: out.join(crate::interop::arkit::FILE),
        why: e.to_string(),
    })?;
    stage("write", &mut lap);

    let truth = match &opts.truth {
        Some(dir) => {
            progress(Progress::Stage("scoring against the truth"));
            let (base, slopes) = &models[si];
            let fitted = super::truth::Fitted {
                aligned: &recorded,
                neutral_skin: &neutral_pos[si],
                skin_base: base,
                skin_slopes: slopes,
                skin_indices: &skin_part.indices,
                skin_part_name: &skin_part.name,
                feature_points: &generic.file.feature_points,
                paired_feature_points: &paired,
                params: &gp.scores,
                variance_explained: gp.variance_explained[N_PARAMS - 1],
                textures: &textures,
            };
            let s = super::truth::score(dir, &fitted)?;
            stage("truth", &mut lap);
            Some(s)
        }
        None => None,
    };
    let report = Report {
        speaker: session.speaker.clone(),
        session: session_path.display().to_string(),
        markers: al.labels.len(),
        configuration_count: al.configurations.len(),
        dropped_markers: al.dropped.clone(),
        head_motion_residual_mm: al
            .configurations
            .iter()
            .map(|c| c.skull_rms_mm)
            .fold(0.0, f64::max),
        variance_explained: gp.variance_explained,
        variance_per_component: gp.variance_per_component,
        neutral_match: history,
        shape_prior: prior.as_ref().map(|p| p.report.clone()),
        table1,
        configurations,
        appearance,
        stage_seconds: stages,
        total_seconds: start.elapsed().as_secs_f64(),
        truth,
    };
    Ok(Fitted {
        report,
        clone_dir: out.to_path_buf(),
    })
}

/// Writes `clone.glb`, `textures/*.png` and `speaker.ron` into `dir`.
pub fn write_clone(
    dir: &Path,
    mesh: &MeshSet,
    textures: &CloneTextures,
    file: &SpeakerFile,
) -> Result<(), FitError> {
    let werr = |path: PathBuf, why: String| FitError::Write { path, why };
    let tex = dir.join("textures");
    std::fs::create_dir_all(&tex).map_err(|e| werr(tex.clone(), e.to_string()))?;
    let glb = dir.join("clone.glb");
    write_glb(mesh, &glb).map_err(|e| werr(glb.clone(), e.to_string()))?;
    for (img, name) in textures.all().iter().zip(CloneTextures::NAMES) {
        let p = tex.join(format!("{name}.png"));
        img.save(&p).map_err(|e| werr(p.clone(), e.to_string()))?;
    }
    let sp = dir.join("speaker.ron");
    let cfg = ron::ser::PrettyConfig::new().depth_limit(3);
    let text =
        ron::ser::to_string_pretty(file, cfg).map_err(|e| werr(sp.clone(), e.to_string()))?;
    std::fs::write(&sp, text).map_err(|e| werr(sp.clone(), e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three markers on a jaw turned by `theta` about the x axis through `pivot` and shifted by
    /// `shift`, and one marker elsewhere that the jaw does not carry.
    fn jaw_row(theta: f64, shift: [f64; 2], pivot: [f64; 3]) -> Vec<f64> {
        let rest = [
            [1.0, -10.0, 5.0],
            [-12.0, -14.0, -10.0],
            [12.0, -13.0, -11.0],
        ];
        let mut row = Vec::new();
        for p in rest {
            let (y, z) = (p[1] - pivot[1], p[2] - pivot[2]);
            let (s, c) = theta.sin_cos();
            row.extend([
                p[0],
                pivot[1] + c * y - s * z + shift[0],
                pivot[2] + s * y + c * z + shift[1],
            ]);
        }
        row.extend([0.0, 30.0, 10.0 + theta]);
        row
    }

    #[test]
    fn the_jaws_arc_becomes_its_tangent() {
        let pivot = [0.0, 8.0, -87.0];
        let cases = [(0.0, [0.0, 0.0]), (0.25, [0.5, 2.0]), (-0.1, [-1.0, 0.3])];
        let mut x: Vec<Vec<f64>> = cases.iter().map(|&(t, s)| jaw_row(t, s, pivot)).collect();
        let original = x.clone();
        linearise_jaw(&mut x, &[0, 1, 2], 0, pivot);
        let rest = &original[0];
        for ((theta, shift), row) in cases.iter().zip(&x) {
            for i in 0..3 {
                let (y, z) = (rest[3 * i + 1] - pivot[1], rest[3 * i + 2] - pivot[2]);
                let tangent = [
                    rest[3 * i],
                    rest[3 * i + 1] - theta * z + shift[0],
                    rest[3 * i + 2] + theta * y + shift[1],
                ];
                for c in 0..3 {
                    assert!((row[3 * i + c] - tangent[c]).abs() < 1e-9, "{row:?}");
                }
            }
        }
        // The marker the jaw does not carry, and the neutral, are left as they were.
        for (a, b) in x.iter().zip(&original) {
            assert_eq!(a[9..], b[9..]);
        }
        assert_eq!(x[0], original[0]);
        // One lower-teeth marker cannot tell a turn from a shift.
        let mut one = original.clone();
        linearise_jaw(&mut one, &[0], 0, pivot);
        assert_eq!(one, original);
        // Nor can markers that lie one behind the other seen from the side (the second is the
        // first moved 20 mm across the mouth, and 1 mm down).
        let mut along: Vec<Vec<f64>> = original
            .iter()
            .map(|row| {
                let mut r = row[..6].to_vec();
                r[3] = row[0] + 20.0;
                r[4] = row[1] - 1.0;
                r[5] = row[2];
                r
            })
            .collect();
        let before = along.clone();
        linearise_jaw(&mut along, &[0, 1], 0, pivot);
        assert_eq!(along, before);
    }
}
