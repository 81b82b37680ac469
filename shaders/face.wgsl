// The face pass: skin with the blended shape-free textures, teeth, tongue, eyes, and the mouth
// cavity. Lights follow the camera (key upper right, fill left, rim behind), so every view is lit
// the same way. Positions are the bite-plane frame in mm.

struct Scene {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    key_dir: vec4<f32>,
    fill_dir: vec4<f32>,
    rim_dir: vec4<f32>,
    // Weights of the [u], [a] and [i] textures, w = B [1, a]; w unused.
    tex_weights: vec4<f32>,
}

@group(0) @binding(0) var<uniform> scene: Scene;
// Layers: 0 neutral, 1 [u], 2 [a], 3 [i].
@group(0) @binding(1) var textures: texture_2d_array<f32>;
@group(0) @binding(2) var tex_sampler: sampler;

// Material kinds, as scene.rs assigns them per part.
const SKIN: u32 = 0u;
const TEETH: u32 = 1u;
const TONGUE: u32 = 2u;
const EYES: u32 = 3u;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) color: vec4<f32>,
    @location(4) kind: u32,
    @location(5) cavity: f32,
}

struct VertexOut {
    // Invariant: the depth pre-pass and the face pass compute the same depth, bit for bit, so
    // that the face pass's depth test (equal) keeps exactly the nearest surface.
    @builtin(position) @invariant clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) color: vec4<f32>,
    @location(4) @interpolate(flat) kind: u32,
    // 0 in open air, 1 deep inside the mouth, where little light arrives.
    @location(5) cavity: f32,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = scene.view_proj * vec4<f32>(v.position, 1.0);
    out.world = v.position;
    out.normal = v.normal;
    out.uv = v.uv;
    out.color = v.color;
    out.kind = v.kind;
    out.cavity = v.cavity;
    return out;
}

// The inside of the head seen through the open mouth (back faces, drawn in a pass of their own
// after the front faces): the cavity. Deeper is darker, so the dark area grows as the jaw opens.
struct CavityOut {
    @builtin(position) @invariant clip: vec4<f32>,
    @location(0) world: vec3<f32>,
}

@vertex
fn vs_cavity(@location(0) position: vec3<f32>) -> CavityOut {
    var out: CavityOut;
    out.clip = scene.view_proj * vec4<f32>(position, 1.0);
    out.world = position;
    return out;
}

fn cavity_color(world: vec3<f32>) -> vec4<f32> {
    let depth = clamp(-world.z / 60.0, 0.0, 1.0);
    return vec4<f32>(mix(vec3<f32>(0.09, 0.025, 0.03), vec3<f32>(0.02, 0.005, 0.008), depth), 1.0);
}

@fragment
fn fs_cavity(in: CavityOut) -> @location(0) vec4<f32> {
    return cavity_color(in.world);
}

fn skin_albedo(uv: vec2<f32>) -> vec3<f32> {
    let n = textureSample(textures, tex_sampler, uv, 0).rgb;
    let u = textureSample(textures, tex_sampler, uv, 1).rgb;
    let a = textureSample(textures, tex_sampler, uv, 2).rgb;
    let i = textureSample(textures, tex_sampler, uv, 3).rgb;
    let w = scene.tex_weights;
    return clamp(n + w.x * (u - n) + w.y * (a - n) + w.z * (i - n), vec3<f32>(0.0), vec3<f32>(1.0));
}

// Lambert with a little wrap (skin scatters light past the terminator) plus a soft Blinn lobe.
fn shade(albedo: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32, spec: f32, wrap: f32) -> vec3<f32> {
    let key = normalize(scene.key_dir.xyz);
    let fill = normalize(scene.fill_dir.xyz);
    let rim = normalize(scene.rim_dir.xyz);
    let diffuse_key = max((dot(n, key) + wrap) / (1.0 + wrap), 0.0);
    let diffuse_fill = max((dot(n, fill) + wrap) / (1.0 + wrap), 0.0);
    let h = normalize(key + v);
    let specular = spec * pow(max(dot(n, h), 0.0), shininess) * step(0.0, dot(n, key));
    let rim_term = pow(1.0 - max(dot(n, v), 0.0), 3.0) * max(dot(n, rim), 0.0);
    let light = vec3<f32>(1.0, 0.97, 0.93) * 0.95 * diffuse_key
        + vec3<f32>(0.75, 0.82, 1.0) * 0.35 * diffuse_fill
        + vec3<f32>(0.16, 0.16, 0.18);
    return albedo * light + vec3<f32>(specular) + vec3<f32>(0.9, 0.9, 1.0) * 0.35 * rim_term;
}

@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    let v = normalize(scene.eye.xyz - in.world);
    if (!front) {
        // Only where this pipeline draws back faces too.
        return cavity_color(in.world);
    }
    let n = normalize(in.normal);
    var color: vec3<f32>;
    let occlusion = mix(1.0, 0.04, in.cavity);
    if (in.kind == SKIN) {
        // The inside of the mouth is wet mucosa: redder than the skin texture there.
        let albedo = mix(skin_albedo(in.uv), vec3<f32>(0.35, 0.08, 0.08), in.cavity);
        color = shade(albedo, n, v, 20.0, 0.07 * (1.0 - in.cavity), 0.35) * occlusion;
    } else if (in.kind == TEETH || in.kind == TONGUE) {
        let shiny = select(0.1, 0.3, in.kind == TEETH);
        // Even the incisors sit in the lips' shade.
        color = shade(in.color.rgb, n, v, 40.0, shiny, 0.2) * 0.8 * mix(1.0, 0.1, in.cavity);
    } else if (in.kind == EYES) {
        // Sclera, with an iris and pupil where the eyeball faces forward.
        let forward = n.z;
        var albedo = in.color.rgb;
        if (forward > 0.985) {
            albedo = vec3<f32>(0.03, 0.02, 0.02);
        } else if (forward > 0.94) {
            albedo = vec3<f32>(0.25, 0.16, 0.09);
        }
        color = shade(albedo, n, v, 80.0, 0.5, 0.0);
    } else {
        color = shade(in.color.rgb, n, v, 20.0, 0.05, 0.2);
    }
    return vec4<f32>(color, 1.0);
}
