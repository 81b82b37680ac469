//! The deformation field: a similarity followed by a hierarchy of trilinear transformations
//! (octree splines, Szeliski & Lavallée 1996).
//!
//! Level `l` cuts the bounding cube (side `h₀`) into cubes of side `h₀/2ˡ`; its field is a
//! regular lattice of tent functions (trilinear B-splines) whose control points carry
//! displacements, so inside one cube the displacement is the trilinear interpolation of its
//! eight corners (the basis 1, x, y, z, xy, yz, zx, xyz). Only some cubes are *active* (level 0:
//! the whole cube; level `l + 1`: children of active cubes where the residual stayed large);
//! the unknowns are the control points at the corners of active cubes, every other control
//! point of the lattice is held at zero.
//!
//! Why a full lattice with fixed zeros rather than an adaptive octree with hanging nodes tied to
//! their larger neighbour: each level's field is then one continuous trilinear spline over the
//! whole space, so the sum over levels has no cracks by construction — no constraint equations,
//! no special cases at faces or edges of unequal cubes — and a control point that lies on the
//! boundary of the active region simply fades out over one cube. The price is some redundancy
//! between levels (a coarse displacement can also be made of fine ones), which the per-level
//! regularisation resolves in favour of the coarse levels.

use std::collections::{HashMap, HashSet};

use crate::linalg::rigid::Similarity;

/// One level of the hierarchy.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Level {
    /// Active cubes, by integer lattice position (`0 ≤ i < 2ˡ` per axis).
    pub cubes: HashSet<[i32; 3]>,
    /// Displacements (mm) of the free control points, by lattice position (`0 ≤ i ≤ 2ˡ`).
    pub nodes: HashMap<[i32; 3], [f64; 3]>,
}

/// `T(p) = y + Σ_l Σ_c φ_{l,c}(y)·d_{l,c}` with `y = S(p)`: the similarity `S` first, then the
/// octree spline displacements, which live in the speaker's frame (mm).
#[derive(Clone, Debug, PartialEq)]
pub struct Deformation {
    pub similarity: Similarity,
    /// Minimum corner of the bounding cube, in the speaker's frame (mm).
    pub origin: [f64; 3],
    /// Side `h₀` of the bounding cube (mm).
    pub side: f64,
    pub levels: Vec<Level>,
}

impl Deformation {
    /// The deformed position of a point of the generic mesh.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        self.displace(self.similarity.apply(p))
    }

    /// `y + D(y)` for a point already through the similarity.
    pub fn displace(&self, y: [f64; 3]) -> [f64; 3] {
        self.displace_levels(y, self.levels.len())
    }

    /// `y` plus the displacements of the levels below `end`.
    pub fn displace_levels(&self, y: [f64; 3], end: usize) -> [f64; 3] {
        let mut out = y;
        for (l, level) in self.levels.iter().enumerate().take(end) {
            if level.nodes.is_empty() {
                continue;
            }
            for (node, w) in self.stencil(l, y) {
                if let Some(d) = level.nodes.get(&node) {
                    for k in 0..3 {
                        out[k] += w * d[k];
                    }
                }
            }
        }
        out
    }

    /// Number of levels.
    pub fn level_count(&self) -> usize {
        self.levels.len()
    }

    /// Active cubes over all levels.
    pub fn cube_count(&self) -> usize {
        self.levels.iter().map(|l| l.cubes.len()).sum()
    }

    /// Side of a cube of level `l` (mm).
    pub fn cube_side(&self, l: usize) -> f64 {
        self.side / (1u64 << l) as f64
    }

    /// The cube of level `l` that holds `y` (clamped into the bounding cube).
    pub fn cube_of(&self, l: usize, y: [f64; 3]) -> [i32; 3] {
        let n = 1i32 << l;
        let h = self.cube_side(l);
        std::array::from_fn(|k| (((y[k] - self.origin[k]) / h).floor() as i32).clamp(0, n - 1))
    }

    /// The eight control points of level `l` whose tent functions are non-zero at `y`, with
    /// their weights (summing to 1). Outside the bounding cube the field is held constant.
    pub fn stencil(&self, l: usize, y: [f64; 3]) -> [([i32; 3], f64); 8] {
        let h = self.cube_side(l);
        let c = self.cube_of(l, y);
        let f: [f64; 3] =
            std::array::from_fn(|k| ((y[k] - self.origin[k]) / h - c[k] as f64).clamp(0.0, 1.0));
        std::array::from_fn(|corner| {
            let bit = |k: usize| (corner >> k) & 1;
            let mut w = 1.0;
            let mut node = c;
            for k in 0..3 {
                if bit(k) == 1 {
                    w *= f[k];
                    node[k] += 1;
                } else {
                    w *= 1.0 - f[k];
                }
            }
            (node, w)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> Deformation {
        Deformation {
            similarity: Similarity::IDENTITY,
            origin: [-10.0, -10.0, -10.0],
            side: 20.0,
            levels: vec![Level::default(), Level::default()],
        }
    }

    #[test]
    fn stencil_is_a_partition_of_unity_and_reproduces_linear_fields() {
        let t = field();
        for l in 0..2 {
            for p in [[0.3, -4.0, 7.7], [-10.0, 10.0, 0.0], [9.99, 2.5, -3.3]] {
                let s = t.stencil(l, p);
                let sum: f64 = s.iter().map(|x| x.1).sum();
                assert!((sum - 1.0).abs() < 1e-12);
                // Σ w·x_node = p (trilinear interpolation is exact on linear functions).
                let h = t.cube_side(l);
                for k in 0..3 {
                    let x: f64 = s.iter().map(|(n, w)| w * (-10.0 + h * n[k] as f64)).sum();
                    assert!(
                        (x - p[k]).abs() < 1e-9,
                        "level {l} axis {k}: {x} vs {}",
                        p[k]
                    );
                }
            }
        }
    }

    #[test]
    fn fine_levels_are_continuous_across_cube_faces() {
        let mut t = field();
        t.levels[1].nodes.insert([1, 1, 1], [1.0, 2.0, -1.0]);
        // x = 0 is the face between cubes 0 and 1 of level 1; approach it from both sides.
        let a = t.displace([-1e-9, 1.0, 2.0]);
        let b = t.displace([1e-9, 1.0, 2.0]);
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-6);
        }
        // At the control point itself, the full displacement.
        assert_eq!(t.displace([0.0, 0.0, 0.0]), [1.0, 2.0, -1.0]);
        // One cube away, nothing.
        assert_eq!(t.displace([-10.0, 0.0, 0.0]), [-10.0, 0.0, 0.0]);
    }
}
