//! Rigid and similarity transformations fitted to paired points by least squares (Horn's
//! closed form with unit quaternions, 1987): the fit's head-motion removal (Kabsch on the skull
//! markers) and initial alignment of the generic head on the feature points, and the motion of
//! a drawn eyeball.

/// `p ↦ s·R·p + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// Row-major rotation.
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
    pub scale: f64,
}

impl Similarity {
    pub const IDENTITY: Similarity = Similarity {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation: [0.0; 3],
        scale: 1.0,
    };

    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        std::array::from_fn(|i| {
            self.scale * (r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2]) + self.translation[i]
        })
    }

    /// The rotation alone (for directions).
    pub fn rotate(&self, d: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        std::array::from_fn(|i| r[i][0] * d[0] + r[i][1] * d[1] + r[i][2] * d[2])
    }

    /// The inverse transformation.
    pub fn inverse(&self) -> Similarity {
        let r = &self.rotation;
        let rt: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| r[j][i]));
        let s = 1.0 / self.scale;
        let t = self.translation;
        let mt: [f64; 3] =
            std::array::from_fn(|i| -s * (rt[i][0] * t[0] + rt[i][1] * t[1] + rt[i][2] * t[2]));
        Similarity {
            rotation: rt,
            translation: mt,
            scale: s,
        }
    }

    /// `self` followed by `next`: `p ↦ next(self(p))`.
    pub fn then(&self, next: &Similarity) -> Similarity {
        let (a, b) = (&self.rotation, &next.rotation);
        Similarity {
            rotation: std::array::from_fn(|i| {
                std::array::from_fn(|j| (0..3).map(|k| b[i][k] * a[k][j]).sum())
            }),
            translation: std::array::from_fn(|i| next.apply(self.translation)[i]),
            scale: self.scale * next.scale,
        }
    }

    /// The rotation angle, degrees.
    pub fn angle_degrees(&self) -> f64 {
        let r = &self.rotation;
        let c = ((r[0][0] + r[1][1] + r[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0);
        c.acos().to_degrees()
    }
}

/// Why no transformation could be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigidError {
    #[error("{0} point pairs given; at least 3 are needed")]
    TooFew(usize),
    #[error("the points are collinear or coincident, so no rotation is determined")]
    Degenerate,
}

/// The rotation and translation (scale 1) taking `from` onto `to` by least squares (Kabsch).
pub fn rigid(from: &[[f64; 3]], to: &[[f64; 3]]) -> Result<Similarity, RigidError> {
    fit(from, to, false)
}

/// The rotation, translation and uniform scale taking `from` onto `to` by least squares.
pub fn similarity(from: &[[f64; 3]], to: &[[f64; 3]]) -> Result<Similarity, RigidError> {
    fit(from, to, true)
}

fn centroid(p: &[[f64; 3]]) -> [f64; 3] {
    let n = p.len() as f64;
    std::array::from_fn(|k| p.iter().map(|v| v[k]).sum::<f64>() / n)
}

fn fit(from: &[[f64; 3]], to: &[[f64; 3]], scaled: bool) -> Result<Similarity, RigidError> {
    let n = from.len().min(to.len());
    if n < 3 {
        return Err(RigidError::TooFew(n));
    }
    let (cp, cq) = (centroid(&from[..n]), centroid(&to[..n]));
    let mut h = [[0.0; 3]; 3];
    let mut spread = 0.0;
    for (p, q) in from.iter().zip(to).take(n) {
        let a: [f64; 3] = std::array::from_fn(|k| p[k] - cp[k]);
        let b: [f64; 3] = std::array::from_fn(|k| q[k] - cq[k]);
        for i in 0..3 {
            for j in 0..3 {
                h[i][j] += a[i] * b[j];
            }
        }
        spread += a.iter().map(|v| v * v).sum::<f64>();
    }
    // Collinear points leave the rotation about their line free.
    let scatter = scatter_rank(&from[..n], cp);
    if spread < 1e-18 || scatter < 2 {
        return Err(RigidError::Degenerate);
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = h;
    let nmat = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let q = largest_eigenvector(nmat);
    let rotation = quaternion_matrix(q);
    let mut scale = 1.0;
    if scaled {
        let mut num = 0.0;
        for (p, qq) in from.iter().zip(to).take(n) {
            let a: [f64; 3] = std::array::from_fn(|k| p[k] - cp[k]);
            let b: [f64; 3] = std::array::from_fn(|k| qq[k] - cq[k]);
            let ra: [f64; 3] = std::array::from_fn(|i| {
                rotation[i][0] * a[0] + rotation[i][1] * a[1] + rotation[i][2] * a[2]
            });
            num += (0..3).map(|k| ra[k] * b[k]).sum::<f64>();
        }
        scale = num / spread;
    }
    let rcp: [f64; 3] = std::array::from_fn(|i| {
        rotation[i][0] * cp[0] + rotation[i][1] * cp[1] + rotation[i][2] * cp[2]
    });
    Ok(Similarity {
        rotation,
        translation: std::array::from_fn(|k| cq[k] - scale * rcp[k]),
        scale,
    })
}

/// How many directions the centred points span (0–3), with a relative tolerance.
fn scatter_rank(p: &[[f64; 3]], c: [f64; 3]) -> usize {
    let mut m = [[0.0; 4]; 4];
    for v in p {
        let d: [f64; 3] = std::array::from_fn(|k| v[k] - c[k]);
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += d[i] * d[j];
            }
        }
    }
    let ev = jacobi(m, 3).0;
    let top = ev.iter().take(3).cloned().fold(0.0, f64::max);
    ev.iter()
        .take(3)
        .filter(|&&e| e > 1e-10 * top.max(1e-300))
        .count()
}

/// Eigenvalues (descending) and eigenvectors of the leading `n`×`n` block of a symmetric matrix.
fn jacobi(a: [[f64; 4]; 4], n: usize) -> (Vec<f64>, Vec<Vec<f64>>) {
    let flat: Vec<f64> = (0..n).flat_map(|i| (0..n).map(move |j| a[i][j])).collect();
    super::sym_eigen(n, flat)
}

fn largest_eigenvector(m: [[f64; 4]; 4]) -> [f64; 4] {
    let (_, v) = jacobi(m, 4);
    let q: [f64; 4] = std::array::from_fn(|i| v[0][i]);
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    q.map(|x| x / n)
}

fn quaternion_matrix([w, x, y, z]: [f64; 4]) -> [[f64; 3]; 3] {
    [
        [
            w * w + x * x - y * y - z * z,
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            w * w - x * x + y * y - z * z,
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            w * w - x * x - y * y + z * z,
        ],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot(ax: f64, ay: f64, az: f64) -> [[f64; 3]; 3] {
        let s = Similarity::IDENTITY;
        let _ = s;
        let (ca, sa, cb, sb, cc, sc) = (ax.cos(), ax.sin(), ay.cos(), ay.sin(), az.cos(), az.sin());
        let rx = [[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]];
        let ry = [[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]];
        let rz = [[cc, -sc, 0.0], [sc, cc, 0.0], [0.0, 0.0, 1.0]];
        let mul = |a: [[f64; 3]; 3], b: [[f64; 3]; 3]| -> [[f64; 3]; 3] {
            std::array::from_fn(|i| {
                std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum())
            })
        };
        mul(rz, mul(ry, rx))
    }

    fn cloud() -> Vec<[f64; 3]> {
        (0..20)
            .map(|i| {
                let t = i as f64;
                [
                    30.0 * (t * 0.7).sin(),
                    20.0 * (t * 1.3).cos(),
                    10.0 * (t * 0.31).sin() + t,
                ]
            })
            .collect()
    }

    #[test]
    fn recovers_a_known_similarity() {
        let truth = Similarity {
            rotation: rot(0.3, -0.5, 1.1),
            translation: [5.0, -3.0, 12.0],
            scale: 1.07,
        };
        let p = cloud();
        let q: Vec<_> = p.iter().map(|&x| truth.apply(x)).collect();
        let s = similarity(&p, &q).unwrap();
        for (a, b) in p.iter().zip(&q) {
            let r = s.apply(*a);
            assert!((0..3).all(|k| (r[k] - b[k]).abs() < 1e-9), "{r:?} vs {b:?}");
        }
        assert!((s.scale - 1.07).abs() < 1e-12);
        let k = rigid(&p, &q).unwrap();
        assert_eq!(k.scale, 1.0);
        assert!((k.angle_degrees() - truth.angle_degrees()).abs() < 1e-6);
        // The inverse undoes it.
        let back = s.inverse().apply(q[3]);
        assert!((0..3).all(|c| (back[c] - p[3][c]).abs() < 1e-9));
    }

    #[test]
    fn a_half_turn_is_found() {
        let truth = Similarity {
            rotation: rot(0.0, std::f64::consts::PI, 0.0),
            translation: [0.0; 3],
            scale: 1.0,
        };
        let p = cloud();
        let q: Vec<_> = p.iter().map(|&x| truth.apply(x)).collect();
        let s = rigid(&p, &q).unwrap();
        assert!((s.angle_degrees() - 180.0).abs() < 1e-6);
    }

    #[test]
    fn degenerate_inputs_are_refused() {
        assert_eq!(
            rigid(&[[0.0; 3]; 2], &[[0.0; 3]; 2]),
            Err(RigidError::TooFew(2))
        );
        let line: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, 0.0, 0.0]).collect();
        assert_eq!(rigid(&line, &line), Err(RigidError::Degenerate));
        let same = vec![[1.0, 2.0, 3.0]; 5];
        assert_eq!(rigid(&same, &same), Err(RigidError::Degenerate));
    }
}
