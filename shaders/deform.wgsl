// The clone's deformation, every frame: P = M + sum_k a_k A_k for every vertex, then the lip
// seal's units (a clone of the generic head), then the channel Face Units (eyelids, eye
// rotation) with their weights, each vertex over its nonzero deltas only, then the head's
// rotation about a pivot;
// then smooth normals from the deformed triangles: each triangle's normal (times twice its area)
// first, then at each vertex the sum of its triangles'. All parts share one vertex array; a part
// without targets has zero deltas and no adjacency, so it keeps its neutral position and normal
// (turned with the head).

struct Weights {
    // One array of weights, by slot: the six parameters at 0..6, the channel units' at 8..20,
    // the lip seal's units' at 20..80 (deform.rs's UNIT_SLOT and SEAL_SLOT).
    w: array<vec4<f32>, 20>,
    // The head's rotation about its pivot, applied when `rotate` is 1.
    head: mat4x4<f32>,
    vertex_count: u32,
    rotate: u32,
    // The numbers of channel and seal units, which the CPU reference reads; the sparse deltas
    // name only the units a mesh has.
    unit_count: u32,
    seal_count: u32,
}

struct Vertex {
    position: vec4<f32>,
    normal: vec4<f32>,
}

@group(0) @binding(0) var<uniform> weights: Weights;
@group(0) @binding(1) var<storage, read> neutral: array<Vertex>;
// The nonzero deltas of the seal's units and the channel units at every vertex (the seal's
// first): the delta in xyz, the slot of its weight in w (the bits of a u32). Those of
// vertex v are deltas[ranges[v] .. ranges[v + 1]].
@group(0) @binding(2) var<storage, read> deltas: array<vec4<f32>>;
// CSR adjacency: the triangles around vertex v (and around its welded duplicates) are
// graph[graph[v] .. graph[v + 1]], each the index of its first corner in `indices`.
@group(0) @binding(3) var<storage, read> graph: array<u32>;
@group(0) @binding(4) var<storage, read> indices: array<u32>;
@group(0) @binding(5) var<storage, read_write> deformed: array<Vertex>;
@group(0) @binding(6) var<storage, read> ranges: array<u32>;
// One per triangle of `indices`: its normal times twice its area (w unused).
@group(0) @binding(7) var<storage, read_write> faces: array<vec4<f32>>;
// Target-major: the delta of vertex v for parameter k is targets[k * vertex_count + v].
@group(0) @binding(8) var<storage, read> targets: array<vec4<f32>>;

fn weight(slot: u32) -> f32 {
    return weights.w[slot / 4u][slot % 4u];
}

@compute @workgroup_size(64)
fn deform_positions(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    let n = weights.vertex_count;
    if (v >= n) {
        return;
    }
    var p = neutral[v].position.xyz;
    for (var k = 0u; k < 6u; k = k + 1u) {
        p = p + weight(k) * targets[k * n + v].xyz;
    }
    for (var e = ranges[v]; e < ranges[v + 1u]; e = e + 1u) {
        let d = deltas[e];
        p = p + weight(bitcast<u32>(d.w)) * d.xyz;
    }
    if (weights.rotate != 0u) {
        p = (weights.head * vec4<f32>(p, 1.0)).xyz;
    }
    deformed[v].position = vec4<f32>(p, 1.0);
}

// The vertex normals sum these: one vector per triangle, where summing the cross products
// at each vertex would compute every triangle's three times, with three dependent loads each.
@compute @workgroup_size(64)
fn face_normals(@builtin(global_invocation_id) id: vec3<u32>) {
    let t = id.x;
    if (t >= arrayLength(&faces) || 3u * t + 2u >= arrayLength(&indices)) {
        return;
    }
    let a = deformed[indices[3u * t]].position.xyz;
    let b = deformed[indices[3u * t + 1u]].position.xyz;
    let c = deformed[indices[3u * t + 2u]].position.xyz;
    faces[t] = vec4<f32>(cross(b - a, c - a), 0.0);
}

@compute @workgroup_size(64)
fn deform_normals(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if (v >= weights.vertex_count) {
        return;
    }
    let first = graph[v];
    let last = graph[v + 1u];
    var fallback = neutral[v].normal;
    if (weights.rotate != 0u) {
        fallback = vec4<f32>((weights.head * vec4<f32>(fallback.xyz, 0.0)).xyz, 0.0);
    }
    if (first == last) {
        deformed[v].normal = fallback;
        return;
    }
    var acc = vec3<f32>(0.0);
    for (var t = first; t < last; t = t + 1u) {
        acc = acc + faces[graph[t] / 3u].xyz;
    }
    let len = length(acc);
    if (len > 0.0) {
        deformed[v].normal = vec4<f32>(acc / len, 0.0);
    } else {
        deformed[v].normal = fallback;
    }
}
