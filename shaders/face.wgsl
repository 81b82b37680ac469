// The face pass: skin with the blended shape-free textures, teeth, tongue, eyes, and the mouth
// cavity. Lights follow the camera (key upper right, fill left, rim behind), so every view is lit
// the same way. Positions are the bite-plane frame in mm.

struct Scene {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    key_dir: vec4<f32>,
    fill_dir: vec4<f32>,
    rim_dir: vec4<f32>,
    // Weights of the [u], [a] and [i] textures, w = B [1, a] (blended before the pass); w unused.
    tex_weights: vec4<f32>,
}

@group(0) @binding(0) var<uniform> scene: Scene;
// The frame's skin texture: the neutral, [u], [a] and [i] textures blended with the frame's
// weights (blend.rs).
@group(0) @binding(1) var skin_texture: texture_2d<f32>;
@group(0) @binding(2) var tex_sampler: sampler;

// The material kinds SKIN, TEETH, TONGUE and EYES are constants that scene.rs declares ahead
// of this source, from the numbers it gives each part.

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) color: vec4<f32>,
    @location(4) kind: u32,
    @location(5) cavity: f32,
}

struct VertexOut {
    // Invariant: the front faces here and the back faces of the cavity pass (vs_cavity) compute
    // the same depth for a vertex, bit for bit, so that where they meet at shared vertices (the
    // mouth's rim) the depth test goes by the surfaces, not by rounding.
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
    return textureSample(skin_texture, tex_sampler, uv).rgb;
}

// Lambert with a little wrap (skin scatters light past the terminator) plus a soft Blinn lobe.
fn shade(albedo: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32, spec: f32, wrap: f32) -> vec3<f32> {
    // Unit vectors already (scene.rs).
    let key = scene.key_dir.xyz;
    let fill = scene.fill_dir.xyz;
    let rim = scene.rim_dir.xyz;
    let diffuse_key = max((dot(n, key) + wrap) / (1.0 + wrap), 0.0);
    let diffuse_fill = max((dot(n, fill) + wrap) / (1.0 + wrap), 0.0);
    let h = normalize(key + v);
    let specular = spec * pow(max(dot(n, h), 0.0), shininess) * step(0.0, dot(n, key));
    let facing = 1.0 - max(dot(n, v), 0.0);
    let rim_term = facing * facing * facing * max(dot(n, rim), 0.0);
    let light = vec3<f32>(1.0, 0.97, 0.93) * 0.95 * diffuse_key
        + vec3<f32>(0.75, 0.82, 1.0) * 0.35 * diffuse_fill
        + vec3<f32>(0.16, 0.16, 0.18);
    return albedo * light + vec3<f32>(specular) + vec3<f32>(0.9, 0.9, 1.0) * 0.35 * rim_term;
}

@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    if (!front) {
        // Only where this pipeline draws back faces too.
        return cavity_color(in.world);
    }
    let v = normalize(scene.eye.xyz - in.world);
    let n = normalize(in.normal);
    // Each material sets the inputs of one shading call. (A software rasteriser runs every
    // branch of a fragment shader for all fragments, so one call is much cheaper than a call per
    // branch.)
    var albedo = in.color.rgb;
    var shininess = 20.0;
    var spec = 0.05;
    var wrap = 0.2;
    var scale = 1.0;
    if (in.kind == SKIN) {
        // The inside of the mouth is wet mucosa: redder than the skin texture there.
        albedo = mix(skin_albedo(in.uv), vec3<f32>(0.35, 0.08, 0.08), in.cavity);
        spec = 0.07 * (1.0 - in.cavity);
        wrap = 0.35;
        scale = mix(1.0, 0.04, in.cavity);
    } else if (in.kind == TEETH || in.kind == TONGUE) {
        shininess = 40.0;
        spec = select(0.1, 0.3, in.kind == TEETH);
        // Even the incisors sit in the lips' shade.
        scale = 0.8 * mix(1.0, 0.1, in.cavity);
    } else if (in.kind == EYES) {
        // Sclera, with an iris (within 20° of straight ahead, its last degree the dark limbal
        // ring) and a pupil (within 7.7°) where the eyeball's normal faces forward: the drawn
        // eyeballs (render::eyes) are fine spheres whose normals face forward in the middle of
        // the lids.
        let forward = n.z;
        if (forward > 0.991) {
            albedo = vec3<f32>(0.03, 0.02, 0.02);
        } else if (forward > 0.951) {
            // Lighter by the pupil, darker outwards.
            let t = (0.991 - forward) / 0.04;
            albedo = mix(vec3<f32>(0.30, 0.20, 0.11), vec3<f32>(0.19, 0.12, 0.07), t);
        } else if (forward > 0.94) {
            // The limbal ring, the iris's dark rim.
            albedo = vec3<f32>(0.09, 0.06, 0.04);
        }
        shininess = 80.0;
        spec = 0.5;
        wrap = 0.0;
    }
    return vec4<f32>(shade(albedo, n, v, shininess, spec, wrap) * scale, 1.0);
}
