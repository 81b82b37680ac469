//! Small dense linear algebra, the one home of every dense solve in the crate: square systems
//! (LU with partial pivoting), symmetric positive definite ones (Cholesky with a ridge, several
//! right-hand sides), positive semi-definite ones (through the eigen-decomposition, directions
//! without weight left out), and the symmetric eigen-decomposition itself. The factorisations
//! are `faer`'s; matrices come in and go out row-major, as the callers build them. [`rigid`]
//! fits rigid and similarity transformations to paired points.

pub mod rigid;

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};

/// The solution of the square system `a·x = b` (`a` n×n, row-major), by LU with partial
/// pivoting; `None` when a pivot is below 1e-12 of the largest entry (the system is singular).
pub fn solve(n: usize, a: &[f64], b: &[f64]) -> Option<Vec<f64>> {
    assert_eq!((a.len(), b.len()), (n * n, n), "solve: sizes");
    let scale = a.iter().fold(0.0f64, |s, x| s.max(x.abs()));
    if n == 0 || !scale.is_finite() || scale == 0.0 {
        return None;
    }
    let lu = Mat::from_fn(n, n, |i, j| a[i * n + j]).partial_piv_lu();
    let u = lu.U();
    let small = |v: f64| v.abs() < 1e-12 * scale || v.is_nan();
    if (0..n).any(|i| small(u[(i, i)])) {
        return None;
    }
    let x = lu.solve(Mat::from_fn(n, 1, |i, _| b[i]));
    let x: Vec<f64> = (0..n).map(|i| x[(i, 0)]).collect();
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Solves the symmetric positive (semi-)definite system `a·x = b` (`a` n×n, row-major) for the
/// `R` right-hand sides held in the columns of `b` (n rows), in place, by Cholesky of `a` plus a
/// ridge of `relative_ridge` times its mean diagonal (which keeps a semi-definite system
/// solvable). Should round-off still defeat the factorisation, the minimum-norm solution through
/// [`solve_psd`] is used.
pub fn solve_spd<const R: usize>(n: usize, a: &[f64], relative_ridge: f64, b: &mut [[f64; R]]) {
    assert_eq!((a.len(), b.len()), (n * n, n), "solve_spd: sizes");
    if n == 0 {
        return;
    }
    let mean_diag = (0..n).map(|i| a[i * n + i]).sum::<f64>() / n as f64;
    let ridge = relative_ridge * mean_diag.max(1e-300);
    let m = Mat::from_fn(n, n, |i, j| a[i * n + j] + if i == j { ridge } else { 0.0 });
    match m.llt(Side::Lower) {
        Ok(llt) => {
            let x = llt.solve(Mat::from_fn(n, R, |i, r| b[i][r]));
            for (i, row) in b.iter_mut().enumerate() {
                for (r, v) in row.iter_mut().enumerate() {
                    *v = x[(i, r)];
                }
            }
        }
        Err(_) => {
            let flat: Vec<f64> = (0..n * n).map(|k| m[(k / n, k % n)]).collect();
            for r in 0..R {
                let rhs: Vec<f64> = b.iter().map(|row| row[r]).collect();
                let x = solve_psd(n, flat.clone(), &rhs, 1e-12).unwrap_or_else(|| vec![0.0; n]);
                for (row, v) in b.iter_mut().zip(x) {
                    row[r] = v;
                }
            }
        }
    }
}

/// The minimum-norm solution of the symmetric positive semi-definite system `a·x = b` (`a`
/// n×n, row-major) through [`sym_eigen`]: directions whose eigenvalue is at most `cutoff` times
/// the largest are left out. `None` when nothing is determined (`a` is zero).
pub fn solve_psd(n: usize, a: Vec<f64>, b: &[f64], cutoff: f64) -> Option<Vec<f64>> {
    let (values, vectors) = sym_eigen(n, a);
    let top = values.iter().map(|l| l.abs()).fold(0.0, f64::max);
    if top <= 0.0 || top.is_nan() {
        return None;
    }
    let mut x = vec![0.0; n];
    for (l, v) in values.iter().zip(&vectors) {
        if *l > cutoff * top {
            let c = v.iter().zip(b).map(|(vi, bi)| vi * bi).sum::<f64>() / l;
            x.iter_mut().zip(v).for_each(|(xi, vi)| *xi += c * vi);
        }
    }
    Some(x)
}

/// Eigenvalues (descending) and eigenvectors (`vecs[k]` is the k-th) of a symmetric n×n
/// matrix (row-major), by cyclic Jacobi rotations.
pub fn sym_eigen(n: usize, mut a: Vec<f64>) -> (Vec<f64>, Vec<Vec<f64>>) {
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    let scale: f64 = a.iter().map(|x| x * x).sum::<f64>().max(1e-300);
    for _sweep in 0..100 {
        let mut off = 0.0;
        for p in 0..n {
            for q in p + 1..n {
                off += a[p * n + q] * a[p * n + q];
            }
        }
        if off <= 1e-26 * scale {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq.abs() <= 1e-300 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                let t = if theta == 0.0 {
                    1.0
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| a[j * n + j].total_cmp(&a[i * n + i]));
    let vals = order.iter().map(|&i| a[i * n + i]).collect();
    let vecs = order
        .iter()
        .map(|&i| (0..n).map(|k| v[k * n + i]).collect())
        .collect();
    (vals, vecs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_matches_a_known_spectrum() {
        let a = vec![2.0, 1.0, 0.0, 1.0, 2.0, 0.0, 0.0, 0.0, 5.0];
        let (vals, vecs) = sym_eigen(3, a);
        assert!(
            (vals[0] - 5.0).abs() < 1e-12
                && (vals[1] - 3.0).abs() < 1e-12
                && (vals[2] - 1.0).abs() < 1e-12
        );
        assert!((vecs[1][0].abs() - 0.5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn solvers_agree_on_a_small_system() {
        let a = [4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let b = [1.0, 2.0, 3.0];
        let x = solve(3, &a, &b).unwrap();
        let mut y = [[1.0], [2.0], [3.0]];
        solve_spd(3, &a, 0.0, &mut y);
        let z = solve_psd(3, a.to_vec(), &b, 1e-12).unwrap();
        for i in 0..3 {
            let r: f64 = (0..3).map(|j| a[i * 3 + j] * x[j]).sum::<f64>() - b[i];
            assert!(r.abs() < 1e-12, "{r}");
            assert!((x[i] - y[i][0]).abs() < 1e-12 && (x[i] - z[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn singular_systems_are_refused_or_solved_in_the_least_norm() {
        let a = [1.0, 2.0, 2.0, 4.0];
        assert_eq!(solve(2, &a, &[1.0, 2.0]), None);
        let x = solve_psd(2, vec![1.0; 4], &[2.0, 2.0], 1e-12).unwrap();
        assert!(
            (x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12,
            "{x:?}"
        );
        // A ridge keeps the semi-definite system solvable.
        let mut y = [[2.0], [2.0]];
        solve_spd(2, &[1.0, 1.0, 1.0, 1.0], 1e-10, &mut y);
        assert!((y[0][0] + y[1][0] - 2.0).abs() < 1e-6, "{y:?}");
    }
}
