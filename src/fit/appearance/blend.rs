//! The blend of the three textures as a function of the parameters: per-configuration box-
//! constrained best weights, and the blend matrix B fitted on the clamped texture error.

use super::*;

/// Minimises `wᵀHw − 2gᵀw` over w ∈ [0, 1]³ exactly (every face of the cube tried).
pub(super) fn box_qp(h: &[[f64; 3]; 3], g: &[f64; 3]) -> [f64; 3] {
    let f = |w: &[f64; 3]| {
        let mut e = 0.0;
        for i in 0..3 {
            e -= 2.0 * g[i] * w[i];
            for j in 0..3 {
                e += w[i] * h[i][j] * w[j];
            }
        }
        e
    };
    let mut best = [0.0; 3];
    let mut best_e = f64::INFINITY;
    // Each variable: 0 free, 1 at 0, 2 at 1.
    for code in 0..27 {
        let state = [code % 3, (code / 3) % 3, code / 9];
        let mut w = [0.0; 3];
        let free: Vec<usize> = (0..3).filter(|&i| state[i] == 0).collect();
        for i in 0..3 {
            if state[i] == 2 {
                w[i] = 1.0;
            }
        }
        if !free.is_empty() {
            let n = free.len();
            let mut a = vec![0.0; n * n];
            let mut b = vec![[0.0; 1]; n];
            for (r, &i) in free.iter().enumerate() {
                b[r][0] = g[i]
                    - (0..3)
                        .filter(|j| state[*j] == 2)
                        .map(|j| h[i][j])
                        .sum::<f64>();
                for (c, &j) in free.iter().enumerate() {
                    a[r * n + c] = h[i][j];
                }
            }
            solve_spd(n, &a, RIDGE, &mut b);
            for (r, &i) in free.iter().enumerate() {
                w[i] = b[r][0];
            }
            if free
                .iter()
                .any(|&i| !(-1e-12..=1.0 + 1e-12).contains(&w[i]))
            {
                continue;
            }
        }
        let e = f(&w);
        if e < best_e {
            best_e = e;
            best = w.map(|v| v.clamp(0.0, 1.0));
        }
    }
    best
}

/// Per configuration, the texture error of weights w: `e0 − 2gᵀw + wᵀHw` (sums over visible
/// texels and channels).
pub(super) struct BlendQuadratic {
    pub(super) h: [[f64; 3]; 3],
    pub(super) g: [f64; 3],
    pub(super) e0: f64,
    pub(super) x: [f64; 7],
}

impl BlendQuadratic {
    pub(super) fn error(&self, w: &[f64; 3]) -> f64 {
        let mut e = self.e0;
        for i in 0..3 {
            e -= 2.0 * self.g[i] * w[i];
            for j in 0..3 {
                e += w[i] * self.h[i][j] * w[j];
            }
        }
        e.max(0.0)
    }
}

pub(super) fn clamped_weights(b: &[[f64; 7]; 3], x: &[f64; 7]) -> [f64; 3] {
    b.map(|row| (0..7).map(|k| row[k] * x[k]).sum::<f64>().clamp(0.0, 1.0))
}

/// Fits B (see the module's notes): unclamped least squares on the summed texture error, then
/// Gauss–Newton on the clamped error.
pub(super) fn fit_blend(q: &[BlendQuadratic]) -> [[f64; 7]; 3] {
    let total =
        |b: &[[f64; 7]; 3]| -> f64 { q.iter().map(|c| c.error(&clamped_weights(b, &c.x))).sum() };
    // Unknowns vec(B): index 7·i + k for row i (texture), column k. Weights w_i = Σ_k B_ik x_k
    // where the row is active; held at `fixed` where clamped.
    let solve = |active: &dyn Fn(usize, usize) -> bool,
                 fixed: &dyn Fn(usize, usize) -> f64|
     -> [[f64; 7]; 3] {
        let n = 21;
        let mut a = vec![0.0; n * n];
        let mut rhs = vec![[0.0; 1]; n];
        for (c, qc) in q.iter().enumerate() {
            // e = e0 − 2gᵀw + wᵀHw with w_i = act_i (B_i·x) + (1 − act_i) f_i.
            let act: [bool; 3] = [0, 1, 2].map(|i| active(c, i));
            let f: [f64; 3] = [0, 1, 2].map(|i| if act[i] { 0.0 } else { fixed(c, i) });
            for i in 0..3 {
                if !act[i] {
                    continue;
                }
                // ∂e/∂B_ik = 2 x_k (Σ_j H_ij w_j − g_i).
                let gi = qc.g[i] - (0..3).map(|j| qc.h[i][j] * f[j]).sum::<f64>();
                for k in 0..7 {
                    rhs[7 * i + k][0] += gi * qc.x[k];
                    for j in 0..3 {
                        if !act[j] {
                            continue;
                        }
                        for l in 0..7 {
                            a[(7 * i + k) * n + 7 * j + l] += qc.h[i][j] * qc.x[k] * qc.x[l];
                        }
                    }
                }
            }
        }
        // Rows or columns no configuration constrains: keep the diagonal positive.
        let scale = (0..n).map(|i| a[i * n + i]).fold(0.0, f64::max).max(1e-12);
        for i in 0..n {
            a[i * n + i] += 1e-9 * scale;
        }
        solve_spd(n, &a, RIDGE, &mut rhs);
        let mut b = [[0.0; 7]; 3];
        for i in 0..3 {
            for k in 0..7 {
                b[i][k] = rhs[7 * i + k][0];
            }
        }
        b
    };
    let mut b = solve(&|_, _| true, &|_, _| 0.0);
    let mut err = total(&b);
    for _ in 0..30 {
        let lin: Vec<[f64; 3]> = q
            .iter()
            .map(|c| b.map(|row| (0..7).map(|k| row[k] * c.x[k]).sum::<f64>()))
            .collect();
        let next = solve(&|c, i| (0.0..=1.0).contains(&lin[c][i]), &|c, i| {
            lin[c][i].clamp(0.0, 1.0)
        });
        let e = total(&next);
        if e < err * (1.0 - 1e-9) {
            b = next;
            err = e;
        } else {
            break;
        }
    }
    b
}
