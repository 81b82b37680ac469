//! Steps 4 and 5 of the fit: the matched neutral deformed towards every configuration, then the
//! high-definition vertices regressed on the parameters, `P_s = M_s + A_s·a`.
//!
//! **Configurations (§3.3).** Every skin fleshpoint is paired with its projection on the matched
//! neutral surface — a point given by a triangle and barycentric weights, which plays the role of
//! the paper's added vertex — and each configuration is reached with point-to-point terms only:
//! the skin displacement field `d` minimises
//! `Σ_i ‖Σ_k b_ik d(v_ik) − (q_i,c − q_i,neutral)‖² + μ Σ_v ‖(L d)_v‖²`,
//! with `L` the mesh's graph Laplacian (UV-seam duplicates welded into one unknown). Why on the
//! mesh rather than with the spatial octree field of the neutral match: lips in contact are
//! less than a millimetre apart in space but far apart on the surface, and a field on the mesh
//! opens them without tearing or dragging one lip with the other. The matrix is the same for
//! every configuration, so it is factorised once and each configuration is three solves. The
//! projection points never become vertices, so there is nothing to remove before the regression.
//! **Jaw.** The lower teeth and the tongue move rigidly: per configuration, the rigid motion of
//! the lower-teeth markers (Kabsch); upper teeth and eyes stay with the skull.
//! **Regression (§3.4).** Every vertex coordinate of every part is regressed on `[1, a]` over the
//! configurations (least squares): the intercept is `M_s`, the slopes the six morph targets.

use super::sparse::SpdSystem;
use crate::linalg::rigid::rigid;
use crate::params::{Params, N_PARAMS};

/// A fleshpoint's projection on the matched neutral skin.
#[derive(Clone, Copy, Debug)]
pub struct Anchor {
    pub marker: usize,
    pub triangle: u32,
    pub barycentric: [f64; 3],
}

#[derive(Debug, thiserror::Error)]
pub enum ArticulateError {
    #[error("the skin's smoothing system cannot be solved: {0}")]
    Solve(String),
    #[error("the lower-teeth markers of `{label}` give no rigid jaw motion: {why}")]
    Jaw { label: String, why: String },
    #[error("the parameters of the configurations are linearly dependent, so the vertices cannot be regressed on them")]
    Singular,
}

use crate::model::mesh::weld;

/// The skin's displacement interpolator: factorised once, one solve per coordinate and
/// configuration.
pub struct SkinField {
    unique: Vec<usize>,
    anchors: Vec<Anchor>,
    indices: Vec<u32>,
    system: SpdSystem,
    n: usize,
}

impl SkinField {
    /// `positions`, `indices`: the matched neutral skin; `smooth`: μ.
    pub fn new(
        positions: &[[f64; 3]],
        indices: &[u32],
        anchors: Vec<Anchor>,
        smooth: f64,
    ) -> Result<SkinField, ArticulateError> {
        let (unique, n) = weld(positions);
        // Neighbours on the welded mesh.
        let mut nb: Vec<Vec<usize>> = vec![Vec::new(); n];
        for t in indices.chunks_exact(3) {
            for e in 0..3 {
                let (a, b) = (unique[t[e] as usize], unique[t[(e + 1) % 3] as usize]);
                if a != b {
                    nb[a].push(b);
                    nb[b].push(a);
                }
            }
        }
        for l in nb.iter_mut() {
            l.sort_unstable();
            l.dedup();
        }
        let mut trip: Vec<(usize, usize, f64)> = Vec::new();
        // μ LᵀL: row v of L is e_v − mean of the neighbours.
        for (v, l) in nb.iter().enumerate() {
            if l.is_empty() {
                continue;
            }
            let w = 1.0 / l.len() as f64;
            let mut row: Vec<(usize, f64)> = vec![(v, 1.0)];
            row.extend(l.iter().map(|&u| (u, -w)));
            for &(i, a) in &row {
                for &(j, b) in &row {
                    // Lower triangle only (SpdSystem's convention).
                    if i >= j {
                        trip.push((i, j, smooth * a * b));
                    }
                }
            }
        }
        // BᵀB.
        for a in &anchors {
            let t = &indices[3 * a.triangle as usize..3 * a.triangle as usize + 3];
            for (ki, &vi) in t.iter().enumerate() {
                for (kj, &vj) in t.iter().enumerate() {
                    let (i, j) = (unique[vi as usize], unique[vj as usize]);
                    if i >= j {
                        trip.push((i, j, a.barycentric[ki] * a.barycentric[kj]));
                    }
                }
            }
        }
        // A tiny ridge, far below the smoothing term's smallest non-zero eigenvalue, so that
        // vertices without anchors nearby stay determined without being pulled towards 0.
        for i in 0..n {
            trip.push((i, i, 1e-10 * smooth + 1e-14));
        }
        let system = SpdSystem::from_triplets(n, &trip)
            .map_err(|e| ArticulateError::Solve(e.to_string()))?;
        Ok(SkinField {
            unique,
            anchors,
            indices: indices.to_vec(),
            system,
            n,
        })
    }

    /// The skin displacement (per original vertex) that carries the anchors by `delta[marker]`.
    pub fn displacement(&self, delta: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let mut rhs = vec![vec![0.0; self.n]; 3];
        for a in &self.anchors {
            let t = &self.indices[3 * a.triangle as usize..3 * a.triangle as usize + 3];
            for (k, &v) in t.iter().enumerate() {
                for (x, r) in rhs.iter_mut().enumerate() {
                    r[self.unique[v as usize]] += a.barycentric[k] * delta[a.marker][x];
                }
            }
        }
        let sol = self.system.solve_many(&rhs);
        self.unique
            .iter()
            .map(|&u| [sol[0][u], sol[1][u], sol[2][u]])
            .collect()
    }
}

/// Each configuration's mesh (`[configuration][part][vertex]`) from the matched neutral
/// (`neutral[part][vertex]`): the skin through `field`, the `jaw_parts` rigidly with the
/// lower-teeth markers `teeth` (indices into each configuration's markers), the rest unmoved.
#[allow(clippy::too_many_arguments)]
pub fn configuration_meshes(
    neutral: &[Vec<[f64; 3]>],
    skin: usize,
    jaw_parts: &[usize],
    field: &SkinField,
    markers: &[Vec<[f64; 3]>],
    labels: &[String],
    neutral_index: usize,
    teeth: &[usize],
) -> Result<Vec<Vec<Vec<[f64; 3]>>>, ArticulateError> {
    let q0 = &markers[neutral_index];
    let t0: Vec<[f64; 3]> = teeth.iter().map(|&i| q0[i]).collect();
    let mut out = Vec::with_capacity(markers.len());
    for (c, q) in markers.iter().enumerate() {
        let delta: Vec<[f64; 3]> = q
            .iter()
            .zip(q0)
            .map(|(a, b)| [a[0] - b[0], a[1] - b[1], a[2] - b[2]])
            .collect();
        let d = field.displacement(&delta);
        let tc: Vec<[f64; 3]> = teeth.iter().map(|&i| q[i]).collect();
        let jaw = rigid(&t0, &tc).map_err(|e| ArticulateError::Jaw {
            label: labels[c].clone(),
            why: e.to_string(),
        })?;
        let parts = neutral
            .iter()
            .enumerate()
            .map(|(pi, pos)| {
                if pi == skin {
                    pos.iter()
                        .zip(&d)
                        .map(|(p, dv)| [p[0] + dv[0], p[1] + dv[1], p[2] + dv[2]])
                        .collect()
                } else if jaw_parts.contains(&pi) {
                    pos.iter().map(|&p| jaw.apply(p)).collect()
                } else {
                    pos.clone()
                }
            })
            .collect();
        out.push(parts);
    }
    Ok(out)
}

/// The least-squares operator `(XᵀX)⁻¹Xᵀ` for `X = [1, a_c]` (7 × configurations).
pub fn regression_operator(params: &[Params]) -> Result<Vec<[f64; 7]>, ArticulateError> {
    let rows: Vec<[f64; 7]> = params
        .iter()
        .map(|a| {
            let mut r = [1.0; 7];
            r[1..].copy_from_slice(a);
            r
        })
        .collect();
    let mut g = [[0.0; 7]; 7];
    for r in &rows {
        for i in 0..7 {
            for j in 0..7 {
                g[i][j] += r[i] * r[j];
            }
        }
    }
    // Columns of the operator: (XᵀX)⁻¹ x_c.
    let g: Vec<f64> = g.iter().flatten().copied().collect();
    rows.iter()
        .map(|r| {
            let x = crate::linalg::solve(7, &g, r).ok_or(ArticulateError::Singular)?;
            Ok(std::array::from_fn(|i| x[i]))
        })
        .collect()
}

/// The linear model of one part over the configurations: `(M, A)` with `A[k][v]` the slope of
/// parameter k.
pub fn regress(
    meshes: &[Vec<Vec<[f64; 3]>>],
    part: usize,
    op: &[[f64; 7]],
) -> (Vec<[f64; 3]>, Vec<Vec<[f64; 3]>>) {
    let nv = meshes[0][part].len();
    let mut coef = vec![vec![[0.0; 3]; nv]; 7];
    for (c, mesh) in meshes.iter().enumerate() {
        for (v, p) in mesh[part].iter().enumerate() {
            for (j, row) in coef.iter_mut().enumerate() {
                for x in 0..3 {
                    row[v][x] += op[c][j] * p[x];
                }
            }
        }
    }
    let base = coef.remove(0);
    debug_assert_eq!(coef.len(), N_PARAMS);
    (base, coef)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat grid of 21×21 vertices, 1 mm apart, in z = 0.
    fn grid() -> (Vec<[f64; 3]>, Vec<u32>) {
        let n = 21;
        let p: Vec<[f64; 3]> = (0..n * n)
            .map(|i| [(i % n) as f64, (i / n) as f64, 0.0])
            .collect();
        let mut idx = Vec::new();
        for y in 0..n - 1 {
            for x in 0..n - 1 {
                let a = (y * n + x) as u32;
                idx.extend([
                    a,
                    a + 1,
                    a + n as u32,
                    a + 1,
                    a + n as u32 + 1,
                    a + n as u32,
                ]);
            }
        }
        (p, idx)
    }

    #[test]
    fn anchors_carry_the_surface_and_the_rest_follows_smoothly() {
        let (p, idx) = grid();
        // Anchors at the centroids of a few triangles, all moved by the same offset.
        let anchors: Vec<Anchor> = [0u32, 77, 240, 401, 799]
            .iter()
            .enumerate()
            .map(|(m, &t)| Anchor {
                marker: m,
                triangle: t,
                barycentric: [1.0 / 3.0; 3],
            })
            .collect();
        let field = SkinField::new(&p, &idx, anchors, 0.1).unwrap();
        let d = field.displacement(&[[0.0, 0.0, 2.0]; 5]);
        // A rigid translation is reproduced everywhere (the Laplacian does not resist it).
        assert!(
            d.iter()
                .all(|v| (v[2] - 2.0).abs() < 1e-4 && v[0].abs() < 1e-6),
            "{:?}",
            d[200]
        );
    }

    #[test]
    fn regression_recovers_a_linear_model() {
        let mut seed = 7u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let params: Vec<Params> = (0..12).map(|_| std::array::from_fn(|_| rnd())).collect();
        let base = [1.0, 2.0, 3.0];
        let slope: Vec<[f64; 3]> = (0..6).map(|k| [k as f64, -(k as f64), 0.5]).collect();
        let meshes: Vec<Vec<Vec<[f64; 3]>>> = params
            .iter()
            .map(|a| {
                let mut p = base;
                for k in 0..6 {
                    for x in 0..3 {
                        p[x] += a[k] * slope[k][x];
                    }
                }
                vec![vec![p]]
            })
            .collect();
        let op = regression_operator(&params).unwrap();
        let (m, a) = regress(&meshes, 0, &op);
        assert!((0..3).all(|x| (m[0][x] - base[x]).abs() < 1e-9));
        for k in 0..6 {
            assert!((0..3).all(|x| (a[k][0][x] - slope[k][x]).abs() < 1e-9));
        }
        assert!(regression_operator(&params[..3]).is_err());
    }
}
