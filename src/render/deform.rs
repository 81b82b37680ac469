//! The clone's deformation `P = M + Σ a_k·A_k` with smooth normals recomputed from the deformed
//! triangles: the data laid out for the GPU ([`DeformData`]), the compute pass ([`GpuDeform`],
//! `shaders/deform.wgsl`) and a CPU reference of the same maths ([`deform_cpu`]).
//!
//! After the six parameters the pass adds the lip seal of a clone of the generic head
//! ([`crate::model::seal`]: the lips brought together across the mouth once they meet at the
//! middle, weights from the six parameters). The same pass adds the channel Face Units (eyelids, eye rotation: [`FaceUnits`]) with the
//! weights of a [`Pose`], after the six parameters, and turns the whole head by the pose's
//! rotation about a pivot in the neck; with the pose at rest both steps are skipped, so the
//! six-parameter frames are bit for bit what they are without units.
//!
//! Every part goes into one vertex array so that one dispatch deforms the whole head. Parts
//! without targets get zero deltas and an empty adjacency: they keep their neutral position and
//! normal (a box of teeth keeps its flat faces). For parts with targets, duplicates of one
//! position (UV seams, poles) are welded: each duplicate sums the triangles around all of them,
//! so no crease appears along a seam.

use std::collections::HashMap;

use wgpu::util::DeviceExt;

use glam::{Mat4, Vec3};

use super::units::FaceUnits;
use crate::channels::{Pose, N_UNITS};
use crate::model::seal::{LipSeal, N_SEAL};
use crate::model::{MeshSet, Part};
use crate::params::{Param, Params, N_PARAMS};

/// One deformed vertex as the GPU stores it (the draw pass reads this buffer).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuVertex {
    pub position: [f32; 4],
    pub normal: [f32; 4],
}

/// Where one part lies in the combined arrays.
#[derive(Clone, Debug, PartialEq)]
pub struct PartRange {
    pub name: String,
    pub first_vertex: u32,
    pub vertex_count: u32,
    pub first_index: u32,
    pub index_count: u32,
}

/// All parts of a mesh, concatenated, with target deltas and the welded adjacency.
#[derive(Clone, Debug, Default)]
pub struct DeformData {
    /// Neutral positions and normals.
    pub neutral: Vec<GpuVertex>,
    /// `targets[k * n + v]`: the delta of vertex `v` for parameter `k` (mm), w unused.
    pub targets: Vec<[f32; 4]>,
    /// CSR offsets, `n + 1` entries.
    pub offsets: Vec<u32>,
    /// Triangles (index of their first corner in `indices`) around each vertex.
    pub adjacency: Vec<u32>,
    /// Triangle list over the combined vertices.
    pub indices: Vec<u32>,
    pub parts: Vec<PartRange>,
    /// `units[u * n + v]`: the delta of vertex `v` for channel unit `u` (mm); empty without
    /// units.
    pub units: Vec<[f32; 4]>,
    /// The channel units' gaze mapping, when there are units.
    pub face_units: Option<FaceUnits>,
    /// The lip seal of a clone of the generic head, and its units: `seal[j * n + v]` the delta
    /// of vertex `v` for seal unit `j` (mm); empty without a seal.
    pub lip_seal: Option<LipSeal>,
    pub seal: Vec<[f32; 4]>,
}

impl DeformData {
    /// Lays out `mesh` (validated: target names are parameter names, counts agree).
    pub fn from_mesh(mesh: &MeshSet) -> DeformData {
        DeformData::with_units(mesh, None)
    }

    /// As [`DeformData::from_mesh`], with the channel units of `units` (whose parts are `mesh`'s).
    pub fn with_units(mesh: &MeshSet, units: Option<&FaceUnits>) -> DeformData {
        let n: usize = mesh.parts.iter().map(Part::vertex_count).sum();
        let mut d = DeformData {
            targets: vec![[0.0; 4]; N_PARAMS * n],
            units: if units.is_some() {
                vec![[0.0; 4]; N_UNITS * n]
            } else {
                Vec::new()
            },
            face_units: units.cloned(),
            ..Default::default()
        };
        let mut adjacency_lists: Vec<Vec<u32>> = vec![Vec::new(); n];
        for part in &mesh.parts {
            let first_vertex = d.neutral.len() as u32;
            let first_index = d.indices.len() as u32;
            let normals = if part.normals.len() == part.vertex_count() {
                part.normals.clone()
            } else {
                Part::compute_normals(&part.positions, &part.indices)
            };
            for (p, nrm) in part.positions.iter().zip(&normals) {
                d.neutral.push(GpuVertex {
                    position: [p[0], p[1], p[2], 1.0],
                    normal: [nrm[0], nrm[1], nrm[2], 0.0],
                });
            }
            for t in &part.targets {
                let Some(k) = Param::from_name(&t.name).map(Param::index) else {
                    continue;
                };
                for (v, delta) in t.deltas.iter().enumerate() {
                    d.targets[k * n + first_vertex as usize + v] =
                        [delta[0], delta[1], delta[2], 0.0];
                }
            }
            if let Some(units) = units {
                for u in 0..N_UNITS {
                    let Some(deltas) = units.deltas(&part.name, u) else {
                        continue;
                    };
                    for (v, delta) in deltas.iter().enumerate().take(part.vertex_count()) {
                        d.units[u * n + first_vertex as usize + v] =
                            [delta[0], delta[1], delta[2], 0.0];
                    }
                }
            }
            d.indices
                .extend(part.indices.iter().map(|&i| i + first_vertex));
            // A part moved by units alone (the eyeballs) keeps its neutral normals (turned with
            // the head): so a pose at rest draws exactly what no units draw.
            if !part.targets.is_empty() {
                add_welded_adjacency(part, first_vertex, first_index, &mut adjacency_lists);
            }
            d.parts.push(PartRange {
                name: part.name.clone(),
                first_vertex,
                vertex_count: part.vertex_count() as u32,
                first_index,
                index_count: part.indices.len() as u32,
            });
        }
        if let (Some(seal), Some(skin)) = (crate::model::seal::of_mesh(mesh), d.part("skin")) {
            let first = skin.first_vertex as usize;
            d.seal = vec![[0.0; 4]; N_SEAL * n];
            for j in 0..N_SEAL {
                for v in 0..seal.vertex_count() {
                    let t = seal.delta(j, v);
                    d.seal[j * n + first + v] = [t[0], t[1], t[2], 0.0];
                }
            }
            d.lip_seal = Some(seal);
        }
        d.offsets.push(0);
        for list in &adjacency_lists {
            d.adjacency.extend(list);
            d.offsets.push(d.adjacency.len() as u32);
        }
        d
    }

    pub fn vertex_count(&self) -> usize {
        self.neutral.len()
    }

    /// The range of the part with this name.
    pub fn part(&self, name: &str) -> Option<&PartRange> {
        self.parts.iter().find(|p| p.name == name)
    }
}

/// For each of `positions`, the first of them at the bit-identical position: vertices that UV
/// seams and poles repeat share it.
pub(crate) fn welded<'a>(positions: impl IntoIterator<Item = &'a [f32; 3]>) -> Vec<usize> {
    let mut first: HashMap<[u32; 3], usize> = HashMap::new();
    positions
        .into_iter()
        .enumerate()
        .map(|(v, p)| *first.entry(p.map(f32::to_bits)).or_insert(v))
        .collect()
}

/// The open edges of `triangles` over `positions`: edges that one triangle alone uses once the
/// corners are welded by position (UV seams repeat a position in several vertices), as pairs of
/// welded corners (the first vertex at each position), in order.
pub(crate) fn open_edges(
    positions: &[[f32; 3]],
    triangles: impl IntoIterator<Item = [u32; 3]>,
) -> Vec<(u32, u32)> {
    let welded: Vec<u32> = welded(positions).into_iter().map(|v| v as u32).collect();
    let mut uses: HashMap<(u32, u32), u32> = HashMap::new();
    for t in triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let (a, b) = (welded[a as usize], welded[b as usize]);
            *uses.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    let mut edges: Vec<(u32, u32)> = uses
        .into_iter()
        .filter(|&(_, n)| n == 1)
        .map(|(e, _)| e)
        .collect();
    edges.sort_unstable();
    edges
}

/// Appends, for every vertex of `part`, the triangles around it and around every other vertex of
/// the part at the bit-identical neutral position.
fn add_welded_adjacency(part: &Part, first_vertex: u32, first_index: u32, lists: &mut [Vec<u32>]) {
    let groups = welded(&part.positions);
    let mut group_tris: Vec<Vec<u32>> = vec![Vec::new(); part.positions.len()];
    for (t, tri) in part.indices.chunks_exact(3).enumerate() {
        let corner = first_index + 3 * t as u32;
        for &v in tri {
            let g = &mut group_tris[groups[v as usize]];
            // A triangle touching a group twice (degenerate) counts once.
            if g.last() != Some(&corner) {
                g.push(corner);
            }
        }
    }
    for (v, &g) in groups.iter().enumerate() {
        lists[first_vertex as usize + v] = group_tris[g].clone();
    }
}

/// Room for the seal units' weights in the uniform (`s`, after `a` and `u`: the shader reads the
/// three as one array of 80 weights).
const SEAL_SLOTS: usize = 60;
const _: () = assert!(N_SEAL <= SEAL_SLOTS);

/// Where the channel units' and the seal's weights start in the uniform's one array of weights
/// (`deform.wgsl`'s `weights.w`; the six parameters' at 0), which the sparse deltas name by slot.
const UNIT_SLOT: u32 = (std::mem::offset_of!(WeightsUniform, u) / 4) as u32;
const SEAL_SLOT: u32 = (std::mem::offset_of!(WeightsUniform, s) / 4) as u32;
const _: () = assert!(N_PARAMS as u32 <= UNIT_SLOT && UNIT_SLOT + N_UNITS as u32 <= SEAL_SLOT);
const _: () = assert!(
    UNIT_SLOT == 8 && SEAL_SLOT == 20,
    "deform.wgsl's layout of `w`"
);

/// The six weights, the channel units' and the lip seal's weights and the head's rotation as the
/// shader's uniform expects them.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct WeightsUniform {
    a: [f32; 8],
    u: [f32; 12],
    /// The seal units' weights.
    s: [f32; SEAL_SLOTS],
    /// Column-major: the head's rotation about the pivot.
    head: [[f32; 4]; 4],
    vertex_count: u32,
    /// 1 when `head` is applied.
    rotate: u32,
    /// 0 without units, else [`N_UNITS`].
    unit_count: u32,
    /// 0 without a lip seal, else [`N_SEAL`].
    seal_count: u32,
}

/// The lip seal's and the channel units' deltas as the compute pass reads them: for each vertex
/// only its nonzero ones, in the order the CPU reference adds them (the seal's units, then the
/// channels'), each a `vec4` with the delta in xyz and its weight's slot in w (the bits of a
/// `u32`); `ranges[v] .. ranges[v + 1]` are vertex v's. The 70 units move the lips and the eyes
/// only (on the default speaker 7,159 nonzero deltas of 353,150), and on a software GPU each
/// load costs more than the arithmetic. The six parameters' deltas stay dense: they move most
/// vertices.
fn sparse_deltas(data: &DeformData) -> (Vec<[f32; 4]>, Vec<u32>) {
    let n = data.vertex_count();
    let mut entries = Vec::new();
    let mut ranges = Vec::with_capacity(n + 1);
    ranges.push(0u32);
    let seal = if data.lip_seal.is_some() { N_SEAL } else { 0 };
    let units = if data.face_units.is_some() {
        N_UNITS
    } else {
        0
    };
    for v in 0..n {
        for (deltas, count, slot) in [
            (&data.seal, seal, SEAL_SLOT),
            (&data.units, units, UNIT_SLOT),
        ] {
            for j in 0..count {
                let d = deltas[j * n + v];
                if d[..3] != [0.0; 3] {
                    let w = f32::from_bits(slot + j as u32);
                    entries.push([d[0], d[1], d[2], w]);
                }
            }
        }
        ranges.push(entries.len() as u32);
    }
    (entries, ranges)
}

/// The head's rotation for `head_deg` (pitch up, yaw left, roll left, degrees) about `pivot`.
pub fn head_matrix(head_deg: [f32; 3], pivot: [f32; 3]) -> Mat4 {
    let [pitch, yaw, roll] = head_deg.map(f32::to_radians);
    let p = Vec3::from(pivot);
    // x to the speaker's left, y up, z forward: turning left is +yaw about y; chin up turns the
    // top of the head backwards (−x rotation); the top to the left is −z rotation.
    Mat4::from_translation(p)
        * Mat4::from_rotation_y(yaw)
        * Mat4::from_rotation_x(-pitch)
        * Mat4::from_rotation_z(-roll)
        * Mat4::from_translation(-p)
}

/// A frame's weights by slot, as the shader's one array `w` holds them (the six parameters at 0,
/// the channel units' at [`UNIT_SLOT`], the seal's at [`SEAL_SLOT`]; the sparse deltas name
/// these slots), and the head's rotation about `pivot` (None with the head still): what
/// [`CpuDeform`] reads.
fn slot_weights(
    params: &Params,
    pose: &Pose,
    units: Option<&FaceUnits>,
    seal: Option<&LipSeal>,
    pivot: [f32; 3],
) -> (Vec<f32>, Option<Mat4>) {
    let uni = weights_uniform(params, pose, units, seal, pivot, 0);
    let mut w = Vec::with_capacity(SEAL_SLOT as usize + SEAL_SLOTS);
    w.extend_from_slice(&uni.a);
    w.extend_from_slice(&uni.u);
    w.extend_from_slice(&uni.s);
    let head = (uni.rotate != 0).then(|| Mat4::from_cols_array_2d(&uni.head));
    (w, head)
}

fn weights_uniform(
    params: &Params,
    pose: &Pose,
    data_units: Option<&FaceUnits>,
    seal: Option<&LipSeal>,
    pivot: [f32; 3],
    vertex_count: usize,
) -> WeightsUniform {
    let mut sw = [0.0f32; SEAL_SLOTS];
    if let Some(seal) = seal {
        sw[..N_SEAL].copy_from_slice(&seal.weights(params));
    }
    let mut a = [0.0f32; 8];
    for (dst, src) in a.iter_mut().zip(params) {
        *dst = *src as f32;
    }
    let mut u = [0.0f32; 12];
    if let Some(units) = data_units {
        u[..N_UNITS].copy_from_slice(&units.weights(pose));
    }
    let rotate = pose.head_deg != [0.0; 3];
    let head = if rotate {
        head_matrix(pose.head_deg, pivot)
    } else {
        Mat4::IDENTITY
    };
    WeightsUniform {
        a,
        u,
        s: sw,
        head: head.to_cols_array_2d(),
        vertex_count: vertex_count as u32,
        rotate: rotate as u32,
        unit_count: if data_units.is_some() {
            N_UNITS as u32
        } else {
            0
        },
        seal_count: if seal.is_some() { N_SEAL as u32 } else { 0 },
    }
}

/// The CPU reference: deformed positions and normals, the same maths in the same order as
/// `deform.wgsl` (f32; the crate's `CpuDeform`).
pub fn deform_cpu(data: &DeformData, params: &Params) -> Vec<GpuVertex> {
    deform_cpu_posed(data, params, &Pose::REST, [0.0; 3])
}

/// As [`deform_cpu`], with the channels' `pose` (units and head rotation about `pivot`).
pub fn deform_cpu_posed(
    data: &DeformData,
    params: &Params,
    pose: &Pose,
    pivot: [f32; 3],
) -> Vec<GpuVertex> {
    let mut out = CpuFrame::default();
    CpuDeform::new(data, pivot).run(params, pose, &mut out);
    out.positions
        .iter()
        .zip(&out.normals)
        .map(|(p, n)| GpuVertex {
            position: [p.x, p.y, p.z, 1.0],
            normal: [n.x, n.y, n.z, 0.0],
        })
        .collect()
}

/// The deformation on the CPU, as the compute pass does it: `M + A·a`, then each vertex's
/// nonzero lip-seal and channel-unit deltas ([`sparse_deltas`]), then the head's rotation; then
/// each triangle's cross product, summed at its vertices (and their welded duplicates) into
/// unit normals. The CPU renderer's deformation and the reference the tests hold the GPU to.
pub(crate) struct CpuDeform {
    n: usize,
    neutral: Vec<Vec3>,
    neutral_normals: Vec<Vec3>,
    /// `targets[k * n + v]`.
    targets: Vec<Vec3>,
    /// The nonzero seal and unit deltas of each vertex, with their weights' slots.
    deltas: Vec<(Vec3, u32)>,
    ranges: Vec<u32>,
    offsets: Vec<u32>,
    adjacency: Vec<u32>,
    triangles: Vec<[u32; 3]>,
    units: Option<FaceUnits>,
    seal: Option<LipSeal>,
    pivot: [f32; 3],
}

/// A deformed frame, kept to reuse its memory: positions, unit normals, and each triangle's
/// cross product.
#[derive(Default)]
pub(crate) struct CpuFrame {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    faces: Vec<Vec3>,
}

impl CpuDeform {
    pub(crate) fn new(data: &DeformData, pivot: [f32; 3]) -> CpuDeform {
        let v3 = |p: &[f32; 4]| Vec3::new(p[0], p[1], p[2]);
        let (entries, ranges) = sparse_deltas(data);
        CpuDeform {
            n: data.vertex_count(),
            neutral: data.neutral.iter().map(|g| v3(&g.position)).collect(),
            neutral_normals: data.neutral.iter().map(|g| v3(&g.normal)).collect(),
            targets: data.targets.iter().map(v3).collect(),
            deltas: entries
                .iter()
                .map(|d| (Vec3::new(d[0], d[1], d[2]), d[3].to_bits()))
                .collect(),
            ranges,
            offsets: data.offsets.clone(),
            adjacency: data.adjacency.clone(),
            triangles: data
                .indices
                .chunks_exact(3)
                .map(|t| [t[0], t[1], t[2]])
                .collect(),
            units: data.face_units.clone(),
            seal: data.lip_seal.clone(),
            pivot,
        }
    }

    /// The triangles, as indices into the vertices.
    pub(crate) fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Deforms for `params` and the channels' `pose` into `out`.
    pub(crate) fn run(&self, params: &Params, pose: &Pose, out: &mut CpuFrame) {
        let (w, head) = slot_weights(
            params,
            pose,
            self.units.as_ref(),
            self.seal.as_ref(),
            self.pivot,
        );
        let n = self.n;
        out.positions.clear();
        for v in 0..n {
            let mut p = self.neutral[v];
            for (k, wk) in w.iter().enumerate().take(N_PARAMS) {
                p += *wk * self.targets[k * n + v];
            }
            for (d, slot) in &self.deltas[self.ranges[v] as usize..self.ranges[v + 1] as usize] {
                p += w[*slot as usize] * *d;
            }
            if let Some(head) = head {
                p = head.transform_point3(p);
            }
            out.positions.push(p);
        }
        let pos = &out.positions;
        out.faces.clear();
        out.faces.extend(self.triangles.iter().map(|t| {
            let [a, b, c] = t.map(|i| pos[i as usize]);
            (b - a).cross(c - a)
        }));
        out.normals.clear();
        for v in 0..n {
            let (first, last) = (self.offsets[v] as usize, self.offsets[v + 1] as usize);
            let mut acc = Vec3::ZERO;
            for &i in &self.adjacency[first..last] {
                acc += out.faces[i as usize / 3];
            }
            let len = acc.length();
            let normal = if first < last && len > 0.0 {
                acc / len
            } else if let Some(head) = head {
                head.transform_vector3(self.neutral_normals[v])
            } else {
                self.neutral_normals[v]
            };
            out.normals.push(normal);
        }
    }
}

/// How far the lip seal and the channel units can take the vertices: for each unit the largest
/// length of its deltas (mm).
#[derive(Clone, Debug)]
struct Reach {
    units: [f32; 12],
    seal: [f32; SEAL_SLOTS],
}

impl Default for Reach {
    fn default() -> Reach {
        Reach {
            units: [0.0; 12],
            seal: [0.0; SEAL_SLOTS],
        }
    }
}

impl Reach {
    fn of(data: &DeformData) -> Reach {
        let n = data.vertex_count();
        let longest = |deltas: &[[f32; 4]], out: &mut [f32]| {
            for (k, o) in out.iter_mut().enumerate() {
                *o = deltas
                    .get(k * n..(k + 1) * n)
                    .unwrap_or(&[])
                    .iter()
                    .map(|d| Vec3::new(d[0], d[1], d[2]).length())
                    .fold(0.0, f32::max);
            }
        };
        let mut r = Reach::default();
        longest(&data.units, &mut r.units[..N_UNITS]);
        longest(&data.seal, &mut r.seal[..N_SEAL]);
        r
    }
}

/// What [`GpuDeform::set_frame`] tells about the frame it uploaded.
#[derive(Clone, Copy, Debug)]
pub struct FrameMotion {
    /// The head's rotation about the pivot (identity with the head still).
    pub head: Mat4,
    /// Σ |weight| × the longest delta of each lip-seal and channel unit (mm): at most how far
    /// they move a vertex beyond the six parameters.
    pub unit_reach_mm: f32,
}

/// The compute pass and its buffers; only the weights uniform changes from frame to frame.
pub struct GpuDeform {
    vertex_count: usize,
    triangle_count: usize,
    reach: Reach,
    units: Option<FaceUnits>,
    seal: Option<LipSeal>,
    /// The point the head turns about (mm).
    pivot: [f32; 3],
    weights: wgpu::Buffer,
    /// The deformed vertices: written by the compute pass, read as the draw's vertex buffer.
    pub output: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    positions: wgpu::ComputePipeline,
    faces: wgpu::ComputePipeline,
    normals: wgpu::ComputePipeline,
}

impl GpuDeform {
    /// The pass for `data`, the head turning about the origin.
    pub fn new(device: &wgpu::Device, data: &DeformData) -> GpuDeform {
        GpuDeform::with_pivot(device, data, [0.0; 3])
    }

    /// The pass for `data`; the head turns about `pivot` (mm).
    pub fn with_pivot(device: &wgpu::Device, data: &DeformData, pivot: [f32; 3]) -> GpuDeform {
        let n = data.vertex_count();
        let storage = |label: &str, contents: &[u8]| {
            // Empty bindings are not allowed: give an empty array one element.
            let padded;
            let contents = if contents.is_empty() {
                padded = [0u8; 16];
                &padded[..]
            } else {
                contents
            };
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let neutral = storage("deform neutral", bytemuck::cast_slice(&data.neutral));
        let targets = storage("deform targets", bytemuck::cast_slice(&data.targets));
        let (deltas, ranges) = sparse_deltas(data);
        let deltas = storage("deform deltas", bytemuck::cast_slice(&deltas));
        let ranges = storage("deform delta ranges", bytemuck::cast_slice(&ranges));
        // The CSR offsets and the adjacency in one buffer (a shader stage may bind at most eight
        // storage buffers): the offsets first, counted from the buffer's start.
        let base = data.offsets.len() as u32;
        let graph: Vec<u32> = (data.offsets.iter().map(|&o| o + base))
            .chain(data.adjacency.iter().copied())
            .collect();
        let graph = storage("deform graph", bytemuck::cast_slice(&graph));
        let indices = storage("deform indices", bytemuck::cast_slice(&data.indices));
        let triangles = data.indices.len() / 3;
        let faces = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("deformed triangle normals"),
            size: (triangles.max(1) * 16) as u64,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let output = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("deformed vertices"),
            size: (n.max(1) * std::mem::size_of::<GpuVertex>()) as u64,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::VERTEX
                | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let weights = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("deform weights"),
            contents: bytemuck::bytes_of(&weights_uniform(
                &[0.0; N_PARAMS],
                &Pose::REST,
                None,
                None,
                pivot,
                n,
            )),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let entry = |binding: u32, ty: wgpu::BufferBindingType| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let read = wgpu::BufferBindingType::Storage { read_only: true };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("deform"),
            entries: &[
                entry(0, wgpu::BufferBindingType::Uniform),
                entry(1, read),
                entry(2, read),
                entry(3, read),
                entry(4, read),
                entry(5, wgpu::BufferBindingType::Storage { read_only: false }),
                entry(6, read),
                entry(7, wgpu::BufferBindingType::Storage { read_only: false }),
                entry(8, read),
            ],
        });
        let buffers = [
            &weights, &neutral, &deltas, &graph, &indices, &output, &ranges, &faces, &targets,
        ];
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("deform"),
            layout: &layout,
            entries: &entries,
        });
        let module = super::shader_module(
            device,
            "deform.wgsl",
            include_str!("../../shaders/deform.wgsl"),
        );
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("deform"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry_point: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry_point),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry_point),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        GpuDeform {
            vertex_count: n,
            triangle_count: triangles,
            reach: Reach::of(data),
            units: data.face_units.clone(),
            seal: data.lip_seal.clone(),
            pivot,
            weights,
            output,
            bind_group,
            positions: pipeline("deform_positions"),
            faces: pipeline("face_normals"),
            normals: pipeline("deform_normals"),
        }
    }

    /// Uploads this frame's parameters (the only per-frame upload), the channels at rest.
    pub fn set_params(&self, queue: &wgpu::Queue, params: &Params) {
        self.set_frame(queue, params, &Pose::REST);
    }

    /// Uploads this frame's parameters and the channels' pose, and returns the frame's head
    /// rotation and how far the lip seal and the channel units move its vertices at most.
    pub fn set_frame(&self, queue: &wgpu::Queue, params: &Params, pose: &Pose) -> FrameMotion {
        let w = weights_uniform(
            params,
            pose,
            self.units.as_ref(),
            self.seal.as_ref(),
            self.pivot,
            self.vertex_count,
        );
        queue.write_buffer(&self.weights, 0, bytemuck::bytes_of(&w));
        let r = &self.reach;
        let dot = |w: &[f32], l: &[f32]| w.iter().zip(l).map(|(w, l)| w.abs() * l).sum::<f32>();
        FrameMotion {
            head: Mat4::from_cols_array_2d(&w.head),
            unit_reach_mm: dot(&w.u, &r.units) + dot(&w.s, &r.seal),
        }
    }

    /// Whether the pass has the channel units (blinks and gaze can be drawn).
    pub fn units(&self) -> Option<&FaceUnits> {
        self.units.as_ref()
    }

    /// The point the head turns about (mm).
    pub fn pivot(&self) -> [f32; 3] {
        self.pivot
    }

    /// Records the three dispatches (positions, the triangles' normals from the new positions,
    /// then the vertices' normals from the triangles').
    pub fn encode(&self, encoder: &mut wgpu::CommandEncoder) {
        self.encode_timed(encoder, None);
    }

    /// As [`GpuDeform::encode`], writing timestamps at the pass's beginning and end.
    pub fn encode_timed(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        timestamps: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let groups = (self.vertex_count as u32).div_ceil(64).max(1);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("deform"),
            timestamp_writes: timestamps,
        });
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_pipeline(&self.positions);
        pass.dispatch_workgroups(groups, 1, 1);
        pass.set_pipeline(&self.faces);
        pass.dispatch_workgroups((self.triangle_count as u32).div_ceil(64).max(1), 1, 1);
        pass.set_pipeline(&self.normals);
        pass.dispatch_workgroups(groups, 1, 1);
    }

    /// Runs the pass for `params` and reads the deformed vertices back (tests, benches).
    pub fn run_and_read(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        params: &Params,
    ) -> Vec<GpuVertex> {
        self.run_and_read_posed(device, queue, params, &Pose::REST)
    }

    /// As [`GpuDeform::run_and_read`], with the channels' pose.
    pub fn run_and_read_posed(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        params: &Params,
        pose: &Pose,
    ) -> Vec<GpuVertex> {
        self.set_frame(queue, params, pose);
        let size = self.output.size();
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("deform readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        self.encode(&mut encoder);
        encoder.copy_buffer_to_buffer(&self.output, 0, &staging, 0, size);
        queue.submit([encoder.finish()]);
        let data = super::read_buffer(device, &staging);
        let mut out: Vec<GpuVertex> = bytemuck::cast_slice(&data).to_vec();
        out.truncate(self.vertex_count);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sparse deltas hold every nonzero delta of the seal's and the units' dense arrays, at
    /// its slot, and nothing else: scattered back, they give the dense arrays.
    #[test]
    fn sparse_deltas_scatter_back_to_the_dense_ones() {
        let dir = crate::model::default_speaker_dir();
        let clone = crate::model::SpeakerClone::load(&dir).expect("the default speaker loads");
        // Two eyelid units moving every seventh skin vertex, the others none.
        let skin = clone.mesh.part("skin").expect("the speaker has a skin");
        let lid = |j: usize| -> Vec<[f32; 3]> {
            (0..skin.vertex_count())
                .map(|v| {
                    if v % 7 == j {
                        [0.1, -0.2, 0.3]
                    } else {
                        [0.0; 3]
                    }
                })
                .collect()
        };
        let mut per_unit: crate::render::units::PartUnits = vec![None; N_UNITS];
        per_unit[0] = Some(lid(0));
        per_unit[1] = Some(lid(3));
        let units = FaceUnits {
            parts: vec![("skin".into(), per_unit)],
            look: None,
        };
        let data = DeformData::with_units(&clone.mesh, Some(&units));
        assert!(
            data.lip_seal.is_some(),
            "the default speaker has a lip seal"
        );
        let n = data.vertex_count();
        let (entries, ranges) = sparse_deltas(&data);
        assert_eq!(ranges.len(), n + 1);
        let mut seal = vec![[0.0f32; 4]; N_SEAL * n];
        let mut unit_deltas = vec![[0.0f32; 4]; N_UNITS * n];
        for v in 0..n {
            let mut last = None;
            for e in &entries[ranges[v] as usize..ranges[v + 1] as usize] {
                let slot = e[3].to_bits();
                // The seal's units, then the channels': the order the CPU reference adds them in.
                let order = if slot >= SEAL_SLOT {
                    slot - SEAL_SLOT
                } else {
                    slot + 100
                };
                assert!(
                    last.is_none_or(|l| l < order),
                    "vertex {v}: slots out of order"
                );
                last = Some(order);
                let d = [e[0], e[1], e[2], 0.0];
                assert_ne!(&d[..3], &[0.0; 3], "vertex {v}: a zero delta was kept");
                if slot >= SEAL_SLOT {
                    seal[(slot - SEAL_SLOT) as usize * n + v] = d;
                } else {
                    assert!(
                        (UNIT_SLOT..SEAL_SLOT).contains(&slot),
                        "vertex {v}: slot {slot}"
                    );
                    unit_deltas[(slot - UNIT_SLOT) as usize * n + v] = d;
                }
            }
        }
        assert!(seal == data.seal, "the lip seal's deltas");
        assert!(unit_deltas == data.units, "the channel units' deltas");
        assert!(entries.len() < (N_SEAL + N_UNITS) * n / 10);
    }
}
