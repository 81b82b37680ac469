//! A shape prior before the octree: the generic head's anatomy targets (MakeHuman's modelling
//! targets: chin width, jaw drop, neck girth, lip volume…), weighted to meet the neutral
//! fleshpoints.
//!
//! The octree spline alone bends the generic head only where beads pull on it, smoothly and
//! along the surface's normal; between sparse beads, and along the surface everywhere, the
//! matched skin keeps the generic head's shape and its vertices' places. A feature point that no
//! marker names (an eye corner, the hairline) is off by the generic head's own offset. Anatomy
//! targets carry shape between the beads: a wider chin moves the whole chin, jaw angle included,
//! and the vertices with it. So the matching first finds the weights `c` of the `K` targets and
//! a pose `S` (rotation, translation, scale) that minimise
//!
//! ```text
//! E(c, S) = Σ_i (n_i·(S(v(x_i) + D(x_i)·c) − q_i))²  +  Rw Σ_j ‖S(v_j + D_j·c) − r_j‖²  +  λ‖c‖²
//! ```
//!
//! (`v + D·c` the shaped generic head at a fleshpoint's projection `x_i` or a paired vertex,
//! `n_i` the direction to the fleshpoint `q_i`, `r_j` a pair's fleshpoint), alternating a
//! linear least squares in `c` and a small pose step with re-projection, like the octree's
//! iterations. The pose is solved with the weights, not taken from the pairs alone: the pairs
//! sit on the lower face, and a scale chosen there would have head-size targets make up for it
//! at the skull. The ridge `λ` is a Gaussian prior on the weights (whose natural range
//! MakeHuman gives as 0..1; a target no marker sees stays at 0), chosen by cross-validation:
//! the value whose solution best predicts fleshpoints it was not fitted on. The octree then
//! matches the shaped head, so that its smoothness acts on what the anatomy could not say.
//! Fleshpoints can be left out of the prior (the fit leaves out the lip contour's, whose
//! parted or closed rest is a posture, not anatomy); the octree still matches them.

use glam::{DMat3, DQuat, DVec3};

use crate::linalg::rigid::Similarity;
use crate::linalg::solve_spd;
use crate::model::mesh::MeshSet;

use super::project::Surface;
use super::{MatchError, MatchInput};

/// Parameters of the shape prior.
#[derive(Clone, Debug, PartialEq)]
pub struct PriorOptions {
    /// Ridge `λ` on the target weights (mm² per unit weight²), the first round's and, unless
    /// cross-validation chooses another, every round's. Default 10.
    pub ridge: f64,
    /// Weight `Rw` of the feature-point pairs. Default 1.
    pub rw: f64,
    /// Rounds of solve and re-projection. Default 6.
    pub rounds: usize,
    /// Choose the ridge by cross-validation over the fleshpoints (after the first round),
    /// starting from `ridge`. Default true.
    pub choose_ridge: bool,
    /// Fleshpoints (indices into the input's) that the prior does not fit, nor the pairs on
    /// them.
    pub left_out: Vec<usize>,
}

impl Default for PriorOptions {
    fn default() -> Self {
        PriorOptions {
            ridge: 10.0,
            rw: 1.0,
            rounds: 6,
            choose_ridge: true,
            left_out: Vec::new(),
        }
    }
}

/// The generic head shaped by the anatomy targets.
#[derive(Clone, Debug)]
pub struct Prior {
    /// The generic head with every part moved by `D·c` (its own frame; no similarity applied).
    pub mesh: MeshSet,
    pub report: PriorReport,
}

/// What the fit report says of the prior.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PriorReport {
    /// The weights, by target name, largest first (only those above 0.01 in magnitude).
    pub weights: Vec<(String, f64)>,
    /// The fitted fleshpoints to the surface (mm, mean) after the similarity alone, and after
    /// the prior.
    pub before_mm: f64,
    pub after_mm: f64,
    /// Targets in the basis.
    pub targets: usize,
    /// The ridge used.
    pub ridge: f64,
    /// Each ridge tried and the mean squared residual (mm²) of the fleshpoints it was not
    /// fitted on (empty when the ridge was not chosen by cross-validation).
    pub cross_validation: Vec<(f64, f64)>,
}

/// Per part, per target: the target's deltas on that part, if the basis has them.
type Deltas<'b> = Vec<Vec<Option<&'b [[f32; 3]]>>>;

/// Every target's deltas on every part of `mesh` (`None` where the basis has no such part, no
/// such target, or another vertex count).
fn basis_deltas<'b>(mesh: &MeshSet, basis: &'b MeshSet) -> (Vec<String>, Deltas<'b>) {
    let mut names: Vec<String> = Vec::new();
    for p in &basis.parts {
        for t in &p.targets {
            if !names.contains(&t.name) {
                names.push(t.name.clone());
            }
        }
    }
    let deltas = mesh
        .parts
        .iter()
        .map(|part| {
            let b = basis
                .part(&part.name)
                .filter(|b| b.positions.len() == part.positions.len());
            names
                .iter()
                .map(|n| b.and_then(|b| b.target(n)).map(|t| t.deltas.as_slice()))
                .collect()
        })
        .collect();
    (names, deltas)
}

/// Positions of every part of `mesh` shaped by the weights `c`.
fn shaped(mesh: &MeshSet, deltas: &[Vec<Option<&[[f32; 3]]>>], c: &[f64]) -> Vec<Vec<[f64; 3]>> {
    mesh.parts
        .iter()
        .zip(deltas)
        .map(|(part, d)| {
            let mut p: Vec<[f64; 3]> = part.positions.iter().map(|v| v.map(f64::from)).collect();
            for (ck, dk) in c.iter().zip(d) {
                if let (Some(dk), true) = (dk, ck.abs() > 0.0) {
                    for (pv, dv) in p.iter_mut().zip(dk.iter()) {
                        for a in 0..3 {
                            pv[a] += ck * f64::from(dv[a]);
                        }
                    }
                }
            }
            p
        })
        .collect()
}

/// A ridge on the pose's seven unknowns that only keeps the system definite.
const POSE_RIDGE: f64 = 1e-9;

/// The ridges tried by cross-validation.
const RIDGES: [f64; 8] = [1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1e3, 1e4];

/// Folds of the cross-validation.
const FOLDS: usize = 5;

/// The ridge (of `ridges`) whose solution best predicts fleshpoints it was not fitted on:
/// `FOLDS`-fold cross-validation over the fleshpoints' rows (`held`, each a row of the system
/// `a·x = b` and its right-hand side; the pairs stay in every fold). Also the mean squared
/// held-out residual (mm²) of each ridge.
fn cross_validated_ridge(
    a: &[f64],
    b: &[[f64; 1]],
    held: &[(Vec<f64>, f64)],
    k: usize,
    ridges: &[f64],
) -> (f64, Vec<(f64, f64)>) {
    let m = b.len();
    let mut err = vec![0.0; ridges.len()];
    for fold in 0..FOLDS {
        let out: Vec<&(Vec<f64>, f64)> = held
            .iter()
            .enumerate()
            .filter(|(i, _)| (i * 7919) % FOLDS == fold)
            .map(|(_, r)| r)
            .collect();
        let mut af = a.to_vec();
        let mut bf: Vec<f64> = b.iter().map(|x| x[0]).collect();
        for (row, rhs) in &out {
            for i in 0..m {
                if row[i] == 0.0 {
                    continue;
                }
                bf[i] -= row[i] * rhs;
                for j in 0..m {
                    af[i * m + j] -= row[i] * row[j];
                }
            }
        }
        for (e, &lambda) in err.iter_mut().zip(ridges) {
            let mut sys = af.clone();
            for i in 0..m {
                sys[i * m + i] += if i < k { lambda } else { POSE_RIDGE };
            }
            let mut x: Vec<[f64; 1]> = bf.iter().map(|&v| [v]).collect();
            solve_spd::<1>(m, &sys, 0.0, &mut x);
            for (row, rhs) in &out {
                let r: f64 = row.iter().zip(&x).map(|(a, x)| a * x[0]).sum::<f64>() - rhs;
                *e += r * r;
            }
        }
    }
    let n = held.len().max(1) as f64;
    let table: Vec<(f64, f64)> = ridges.iter().zip(&err).map(|(&l, &e)| (l, e / n)).collect();
    let best = table
        .iter()
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map_or(ridges[0], |t| t.0);
    (best, table)
}

/// The small pose step `p ↦ e^σ·R(ω)·(p − centre) + centre + t`, `R(ω)` the rotation by `|ω|`
/// about `ω`.
fn about(centre: DVec3, omega: DVec3, t: DVec3, sigma: f64) -> Similarity {
    let r = DMat3::from_quat(DQuat::from_scaled_axis(omega));
    let step = Similarity {
        rotation: std::array::from_fn(|i| std::array::from_fn(|j| r.col(j)[i])),
        translation: [0.0; 3],
        scale: sigma.exp(),
    };
    let moved = DVec3::from(step.apply(centre.to_array()));
    Similarity {
        translation: (centre + t - moved).to_array(),
        ..step
    }
}

/// The weights of `basis`'s targets that best shape `input.mesh` onto the fleshpoints (see the
/// module's doc). The input must have passed the matching's checks.
pub fn fit_prior(
    input: &MatchInput,
    basis: &MeshSet,
    options: &PriorOptions,
) -> Result<Prior, MatchError> {
    super::check(input, &super::MatchOptions::default())?;
    let mesh = input.mesh;
    let (names, deltas) = basis_deltas(mesh, basis);
    let k = names.len();
    let mut c = vec![0.0; k];
    let mut before_mm = f64::NAN;
    let mut after_mm = f64::NAN;
    // The pose is solved with the weights (a rotation ω, a shift t and a log-scale σ about the
    // fleshpoints' centroid, unregularised), so that no target has to make up for a similarity
    // that the pairs alone chose.
    let m = k + 7;
    let centre: DVec3 = input
        .fleshpoints
        .iter()
        .map(|f| DVec3::from(f.position))
        .sum::<DVec3>()
        / input.fleshpoints.len().max(1) as f64;
    let start = shaped(mesh, &deltas, &c);
    let mut sim = super::pair_similarity(input, |p| start[p.part][p.vertex as usize])?;
    let mut ridge = options.ridge;
    let mut cv: Vec<(f64, f64)> = Vec::new();
    for round in 0..=options.rounds {
        let positions = shaped(mesh, &deltas, &c);
        let y: Vec<Vec<[f64; 3]>> = positions
            .iter()
            .map(|p| p.iter().map(|&v| sim.apply(v)).collect())
            .collect();
        let inv = sim.inverse();
        let mut a = vec![0.0; m * m];
        let mut b = vec![[0.0; 1]; m];
        let mut row = vec![0.0; m];
        let add = |row: &[f64], rhs: f64, w: f64, a: &mut [f64], b: &mut [[f64; 1]]| {
            for i in 0..m {
                if row[i] == 0.0 {
                    continue;
                }
                b[i][0] += w * row[i] * rhs;
                for j in 0..m {
                    a[i * m + j] += w * row[i] * row[j];
                }
            }
        };
        // The pose's columns for a residual along `n` at `x`.
        let pose_row = |row: &mut [f64], x: DVec3, n: DVec3| {
            let r = x - centre;
            row[k..k + 3].copy_from_slice(&r.cross(n).to_array());
            row[k + 3..k + 6].copy_from_slice(&n.to_array());
            row[k + 6] = n.dot(r);
        };
        let (mut sum, mut fitted) = (0.0, 0usize);
        // The fleshpoints' rows, kept for the cross-validation.
        let validate = round == 1 && options.choose_ridge;
        let mut held: Vec<(Vec<f64>, f64)> = Vec::new();
        let mut surfaces: Vec<Option<Surface>> = (0..mesh.parts.len()).map(|_| None).collect();
        for (fi, f) in input.fleshpoints.iter().enumerate() {
            if options.left_out.contains(&fi) {
                continue;
            }
            if surfaces[f.part].is_none() {
                surfaces[f.part] = Surface::new(&y[f.part], &mesh.parts[f.part].indices);
            }
            let Some(hit) = surfaces[f.part]
                .as_ref()
                .and_then(|s| s.project(f.position))
            else {
                continue;
            };
            sum += hit.distance;
            fitted += 1;
            if round == options.rounds {
                continue;
            }
            let tri = &mesh.parts[f.part].indices[3 * hit.triangle as usize..][..3];
            let corner = |i: usize| DVec3::from(y[f.part][tri[i] as usize]);
            let (q, point) = (DVec3::from(f.position), DVec3::from(hit.point));
            let n = (q - point).try_normalize().or_else(|| {
                (corner(1) - corner(0))
                    .cross(corner(2) - corner(0))
                    .try_normalize()
            });
            let Some(n) = n else { continue };
            // n·(s·R·D(x)·c) = s·(Rᵀn)·(D(x)·c): the similarity carries the deltas.
            let ns = DVec3::from(inv.rotate(n.to_array())) * sim.scale;
            for (kk, r) in row[..k].iter_mut().enumerate() {
                *r = deltas[f.part][kk].map_or(0.0, |d| {
                    let v: DVec3 = tri
                        .iter()
                        .zip(&hit.barycentric)
                        .map(|(&v, &w)| w * DVec3::from(d[v as usize].map(f64::from)))
                        .sum();
                    ns.dot(v)
                });
            }
            pose_row(&mut row, point, n);
            let current: f64 = row[..k].iter().zip(&c).map(|(r, ci)| r * ci).sum();
            let rhs = n.dot(q - point) + current;
            add(&row, rhs, 1.0, &mut a, &mut b);
            if validate {
                held.push((row.clone(), rhs));
            }
        }
        let mean = sum / fitted.max(1) as f64;
        if round == 0 {
            before_mm = mean;
        }
        after_mm = mean;
        if round == options.rounds || k == 0 {
            break;
        }
        if options.rw > 0.0 {
            for p in &input.pairs {
                if options.left_out.contains(&p.fleshpoint) {
                    continue;
                }
                let target = input.fleshpoints[p.fleshpoint].position;
                let at = y[p.part][p.vertex as usize];
                for axis in 0..3 {
                    let e = DVec3::AXES[axis];
                    let es = DVec3::from(inv.rotate(e.to_array())) * sim.scale;
                    for (kk, r) in row[..k].iter_mut().enumerate() {
                        *r = deltas[p.part][kk].map_or(0.0, |d| {
                            es.dot(DVec3::from(d[p.vertex as usize].map(f64::from)))
                        });
                    }
                    pose_row(&mut row, DVec3::from(at), e);
                    let current: f64 = row[..k].iter().zip(&c).map(|(r, ci)| r * ci).sum();
                    add(
                        &row,
                        target[axis] - at[axis] + current,
                        options.rw,
                        &mut a,
                        &mut b,
                    );
                }
            }
        }
        if validate {
            let (best, table) = cross_validated_ridge(&a, &b, &held, k, &RIDGES);
            ridge = best;
            cv = table;
        }
        for i in 0..m {
            a[i * m + i] += if i < k { ridge } else { POSE_RIDGE };
        }
        solve_spd::<1>(m, &a, 0.0, &mut b);
        for (ci, bi) in c.iter_mut().zip(&b) {
            *ci = bi[0];
        }
        let w = DVec3::new(b[k][0], b[k + 1][0], b[k + 2][0]);
        let t = DVec3::new(b[k + 3][0], b[k + 4][0], b[k + 5][0]);
        sim = sim.then(&about(centre, w, t, b[k + 6][0]));
    }
    let mut out = mesh.clone();
    for (part, p) in out.parts.iter_mut().zip(shaped(mesh, &deltas, &c)) {
        part.positions = p.iter().map(|v| v.map(|x| x as f32)).collect();
    }
    let mut weights: Vec<(String, f64)> = names
        .into_iter()
        .zip(c)
        .filter(|(_, w)| w.abs() > 0.01)
        .collect();
    weights.sort_by(|x, y| y.1.abs().total_cmp(&x.1.abs()));
    Ok(Prior {
        mesh: out,
        report: PriorReport {
            weights,
            before_mm,
            after_mm,
            targets: k,
            ridge,
            cross_validation: cv,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::matching::{Fleshpoint, Pair};
    use crate::model::mesh::{MorphTarget, Part};

    /// A curved sheet (a cylinder's patch, 21×21 vertices, 100 mm wide) and three targets
    /// along its normal: two bumps and a fold.
    fn sheet() -> (MeshSet, MeshSet) {
        let n = 21;
        let mut positions = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (u, v) = (i as f32 * 5.0 - 50.0, j as f32 * 5.0 - 50.0);
                positions.push([u, v, -u * u / 200.0]);
            }
        }
        let mut indices = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                indices.extend([
                    a,
                    a + 1,
                    a + n as u32,
                    a + 1,
                    a + n as u32 + 1,
                    a + n as u32,
                ]);
            }
        }
        let bump = |cx: f32, cy: f32| -> Vec<[f32; 3]> {
            positions
                .iter()
                .map(|p| {
                    let d2 = (p[0] - cx).powi(2) + (p[1] - cy).powi(2);
                    [0.0, 0.0, 4.0 * (-d2 / 400.0).exp()]
                })
                .collect()
        };
        let fold: Vec<[f32; 3]> = positions
            .iter()
            .map(|p| [0.0, 0.0, 3.0 * (p[1] / 50.0).powi(2)])
            .collect();
        let part = Part {
            name: "skin".into(),
            positions: positions.clone(),
            indices,
            ..Part::default()
        };
        let mut basis = part.clone();
        basis.targets = vec![
            MorphTarget {
                name: "bump-left".into(),
                deltas: bump(-20.0, 0.0),
            },
            MorphTarget {
                name: "bump-right".into(),
                deltas: bump(25.0, 10.0),
            },
            MorphTarget {
                name: "fold".into(),
                deltas: fold,
            },
        ];
        (
            MeshSet { parts: vec![part] },
            MeshSet { parts: vec![basis] },
        )
    }

    #[test]
    fn recovers_the_weights_and_the_pose_of_a_shaped_and_moved_sheet() {
        let (mesh, basis) = sheet();
        let truth = [0.7, -0.4, 0.5];
        let pose = about(
            DVec3::ZERO,
            DVec3::new(0.03, -0.02, 0.05),
            DVec3::new(3.0, -2.0, 5.0),
            0.02,
        );
        let part = &basis.parts[0];
        let at = |v: usize| -> [f64; 3] {
            let mut p = part.positions[v].map(f64::from);
            for (w, t) in truth.iter().zip(&part.targets) {
                for a in 0..3 {
                    p[a] += w * f64::from(t.deltas[v][a]);
                }
            }
            pose.apply(p)
        };
        // Every seventh vertex is a fleshpoint; four of them are paired.
        let marked: Vec<usize> = (0..part.positions.len()).step_by(7).collect();
        let fleshpoints: Vec<Fleshpoint> = marked
            .iter()
            .map(|&v| Fleshpoint {
                position: at(v),
                part: 0,
            })
            .collect();
        let pairs: Vec<Pair> = [3, 20, 40, 55]
            .iter()
            .map(|&i| Pair {
                fleshpoint: i,
                part: 0,
                vertex: marked[i] as u32,
            })
            .collect();
        let input = MatchInput {
            mesh: &mesh,
            fleshpoints,
            pairs,
        };
        let prior = fit_prior(&input, &basis, &PriorOptions::default()).unwrap();
        let weight = |name: &str| {
            prior
                .report
                .weights
                .iter()
                .find(|(n, _)| n == name)
                .map_or(0.0, |w| w.1)
        };
        for (name, w) in ["bump-left", "bump-right", "fold"].iter().zip(truth) {
            assert!(
                (weight(name) - w).abs() < 0.03,
                "{name}: {} against {w}",
                weight(name)
            );
        }
        assert!(prior.report.after_mm < 0.05, "{} mm", prior.report.after_mm);
        assert!(
            prior.report.before_mm > 0.5,
            "{} mm",
            prior.report.before_mm
        );
        // The shaped mesh carries the weights (in the generic frame: no pose applied).
        let v = 10 * 21 + 6;
        let moved = prior.mesh.parts[0].positions[v];
        let mut want = part.positions[v].map(f64::from);
        for (w, t) in truth.iter().zip(&part.targets) {
            for a in 0..3 {
                want[a] += w * f64::from(t.deltas[v][a]);
            }
        }
        for a in 0..3 {
            assert!(
                (f64::from(moved[a]) - want[a]).abs() < 0.1,
                "{moved:?} against {want:?}"
            );
        }
        // Cross-validation tried every ridge and chose the smallest error.
        assert_eq!(prior.report.cross_validation.len(), RIDGES.len());
        let best = prior
            .report
            .cross_validation
            .iter()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert_eq!(best.0, prior.report.ridge);
    }

    #[test]
    fn a_basis_without_the_mesh_parts_leaves_the_head_as_it_is() {
        let (mesh, mut basis) = sheet();
        basis.parts[0].name = "other".into();
        let fleshpoints: Vec<Fleshpoint> = (0..mesh.parts[0].positions.len())
            .step_by(9)
            .map(|v| Fleshpoint {
                position: mesh.parts[0].positions[v].map(f64::from),
                part: 0,
            })
            .collect();
        let pairs = (0..3)
            .map(|i| Pair {
                fleshpoint: i * 10,
                part: 0,
                vertex: (i * 90) as u32,
            })
            .collect();
        let input = MatchInput {
            mesh: &mesh,
            fleshpoints,
            pairs,
        };
        let prior = fit_prior(&input, &basis, &PriorOptions::default()).unwrap();
        assert!(
            prior.report.weights.is_empty(),
            "{:?}",
            prior.report.weights
        );
        assert_eq!(prior.mesh, mesh);
    }
}
