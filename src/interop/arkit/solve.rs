//! The six parameters out of and into ARKit weights on one clone: the bounded least-squares solve
//! over the mouth and jaw, and its unbounded inverse.

use super::*;

/// One vertex of the fitting region: its six-parameter and ARKit deltas (mm), per axis.
pub(super) struct Row {
    a: [f64; N_PARAMS],
    u: [f64; N_ARKIT],
}

/// Appends the rows of `vertices` of the part `name`: the clone's six deltas and the rig's ARKit
/// deltas (0 for a target the part lacks).
pub(super) fn push_rows(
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
