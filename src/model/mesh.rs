//! In-memory triangle meshes with morph targets, in millimetres in the bite-plane frame.
//!
//! A [`MeshSet`] is what a `.glb` of this project holds: named parts (skin, upper and lower teeth,
//! tongue, eyes), each a [`Part`] with its own morph targets stored as position deltas.

use crate::params::{Params, NAMES, N_PARAMS};

/// One morph target: a position delta per vertex (mm), and optionally a normal delta.
#[derive(Clone, Debug, PartialEq)]
pub struct MorphTarget {
    pub name: String,
    pub deltas: Vec<[f32; 3]>,
}

/// One named part of a head: a triangle list with UVs, smooth normals and morph targets.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Part {
    pub name: String,
    /// Vertex positions in mm, bite-plane frame (x left, y up, z forward).
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals (may be empty: then computed from the triangles).
    pub normals: Vec<[f32; 3]>,
    /// Texture coordinates (glTF convention: origin top-left); may be empty.
    pub uvs: Vec<[f32; 2]>,
    /// Triangle list, three indices per triangle.
    pub indices: Vec<u32>,
    pub targets: Vec<MorphTarget>,
    /// Linear RGBA base colour for viewers (and for parts without a texture).
    pub base_color: [f32; 4],
}

/// The parts of one head (a `.glb` file), in file order.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct MeshSet {
    pub parts: Vec<Part>,
}

impl Part {
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// The target with this name.
    pub fn target(&self, name: &str) -> Option<&MorphTarget> {
        self.targets.iter().find(|t| t.name == name)
    }

    /// Axis-aligned bounds (min, max) in mm; `None` for an empty part.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        bounds_of(&self.positions)
    }

    /// Area-weighted smooth normals of the triangles (what the GPU pass recomputes per frame).
    pub fn compute_normals(positions: &[[f32; 3]], indices: &[u32]) -> Vec<[f32; 3]> {
        let mut acc = vec![[0.0f64; 3]; positions.len()];
        for t in indices.chunks_exact(3) {
            let [a, b, c] = [t[0] as usize, t[1] as usize, t[2] as usize];
            let (pa, pb, pc) = (positions[a], positions[b], positions[c]);
            let e1 = [
                (pb[0] - pa[0]) as f64,
                (pb[1] - pa[1]) as f64,
                (pb[2] - pa[2]) as f64,
            ];
            let e2 = [
                (pc[0] - pa[0]) as f64,
                (pc[1] - pa[1]) as f64,
                (pc[2] - pa[2]) as f64,
            ];
            let n = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            for v in [a, b, c] {
                for k in 0..3 {
                    acc[v][k] += n[k];
                }
            }
        }
        acc.iter()
            .map(|n| {
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if l > 0.0 {
                    [(n[0] / l) as f32, (n[1] / l) as f32, (n[2] / l) as f32]
                } else {
                    [0.0, 0.0, 1.0]
                }
            })
            .collect()
    }
}

impl MeshSet {
    /// The part with this name.
    pub fn part(&self, name: &str) -> Option<&Part> {
        self.parts.iter().find(|p| p.name == name)
    }

    pub fn part_mut(&mut self, name: &str) -> Option<&mut Part> {
        self.parts.iter_mut().find(|p| p.name == name)
    }

    /// Bounds over every part, in mm.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let all: Vec<[f32; 3]> = self
            .parts
            .iter()
            .flat_map(|p| p.positions.iter().copied())
            .collect();
        bounds_of(&all)
    }
}

/// Axis-aligned bounds of a point list.
pub fn bounds_of(points: &[[f32; 3]]) -> Option<([f32; 3], [f32; 3])> {
    let first = *points.first()?;
    let mut lo = first;
    let mut hi = first;
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    Some((lo, hi))
}
/// The deformed positions of a part for parameters `a` (CPU reference: P = M + Σ a_k A_k).
pub fn deform(part: &Part, a: &Params) -> Vec<[f32; 3]> {
    let mut out = part.positions.clone();
    for t in &part.targets {
        if let Some(k) = NAMES.iter().position(|n| *n == t.name) {
            if k < N_PARAMS && a[k] != 0.0 {
                for (p, d) in out.iter_mut().zip(&t.deltas) {
                    for c in 0..3 {
                        p[c] += a[k] as f32 * d[c];
                    }
                }
            }
        }
    }
    out
}

/// The connected pieces of `n` elements joined by `links`: for each element, the smallest
/// element of its piece (union–find, the smaller root kept, paths halved).
pub fn components(n: usize, links: impl IntoIterator<Item = (usize, usize)>) -> Vec<usize> {
    fn root(parent: &mut [usize], mut v: usize) -> usize {
        while parent[v] != v {
            parent[v] = parent[parent[v]];
            v = parent[v];
        }
        v
    }
    let mut parent: Vec<usize> = (0..n).collect();
    for (a, b) in links {
        let (a, b) = (root(&mut parent, a), root(&mut parent, b));
        parent[a.max(b)] = a.min(b);
    }
    (0..n).map(|v| root(&mut parent, v)).collect()
}

/// Vertices at the same position (UV seams) share one unknown: `unique[v]` and the count.
pub fn weld(positions: &[[f64; 3]]) -> (Vec<usize>, usize) {
    let mut map: std::collections::HashMap<[i64; 3], usize> = std::collections::HashMap::new();
    let mut unique = Vec::with_capacity(positions.len());
    for p in positions {
        let key = p.map(|v| (v * 1e4).round() as i64);
        let n = map.len();
        unique.push(*map.entry(key).or_insert(n));
    }
    let n = map.len();
    (unique, n)
}
