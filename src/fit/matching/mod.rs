//! The 3D-to-3D matching of the generic mesh onto a speaker's neutral fleshpoints (the paper's
//! §3.2).
//!
//! `T = similarity ∘ octree spline` ([`Deformation`]): the similarity (rotation, translation,
//! uniform scale) comes from the feature-point pairs in closed form (Horn); the octree spline
//! is refined level by level where fleshpoints stay far from the surface. The cost (paper eq. 3)
//!
//! ```text
//! E(d) = Σ_i (n_i·(T(x_i) − q_i))²  +  Rw Σ_j ‖T(v_j) − r_j‖²  +  Σ_l w_l Σ_(c,c') ‖d_c − d_c'‖²
//! ```
//!
//! sums, over all fleshpoints `q_i`, the squared point-to-plane distance to the deformed surface
//! of their part at their current projection `x_i` (a barycentric point of one triangle;
//! `n_i` the unit direction from `x_i` to `q_i`, which inside a face is the deformed
//! triangle's normal, and at an edge or the mesh border the distance's gradient); over the pairs, the distance between the deformed
//! generic vertex and its fleshpoint; and over neighbouring control points of each level
//! (6-neighbourhood; a neighbour outside the free set counts as a zero), their squared
//! difference with `w_l = regularisation · 2⁻ˡ` — the membrane energy ∫‖∇D‖² of the level's
//! spline, which for cubes of side `h` is `Σ ‖Δd‖²·h`: smaller cubes may deform more, and the
//! field stays continuous. For fixed projections every term is linear in the displacements, so
//! each Levenberg–Marquardt iteration solves one sparse system `(JᵀJ + R + λ·diag) d = …`
//! ([`SpdSystem`]), then re-projects every fleshpoint through the refit BVH and accepts the
//! step only if the true cost fell (else λ grows tenfold and the step is retried).
//!
//! *Length.* About 840 lines besides the tests: the cost, its Jacobian and the Levenberg–Marquardt
//! loop share one `Problem` and are read together; the field and the projections have their own
//! modules.

#![allow(clippy::needless_range_loop)]

mod octree;
pub mod prior;
pub mod project;
pub mod score;

use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};
use std::time::Instant;

use glam::DVec3;

pub use octree::{Deformation, Level};

use crate::fit::sparse::{SparseError, SpdSystem};
use crate::linalg::rigid::{similarity, RigidError};
use crate::model::mesh::MeshSet;
use project::Surface;

/// What is matched: the generic head and the speaker's neutral markers.
#[derive(Clone, Debug)]
pub struct MatchInput<'a> {
    /// The generic head (mm, bite-plane frame).
    pub mesh: &'a MeshSet,
    /// Every marker of the neutral configuration.
    pub fleshpoints: Vec<Fleshpoint>,
    /// Feature-point pairings.
    pub pairs: Vec<Pair>,
}

/// A marker and the part of the mesh on whose surface it lies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fleshpoint {
    pub position: [f64; 3],
    pub part: usize,
}

/// A fleshpoint paired with a generic vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair {
    /// Index into [`MatchInput::fleshpoints`].
    pub fleshpoint: usize,
    pub part: usize,
    pub vertex: u32,
}

/// Parameters of the matching.
#[derive(Clone, Debug, PartialEq)]
pub struct MatchOptions {
    /// Weight `Rw` of the paired feature points (the paper's Table 1: 0, 1, 10).
    pub rw: f64,
    /// Most levels of the octree (level 0 is the bounding cube). Default 7: cubes of
    /// `h₀/64`, about 4 mm on a head.
    pub max_levels: usize,
    /// A cube is subdivided where a fleshpoint's distance to the surface (or, with `rw > 0`, a
    /// pair's distance) exceeds this after its level converged, mm. Default 0.15.
    pub subdivision_mm: f64,
    /// Most Levenberg–Marquardt iterations per level. Default 4.
    pub iterations: usize,
    /// A level has converged when an iteration lowers the cost by less than this fraction.
    /// Default 0.01.
    pub tolerance: f64,
    /// Weight of the smoothness term at level 0 (halved at every level). Default 0.3.
    pub regularisation: f64,
    /// Initial Levenberg–Marquardt damping λ (relative to the diagonal). Default 1e-4.
    pub damping: f64,
    /// How many of the finest levels are solved for together; coarser levels, converged
    /// before, are held (coarse-to-fine). Default 1: the normal equations stay sparse (a
    /// level-0 control point touches every residual, so freeing all levels makes them dense:
    /// 2.6 s instead of 0.15 s on f1), and on f1/m1 the errors were no worse than with 2.
    pub free_levels: usize,
}

impl Default for MatchOptions {
    fn default() -> MatchOptions {
        MatchOptions {
            rw: 1.0,
            max_levels: 7,
            subdivision_mm: 0.15,
            iterations: 4,
            tolerance: 0.01,
            regularisation: 0.3,
            damping: 1e-4,
            free_levels: 1,
        }
    }
}

/// The state after one iteration (the paper's Table 1 columns, and the octree's size).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MatchIteration {
    pub rw: f64,
    /// 0: the similarity alone; then one per Levenberg–Marquardt iteration, over all levels.
    pub iteration: usize,
    /// Fleshpoints to the matched surface of their part (mm).
    pub all_mean_mm: f64,
    pub all_max_mm: f64,
    /// `‖T(v_j) − q_j‖` over the pairs (mm).
    pub feature_mean_mm: f64,
    pub feature_max_mm: f64,
    /// Since the start of the matching.
    pub seconds: f64,
    pub levels: usize,
    pub cubes: usize,
}

/// A fleshpoint's closest point on the matched surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    pub part: usize,
    pub triangle: u32,
    pub barycentric: [f64; 3],
    pub distance_mm: f64,
}

/// The matched head.
#[derive(Clone, Debug)]
pub struct MatchResult {
    pub field: Deformation,
    /// Every part of the mesh deformed by `T` (mm).
    pub positions: Vec<Vec<[f64; 3]>>,
    pub history: Vec<MatchIteration>,
    /// Per fleshpoint, in input order.
    pub projections: Vec<Projection>,
}

/// Why the matching could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MatchError {
    #[error("{0} feature-point pairs given; the matching needs at least 3")]
    TooFewPairs(usize),
    #[error("{0} is not a finite number")]
    NotFinite(String),
    #[error("{what} refers to part {part}, but the mesh has {parts} parts")]
    PartOutOfRange {
        what: String,
        part: usize,
        parts: usize,
    },
    #[error("pair {pair} refers to vertex {vertex} of part {part}, which has {count} vertices")]
    VertexOutOfRange {
        pair: usize,
        part: usize,
        vertex: u32,
        count: usize,
    },
    #[error("pair {pair} refers to fleshpoint {fleshpoint}, but there are {count}")]
    FleshpointOutOfRange {
        pair: usize,
        fleshpoint: usize,
        count: usize,
    },
    #[error("{0}")]
    Missing(String),
    #[error("part {0} carries fleshpoints but has no valid triangle to project them on")]
    NoSurface(usize),
    #[error("the feature points give no initial similarity: {0}")]
    Similarity(#[from] RigidError),
    #[error("the normal equations of the matching could not be solved: {0}")]
    Solve(#[from] SparseError),
}

/// A fast hasher for the integer keys of the assembly.
#[derive(Default)]
struct IntHasher(u64);

impl Hasher for IntHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
    fn write_u64(&mut self, n: u64) {
        self.0 = (self.0.rotate_left(5) ^ n).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<IntHasher>>;

/// The free control points: (level, lattice position) ↔ unknown index.
struct Unknowns {
    /// The first free level; coarser ones are held at their current displacements.
    first: usize,
    index: HashMap<(usize, [i32; 3]), usize>,
    nodes: Vec<(usize, [i32; 3])>,
}

impl Unknowns {
    /// The control points of levels `first..` at the corners of their active cubes.
    fn new(field: &Deformation, first: usize) -> Unknowns {
        let mut nodes: Vec<(usize, [i32; 3])> = Vec::new();
        let mut index = HashMap::new();
        for (l, level) in field.levels.iter().enumerate().skip(first) {
            let mut set: Vec<[i32; 3]> = level
                .cubes
                .iter()
                .flat_map(|c| {
                    (0..8).map(move |k| {
                        [c[0] + (k & 1), c[1] + ((k >> 1) & 1), c[2] + ((k >> 2) & 1)]
                    })
                })
                .collect::<HashSet<_>>()
                .into_iter()
                .collect();
            set.sort();
            for n in set {
                index.insert((l, n), nodes.len());
                nodes.push((l, n));
            }
        }
        Unknowns {
            first,
            index,
            nodes,
        }
    }

    /// The unknowns touching `y`, with their weights, appended to `out` (merged by index).
    fn stencil(&self, field: &Deformation, y: [f64; 3], scale: f64, out: &mut Vec<(usize, f64)>) {
        for l in self.first..field.levels.len() {
            for (node, w) in field.stencil(l, y) {
                if w == 0.0 {
                    continue;
                }
                if let Some(&u) = self.index.get(&(l, node)) {
                    match out.iter_mut().find(|e| e.0 == u) {
                        Some(e) => e.1 += scale * w,
                        None => out.push((u, scale * w)),
                    }
                }
            }
        }
    }
}

/// Everything that changes with the displacements: deformed vertices, projections, costs.
struct State {
    hits: Vec<project::Hit>,
    /// Unit normal of the deformed triangle at each hit (zero when degenerate).
    normals: Vec<[f64; 3]>,
    feature: Vec<f64>,
    cost: f64,
}

struct Problem<'a> {
    input: &'a MatchInput<'a>,
    options: &'a MatchOptions,
    /// Generic vertices through the similarity, per part.
    y: Vec<Vec<[f64; 3]>>,
    /// Parts whose deformed surface is needed.
    used: Vec<bool>,
    surfaces: Vec<Option<Surface>>,
}

impl Problem<'_> {
    fn indices(&self, part: usize) -> &[u32] {
        &self.input.mesh.parts[part].indices
    }

    fn triangle(&self, part: usize, t: u32) -> [usize; 3] {
        let i = self.indices(part);
        let t = t as usize * 3;
        [i[t] as usize, i[t + 1] as usize, i[t + 2] as usize]
    }

    /// Deforms the used parts, refits their BVHs, projects every fleshpoint, and evaluates the
    /// cost of `field`.
    fn evaluate(&mut self, field: &Deformation) -> State {
        let deformed: Vec<Vec<[f64; 3]>> = self
            .y
            .iter()
            .zip(&self.used)
            .map(|(ys, &u)| {
                if u {
                    ys.iter().map(|&y| field.displace(y)).collect()
                } else {
                    Vec::new()
                }
            })
            .collect();
        for (s, d) in self.surfaces.iter_mut().zip(&deformed) {
            if let Some(s) = s {
                s.update(d);
            }
        }
        let mut hits = Vec::with_capacity(self.input.fleshpoints.len());
        let mut normals = Vec::with_capacity(hits.capacity());
        let mut cost = 0.0;
        for f in &self.input.fleshpoints {
            let s = self.surfaces[f.part]
                .as_ref()
                .expect("checked in match_mesh");
            let hit = s.project(f.position).unwrap_or(project::Hit {
                triangle: 0,
                barycentric: [1.0, 0.0, 0.0],
                point: f.position,
                distance: 0.0,
            });
            let [a, b, c] = self.triangle(f.part, hit.triangle);
            let d = &deformed[f.part];
            // The direction from the closest point to the fleshpoint: the face normal inside a
            // triangle, and at an edge or at the border of the mesh the true gradient of the
            // distance (a face normal there would let the point slide off for free).
            let r = DVec3::from(f.position) - DVec3::from(hit.point);
            let lr = r.length();
            let n = if lr > 1e-9 {
                (r / lr).to_array()
            } else {
                let [a, b, c] = [d[a], d[b], d[c]].map(DVec3::from);
                let n = (b - a).cross(c - a);
                let len = n.length();
                if len > 1e-12 {
                    (n / len).to_array()
                } else {
                    [0.0; 3]
                }
            };
            cost += hit.distance * hit.distance;
            hits.push(hit);
            normals.push(n);
        }
        let feature: Vec<f64> = self
            .input
            .pairs
            .iter()
            .map(|p| {
                DVec3::from(deformed[p.part][p.vertex as usize])
                    .distance(self.input.fleshpoints[p.fleshpoint].position.into())
            })
            .collect();
        cost += self.options.rw * feature.iter().map(|e| e * e).sum::<f64>();
        cost += self.smoothness(field);
        State {
            hits,
            normals,
            feature,
            cost,
        }
    }

    fn level_weight(&self, l: usize) -> f64 {
        self.options.regularisation / (1u64 << l) as f64
    }

    /// `Σ_l w_l Σ_edges ‖d_c − d_c'‖²`, a missing control point counting as zero.
    fn smoothness(&self, field: &Deformation) -> f64 {
        let mut e = 0.0;
        for (l, level) in field.levels.iter().enumerate() {
            let w = self.level_weight(l);
            for (n, d) in &level.nodes {
                for k in 0..3 {
                    for s in [-1, 1] {
                        let mut m = *n;
                        m[k] += s;
                        match level.nodes.get(&m) {
                            // Each free–free edge is met twice.
                            Some(o) => e += 0.5 * w * DVec3::from(*d).distance((*o).into()).powi(2),
                            None => e += w * DVec3::from(*d).length().powi(2),
                        }
                    }
                }
            }
        }
        e
    }

    /// The normal equations at the projections of `state`: lower-triangle triplets of `H`
    /// (data + smoothness), and `g` with the minimiser of the quadratic model at `H·d = −g`.
    fn assemble(
        &self,
        field: &Deformation,
        unknowns: &Unknowns,
        state: &State,
    ) -> (Vec<(usize, usize, f64)>, Vec<f64>) {
        let n = unknowns.nodes.len();
        let mut blocks: FastMap<u64, [f64; 9]> = FastMap::default();
        let mut g = vec![0.0; 3 * n];
        let mut add = |a: usize, b: usize, m: [f64; 9]| {
            let (a, b) = if a >= b { (a, b) } else { (b, a) };
            let e = blocks
                .entry(((a as u64) << 32) | b as u64)
                .or_insert([0.0; 9]);
            for k in 0..9 {
                e[k] += m[k];
            }
        };
        let mut st: Vec<(usize, f64)> = Vec::new();
        // Fleshpoints, point to plane.
        for (i, f) in self.input.fleshpoints.iter().enumerate() {
            let (hit, nrm) = (&state.hits[i], state.normals[i]);
            if nrm == [0.0; 3] {
                continue;
            }
            let tri = self.triangle(f.part, hit.triangle);
            st.clear();
            let mut x0 = [0.0; 3];
            for (k, &v) in tri.iter().enumerate() {
                let y = self.y[f.part][v];
                let held = field.displace_levels(y, unknowns.first);
                let b = hit.barycentric[k];
                for c in 0..3 {
                    x0[c] += b * held[c];
                }
                unknowns.stencil(field, y, b, &mut st);
            }
            let a0 = DVec3::from(nrm).dot(DVec3::from(x0) - DVec3::from(f.position));
            let nn: [f64; 9] = std::array::from_fn(|k| nrm[k / 3] * nrm[k % 3]);
            for (p, &(u, wu)) in st.iter().enumerate() {
                for c in 0..3 {
                    g[3 * u + c] += wu * a0 * nrm[c];
                }
                for &(v, wv) in &st[..=p] {
                    add(u, v, nn.map(|x| x * wu * wv));
                }
            }
        }
        // Pairs, point to point.
        let rw = self.options.rw;
        if rw > 0.0 {
            for p in &self.input.pairs {
                let y = self.y[p.part][p.vertex as usize];
                let held = field.displace_levels(y, unknowns.first);
                let r0 = (DVec3::from(held)
                    - DVec3::from(self.input.fleshpoints[p.fleshpoint].position))
                .to_array();
                st.clear();
                unknowns.stencil(field, y, 1.0, &mut st);
                for (i, &(u, wu)) in st.iter().enumerate() {
                    for c in 0..3 {
                        g[3 * u + c] += rw * wu * r0[c];
                    }
                    for &(v, wv) in &st[..=i] {
                        let s = rw * wu * wv;
                        add(u, v, [s, 0.0, 0.0, 0.0, s, 0.0, 0.0, 0.0, s]);
                    }
                }
            }
        }
        // Smoothness: an edge to a fixed control point penalises the free one alone; a small
        // ridge keeps control points without data or neighbours determined.
        let eye = |s: f64| [s, 0.0, 0.0, 0.0, s, 0.0, 0.0, 0.0, s];
        for (u, &(l, node)) in unknowns.nodes.iter().enumerate() {
            let w = self.level_weight(l);
            let mut diag = 1e-9 * w;
            for k in 0..3 {
                for s in [-1, 1] {
                    let mut m = node;
                    m[k] += s;
                    diag += w;
                    if let Some(&v) = unknowns.index.get(&(l, m)) {
                        if v < u {
                            add(u, v, eye(-w));
                        }
                        // The free–free edge gives +w on both diagonals, each counted here.
                    }
                }
            }
            add(u, u, eye(diag));
        }
        let mut t = Vec::with_capacity(blocks.len() * 9);
        for (key, m) in blocks {
            let (a, b) = ((key >> 32) as usize, (key & 0xffff_ffff) as usize);
            for r in 0..3 {
                for c in 0..3 {
                    if a == b && c > r {
                        continue;
                    }
                    t.push((3 * a + r, 3 * b + c, m[3 * r + c]));
                }
            }
        }
        (t, g)
    }

    fn iteration(
        &self,
        state: &State,
        field: &Deformation,
        iteration: usize,
        start: Instant,
    ) -> MatchIteration {
        let d: Vec<f64> = state.hits.iter().map(|h| h.distance).collect();
        let mean = |v: &[f64]| {
            if v.is_empty() {
                0.0
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        MatchIteration {
            rw: self.options.rw,
            iteration,
            all_mean_mm: mean(&d),
            all_max_mm: max(&d),
            feature_mean_mm: mean(&state.feature),
            feature_max_mm: max(&state.feature),
            seconds: start.elapsed().as_secs_f64(),
            levels: field.level_count(),
            cubes: field.cube_count(),
        }
    }
}

/// The similarity (Horn) from the pairs' generic vertices, placed by `vertex`, to their
/// fleshpoints.
fn pair_similarity(
    input: &MatchInput,
    vertex: impl Fn(&Pair) -> [f64; 3],
) -> Result<crate::linalg::rigid::Similarity, MatchError> {
    let from: Vec<[f64; 3]> = input.pairs.iter().map(vertex).collect();
    let to: Vec<[f64; 3]> = input
        .pairs
        .iter()
        .map(|p| input.fleshpoints[p.fleshpoint].position)
        .collect();
    Ok(similarity(&from, &to)?)
}

fn check(input: &MatchInput, options: &MatchOptions) -> Result<(), MatchError> {
    let parts = input.mesh.parts.len();
    if input.pairs.len() < 3 {
        return Err(MatchError::TooFewPairs(input.pairs.len()));
    }
    for (name, v) in [
        ("rw", options.rw),
        ("subdivision_mm", options.subdivision_mm),
        ("tolerance", options.tolerance),
        ("regularisation", options.regularisation),
        ("damping", options.damping),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(MatchError::NotFinite(format!(
                "option {name} = {v} (≥ 0 expected)"
            )));
        }
    }
    for (i, f) in input.fleshpoints.iter().enumerate() {
        if f.position.iter().any(|x| !x.is_finite()) {
            return Err(MatchError::NotFinite(format!(
                "fleshpoint {i} at {:?}",
                f.position
            )));
        }
        if f.part >= parts {
            return Err(MatchError::PartOutOfRange {
                what: format!("fleshpoint {i}"),
                part: f.part,
                parts,
            });
        }
    }
    for (i, p) in input.pairs.iter().enumerate() {
        if p.part >= parts {
            return Err(MatchError::PartOutOfRange {
                what: format!("pair {i}"),
                part: p.part,
                parts,
            });
        }
        let count = input.mesh.parts[p.part].positions.len();
        if p.vertex as usize >= count {
            return Err(MatchError::VertexOutOfRange {
                pair: i,
                part: p.part,
                vertex: p.vertex,
                count,
            });
        }
        if p.fleshpoint >= input.fleshpoints.len() {
            return Err(MatchError::FleshpointOutOfRange {
                pair: i,
                fleshpoint: p.fleshpoint,
                count: input.fleshpoints.len(),
            });
        }
    }
    for (pi, part) in input.mesh.parts.iter().enumerate() {
        if let Some(v) = part
            .positions
            .iter()
            .find(|p| p.iter().any(|x| !x.is_finite()))
        {
            return Err(MatchError::NotFinite(format!(
                "a vertex of part {pi} at {v:?}"
            )));
        }
        if let Some(&i) = part
            .indices
            .iter()
            .find(|&&i| i as usize >= part.positions.len())
        {
            return Err(MatchError::NotFinite(format!(
                "triangle index {i} of part {pi} (it has {} vertices)",
                part.positions.len()
            )));
        }
    }
    Ok(())
}

/// Matches the generic mesh onto the fleshpoints (see the module doc). `progress` sees every
/// entry of the history as it is made.
pub fn match_mesh(
    input: &MatchInput,
    options: &MatchOptions,
    progress: &mut dyn FnMut(&MatchIteration),
) -> Result<MatchResult, MatchError> {
    let start = Instant::now();
    check(input, options)?;
    let mesh = input.mesh;
    let sim = pair_similarity(input, |p| {
        mesh.parts[p.part].positions[p.vertex as usize].map(f64::from)
    })?;
    let y: Vec<Vec<[f64; 3]>> = mesh
        .parts
        .iter()
        .map(|p| {
            p.positions
                .iter()
                .map(|v| sim.apply(v.map(|x| x as f64)))
                .collect()
        })
        .collect();
    // The bounding cube of the mesh (and the fleshpoints), 2 % margin.
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in y
        .iter()
        .flatten()
        .chain(input.fleshpoints.iter().map(|f| &f.position))
    {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let side = (0..3).map(|k| hi[k] - lo[k]).fold(1.0, f64::max) * 1.02;
    let origin: [f64; 3] = std::array::from_fn(|k| 0.5 * (lo[k] + hi[k]) - 0.5 * side);
    let mut used = vec![false; mesh.parts.len()];
    for f in &input.fleshpoints {
        used[f.part] = true;
    }
    for p in &input.pairs {
        used[p.part] = true;
    }
    let mut surfaces: Vec<Option<Surface>> = Vec::with_capacity(mesh.parts.len());
    for (pi, part) in mesh.parts.iter().enumerate() {
        let carries = input.fleshpoints.iter().any(|f| f.part == pi);
        let s = if carries {
            Some(Surface::new(&y[pi], &part.indices).ok_or(MatchError::NoSurface(pi))?)
        } else {
            None
        };
        surfaces.push(s);
    }
    let mut problem = Problem {
        input,
        options,
        y,
        used,
        surfaces,
    };
    let mut field = Deformation {
        similarity: sim,
        origin,
        side,
        levels: vec![Level {
            cubes: [[0, 0, 0]].into_iter().collect(),
            nodes: HashMap::new(),
        }],
    };
    let mut state = problem.evaluate(&field);
    let mut history = vec![problem.iteration(&state, &field, 0, start)];
    progress(&history[0]);
    let mut lambda = options.damping;
    let mut iteration = 0;
    loop {
        let first = field
            .levels
            .len()
            .saturating_sub(options.free_levels.max(1));
        let unknowns = Unknowns::new(&field, first);
        for _ in 0..options.iterations.max(1) {
            let (triplets, g) = problem.assemble(&field, &unknowns, &state);
            let n = 3 * unknowns.nodes.len();
            let current: Vec<f64> = unknowns
                .nodes
                .iter()
                .flat_map(|(l, node)| {
                    field.levels[*l]
                        .nodes
                        .get(node)
                        .copied()
                        .unwrap_or([0.0; 3])
                })
                .collect();
            let diag: Vec<f64> = {
                let mut d = vec![0.0; n];
                for &(r, c, v) in &triplets {
                    if r == c {
                        d[r] += v;
                    }
                }
                d
            };
            let mut system: Option<SpdSystem> = None;
            let mut accepted = None;
            for _ in 0..8 {
                // (H + λ·diag H) d = −g + λ·diag H · d_current.
                let mut t = triplets.clone();
                t.extend((0..n).map(|i| (i, i, lambda * diag[i])));
                match system.as_mut() {
                    Some(s) => s.refactor(&t.iter().map(|x| x.2).collect::<Vec<_>>())?,
                    None => system = Some(SpdSystem::from_triplets(n, &t)?),
                }
                let rhs: Vec<f64> = (0..n)
                    .map(|i| -g[i] + lambda * diag[i] * current[i])
                    .collect();
                let d = system.as_ref().expect("just set").solve(&rhs);
                let mut trial = field.clone();
                for (u, &(l, node)) in unknowns.nodes.iter().enumerate() {
                    trial.levels[l]
                        .nodes
                        .insert(node, [d[3 * u], d[3 * u + 1], d[3 * u + 2]]);
                }
                let s = problem.evaluate(&trial);
                if s.cost <= state.cost {
                    lambda = (lambda / 10.0).max(1e-12);
                    accepted = Some((trial, s));
                    break;
                }
                // A step that cannot lower the cost by more than the tolerance: converged.
                if (s.cost - state.cost) < options.tolerance * state.cost {
                    break;
                }
                lambda *= 10.0;
            }
            let Some((trial, s)) = accepted else {
                break;
            };
            let gain = (state.cost - s.cost) / state.cost.max(1e-300);
            field = trial;
            state = s;
            iteration += 1;
            let it = problem.iteration(&state, &field, iteration, start);
            progress(&it);
            history.push(it);
            if gain < options.tolerance {
                break;
            }
        }
        if field.levels.len() >= options.max_levels {
            break;
        }
        // Subdivide where the residual stays large.
        let l = field.levels.len();
        let mut cubes = HashSet::new();
        let mark = |field: &Deformation, x: [f64; 3], cubes: &mut HashSet<[i32; 3]>| {
            let c = field.cube_of(l, x);
            if field.levels[l - 1].cubes.contains(&c.map(|v| v / 2)) {
                cubes.insert(c);
            }
        };
        for (i, f) in input.fleshpoints.iter().enumerate() {
            let hit = &state.hits[i];
            if hit.distance > options.subdivision_mm {
                let tri = problem.triangle(f.part, hit.triangle);
                let mut x = [0.0; 3];
                for (k, &v) in tri.iter().enumerate() {
                    for c in 0..3 {
                        x[c] += hit.barycentric[k] * problem.y[f.part][v][c];
                    }
                }
                mark(&field, x, &mut cubes);
            }
        }
        if options.rw > 0.0 {
            for (j, p) in input.pairs.iter().enumerate() {
                if state.feature[j] > options.subdivision_mm {
                    mark(&field, problem.y[p.part][p.vertex as usize], &mut cubes);
                }
            }
        }
        if cubes.is_empty() {
            break;
        }
        field.levels.push(Level {
            cubes,
            nodes: HashMap::new(),
        });
        let it = problem.iteration(&state, &field, iteration, start);
        progress(&it);
        history.push(it);
    }
    let positions: Vec<Vec<[f64; 3]>> = problem
        .y
        .iter()
        .map(|ys| ys.iter().map(|&y| field.displace(y)).collect())
        .collect();
    let projections = input
        .fleshpoints
        .iter()
        .zip(&state.hits)
        .map(|(f, h)| Projection {
            part: f.part,
            triangle: h.triangle,
            barycentric: h.barycentric,
            distance_mm: h.distance,
        })
        .collect();
    Ok(MatchResult {
        field,
        positions,
        history,
        projections,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::mesh::Part;

    /// A sphere-like octahedron subdivided once, radius 50 mm.
    fn blob() -> MeshSet {
        let mut positions: Vec<[f32; 3]> = vec![
            [50.0, 0.0, 0.0],
            [-50.0, 0.0, 0.0],
            [0.0, 50.0, 0.0],
            [0.0, -50.0, 0.0],
            [0.0, 0.0, 50.0],
            [0.0, 0.0, -50.0],
        ];
        let faces = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let mut indices = Vec::new();
        let mut mid = HashMap::new();
        let mut midpoint = |a: u32, b: u32, positions: &mut Vec<[f32; 3]>| -> u32 {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (p, q) = (positions[a as usize], positions[b as usize]);
                let m: [f32; 3] = std::array::from_fn(|k| 0.5 * (p[k] + q[k]));
                let l = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
                positions.push(m.map(|x| 50.0 * x / l));
                positions.len() as u32 - 1
            })
        };
        for [a, b, c] in faces {
            let ab = midpoint(a, b, &mut positions);
            let bc = midpoint(b, c, &mut positions);
            let ca = midpoint(c, a, &mut positions);
            indices.extend([a, ab, ca, ab, b, bc, ca, bc, c, ab, bc, ca]);
        }
        MeshSet {
            parts: vec![Part {
                name: "skin".into(),
                positions,
                indices,
                ..Part::default()
            }],
        }
    }

    fn input(mesh: &MeshSet) -> MatchInput<'_> {
        // The blob scaled by 1.1, shifted, and bulged along +x; every vertex a fleshpoint.
        let fleshpoints: Vec<Fleshpoint> = mesh.parts[0]
            .positions
            .iter()
            .map(|p| {
                let b = if p[0] > 30.0 { 3.0 } else { 0.0 };
                Fleshpoint {
                    position: [
                        1.1 * p[0] as f64 + 5.0 + b,
                        1.1 * p[1] as f64,
                        1.1 * p[2] as f64 - 2.0,
                    ],
                    part: 0,
                }
            })
            .collect();
        let pairs = (0..6)
            .map(|i| Pair {
                fleshpoint: i,
                part: 0,
                vertex: i as u32,
            })
            .collect();
        MatchInput {
            mesh,
            fleshpoints,
            pairs,
        }
    }

    #[test]
    fn matches_a_scaled_bulged_blob() {
        let mesh = blob();
        let input = input(&mesh);
        let r = match_mesh(&input, &MatchOptions::default(), &mut |_| {}).unwrap();
        let (first, last) = (r.history[0], *r.history.last().unwrap());
        assert!((r.field.similarity.scale - 1.1).abs() < 0.05);
        assert!(
            last.all_mean_mm < 0.3 * first.all_mean_mm,
            "{first:?} {last:?}"
        );
        assert!(last.all_mean_mm < 0.3, "{last:?}");
        assert_eq!(r.projections.len(), input.fleshpoints.len());
        // The field agrees with the positions it produced.
        let p = mesh.parts[0].positions[7].map(|x| x as f64);
        let t = r.field.apply(p);
        for k in 0..3 {
            assert!((t[k] - r.positions[0][7][k]).abs() < 1e-9);
        }
    }

    #[test]
    fn bad_input_is_a_clear_error() {
        let mesh = blob();
        let options = MatchOptions::default();
        let run = |i: &MatchInput| match_mesh(i, &options, &mut |_| {}).unwrap_err();
        let mut i = input(&mesh);
        i.pairs.truncate(2);
        assert_eq!(run(&i), MatchError::TooFewPairs(2));
        let mut i = input(&mesh);
        i.fleshpoints[3].position[1] = f64::NAN;
        assert!(matches!(run(&i), MatchError::NotFinite(_)));
        let mut i = input(&mesh);
        i.fleshpoints[3].part = 4;
        assert!(matches!(
            run(&i),
            MatchError::PartOutOfRange { part: 4, .. }
        ));
        let mut i = input(&mesh);
        i.pairs[1].vertex = 9999;
        assert!(matches!(
            run(&i),
            MatchError::VertexOutOfRange { vertex: 9999, .. }
        ));
        let mut i = input(&mesh);
        i.pairs[1].fleshpoint = 9999;
        assert!(matches!(run(&i), MatchError::FleshpointOutOfRange { .. }));
        assert!(run(&{
            let mut i = input(&mesh);
            i.pairs.truncate(2);
            i
        })
        .to_string()
        .contains("at least 3"));
    }
}
