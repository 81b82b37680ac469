//! Step 2 of the fit: guided PCA (Bailly, Badin & Vilain 1998).
//!
//! `X` stacks the aligned markers of each configuration (configurations × 3·markers). With
//! `R⁰ = X − X̄` and, for k = 1…6, a driving subset `S_k` of its columns:
//! `a_k` = the first principal component's scores of `R^{k−1}` restricted to `S_k`, centred,
//! unit variance; `A_k = R^{k−1}ᵀ a_k / (a_kᵀ a_k)` (every coordinate regressed on `a_k`);
//! `R^k = R^{k−1} − a_k A_kᵀ`. Because `A_k` is a least-squares regression, each step removes
//! exactly `‖a_k A_kᵀ‖²` from the residual, which is the component's share of the variance.
//! Finally the scores are shifted so that the neutral configuration scores 0, and the mean
//! becomes the model's shape at `a = 0`.

use crate::linalg::sym_eigen;
use crate::params::{Params, NAMES, N_PARAMS};

/// What drives one component: variables derived linearly from the columns of `X` — usually
/// the columns themselves (a subset of markers and axes), or a measure such as the lip
/// aperture (upper-lip heights minus lower-lip heights).
#[derive(Clone, Debug)]
pub struct Subset {
    /// Each variable: `Σ weight · column`.
    pub variables: Vec<Vec<(usize, f64)>>,
    /// What the subset is, for error messages ("the lower-teeth markers").
    pub what: String,
    /// A direction in the full coordinate space: the component's sign is chosen so that its
    /// loadings point along it (e.g. the lower teeth going down for jaw opening).
    pub sign: Vec<f64>,
}

/// The result: `X_c ≈ mean + Σ_k scores[c][k] · loadings[k]`.
#[derive(Clone, Debug)]
pub struct GuidedPca {
    pub mean: Vec<f64>,
    pub loadings: Vec<Vec<f64>>,
    pub scores: Vec<Params>,
    /// Share of the total variance each component removes.
    pub variance_per_component: Params,
    /// Cumulative.
    pub variance_explained: Params,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpcaError {
    #[error("{0} configurations are too few: six parameters need at least 7 (the neutral and one more per parameter)")]
    TooFew(usize),
    #[error("the configurations do not differ (all frames are equal after head-motion removal), so no parameter can be estimated")]
    Degenerate,
    #[error("{name}: {what} do not move once the earlier parameters are removed, so `{name}` cannot be estimated from this session")]
    Still { name: &'static str, what: String },
}

/// Guided PCA of `x` (configurations × coordinates) with six driving subsets, in parameter
/// order; `neutral` is the configuration that scores 0.
pub fn guided_pca(
    x: &[Vec<f64>],
    subsets: &[Subset],
    neutral: usize,
) -> Result<GuidedPca, GpcaError> {
    let n = x.len();
    if n < N_PARAMS + 1 {
        return Err(GpcaError::TooFew(n));
    }
    let dim = x[0].len();
    let mut mean = vec![0.0; dim];
    for row in x {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v / n as f64;
        }
    }
    let mut r: Vec<Vec<f64>> = x
        .iter()
        .map(|row| row.iter().zip(&mean).map(|(v, m)| v - m).collect())
        .collect();
    let total: f64 = r.iter().flatten().map(|v| v * v).sum();
    if total <= 1e-12 * (dim as f64) {
        return Err(GpcaError::Degenerate);
    }
    let mut loadings = Vec::new();
    let mut scores = vec![[0.0; N_PARAMS]; n];
    let mut per = [0.0; N_PARAMS];
    for (k, s) in subsets.iter().enumerate().take(N_PARAMS) {
        // Gram matrix of the residual's driving variables (n×n: configurations are few).
        let z: Vec<Vec<f64>> = r
            .iter()
            .map(|row| {
                s.variables
                    .iter()
                    .map(|var| var.iter().map(|&(c, w)| w * row[c]).sum())
                    .collect()
            })
            .collect();
        let mut g = vec![0.0; n * n];
        for i in 0..n {
            for j in i..n {
                let v: f64 = z[i].iter().zip(&z[j]).map(|(a, b)| a * b).sum();
                g[i * n + j] = v;
                g[j * n + i] = v;
            }
        }
        let sub_total: f64 = (0..n).map(|i| g[i * n + i]).sum();
        let scale: f64 = s
            .variables
            .iter()
            .flatten()
            .map(|(_, w)| w * w)
            .sum::<f64>()
            .max(1e-300);
        let (vals, vecs) = sym_eigen(n, g);
        if sub_total <= 1e-9 * total * scale || vals[0] <= 1e-12 * total * scale {
            return Err(GpcaError::Still {
                name: NAMES[k],
                what: s.what.clone(),
            });
        }
        // Unit variance: Σ a² = n − 1 (the vector is already centred: G·1 = 0).
        let norm = ((n - 1) as f64).sqrt();
        let mut a: Vec<f64> = vecs[0].iter().map(|u| u * norm).collect();
        let aa: f64 = a.iter().map(|v| v * v).sum();
        let mut load: Vec<f64> = (0..dim)
            .map(|c| (0..n).map(|i| r[i][c] * a[i]).sum::<f64>() / aa)
            .collect();
        let along: f64 = load.iter().zip(&s.sign).map(|(l, d)| l * d).sum();
        if along < 0.0 {
            a.iter_mut().for_each(|v| *v = -*v);
            load.iter_mut().for_each(|v| *v = -*v);
        }
        let mut removed = 0.0;
        for i in 0..n {
            for c in 0..dim {
                let d = a[i] * load[c];
                r[i][c] -= d;
                removed += d * d;
            }
            scores[i][k] = a[i];
        }
        per[k] = removed / total;
        loadings.push(load);
    }
    // Shift: the neutral scores 0, the mean absorbs it.
    let a0 = scores[neutral];
    for s in scores.iter_mut() {
        for k in 0..N_PARAMS {
            s[k] -= a0[k];
        }
    }
    for (k, l) in loadings.iter().enumerate() {
        for (m, v) in mean.iter_mut().zip(l) {
            *m += a0[k] * v;
        }
    }
    let mut cum = [0.0; N_PARAMS];
    let mut acc = 0.0;
    for k in 0..N_PARAMS {
        acc += per[k];
        cum[k] = acc;
    }
    Ok(GuidedPca {
        mean,
        loadings,
        scores,
        variance_per_component: per,
        variance_explained: cum,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Six hidden factors, each moving its own block of coordinates and leaking into later ones.
    fn data(n: usize) -> (Vec<Vec<f64>>, Vec<Subset>, Vec<Params>) {
        let dim = 24;
        let mut rows = Vec::new();
        let mut truth = Vec::new();
        for c in 0..n {
            let t = c as f64;
            let f: Params = if c == 0 {
                [0.0; 6]
            } else {
                std::array::from_fn(|k| ((t + 1.0) * (0.37 + 0.61 * k as f64)).sin())
            };
            let mut row = vec![0.0; dim];
            for (k, fk) in f.iter().enumerate() {
                for j in 0..4 {
                    row[4 * k + j] += fk * (1.0 + j as f64);
                    if k + 1 < 6 {
                        row[4 * (k + 1) + j] += 0.3 * fk;
                    }
                }
            }
            rows.push(row);
            truth.push(f);
        }
        let subsets = (0..6)
            .map(|k| Subset {
                variables: (4 * k..4 * k + 4).map(|c| vec![(c, 1.0)]).collect(),
                what: format!("block {k}"),
                sign: (0..dim)
                    .map(|c| if c / 4 == k { 1.0 } else { 0.0 })
                    .collect(),
            })
            .collect();
        (rows, subsets, truth)
    }

    #[test]
    fn recovers_a_linear_model_exactly() {
        let (x, subsets, truth) = data(30);
        let g = guided_pca(&x, &subsets, 0).unwrap();
        assert!(
            (g.variance_explained[5] - 1.0).abs() < 1e-9,
            "{:?}",
            g.variance_explained
        );
        assert_eq!(g.scores[0], [0.0; 6]);
        for (c, row) in x.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                let model: f64 = g.mean[j]
                    + (0..6)
                        .map(|k| g.scores[c][k] * g.loadings[k][j])
                        .sum::<f64>();
                assert!((model - v).abs() < 1e-8);
            }
        }
        // Each score follows its own factor (correlation ≈ 1 for the first, which is not
        // contaminated by an earlier one).
        let corr = |k: usize| {
            let a: Vec<f64> = g.scores.iter().map(|s| s[k]).collect();
            let b: Vec<f64> = truth.iter().map(|s| s[k]).collect();
            let (ma, mb) = (a.iter().sum::<f64>() / 30.0, b.iter().sum::<f64>() / 30.0);
            let cov: f64 = a.iter().zip(&b).map(|(x, y)| (x - ma) * (y - mb)).sum();
            let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
            let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
            cov / (va * vb).sqrt()
        };
        assert!(corr(0) > 0.999, "{}", corr(0));
        // Unit variance.
        let a: Vec<f64> = g.scores.iter().map(|s| s[2]).collect();
        let m = a.iter().sum::<f64>() / 30.0;
        let var = a.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 29.0;
        assert!((var - 1.0).abs() < 1e-9);
    }

    #[test]
    fn bad_inputs_are_named() {
        let (x, subsets, _) = data(30);
        assert_eq!(
            guided_pca(&x[..5], &subsets, 0).unwrap_err(),
            GpcaError::TooFew(5)
        );
        let same = vec![x[3].clone(); 10];
        assert_eq!(
            guided_pca(&same, &subsets, 0).unwrap_err(),
            GpcaError::Degenerate
        );
        let mut still = x.clone();
        for row in still.iter_mut() {
            row[20..24].fill(0.0);
        }
        let e = guided_pca(&still, &subsets, 0).unwrap_err().to_string();
        assert!(e.contains("larynx") && e.contains("block 5"), "{e}");
    }
}
