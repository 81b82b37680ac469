// The texture blend of the frame, once per texel instead of once per fragment: the skin texture
// n + Σ wᵢ (tᵢ − n) of the [u], [a] and [i] weights, written into one texture that the face pass
// samples once. One dispatch per mip level, one invocation per 8×8 tile of that level; only the
// tiles where a viseme texture differs from the neutral are listed, the others hold the neutral.

struct Blend {
    // Weights of the [u], [a] and [i] textures; w unused.
    weights: vec4<f32>,
}

@group(0) @binding(0) var<uniform> blend: Blend;
// Layers 0 neutral, 1 [u], 2 [a], 3 [i], this level only (sRGB: loads give linear values).
@group(0) @binding(1) var sources: texture_2d_array<f32>;
// The blended texture, this level only; its bytes are sRGB-encoded by hand.
@group(0) @binding(2) var blended: texture_storage_2d<rgba8unorm, write>;
// Texel origins of the tiles to blend.
@group(0) @binding(3) var<storage, read> tiles: array<vec2<u32>>;

// Workgroups per row of the dispatch (a dispatch has at most 65,535 in x).
const ROW: u32 = 65535u;
// The side of a tile (texels).
const TILE: u32 = 8u;

fn linear_to_srgb(c: vec3<f32>) -> vec3<f32> {
    let low = c * 12.92;
    let high = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(high, low, c <= vec3<f32>(0.0031308));
}

// One invocation per tile: a software rasteriser pays for every workgroup it starts, so few
// large workgroups run much faster than one small workgroup per tile.
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let t = id.x + ROW * 64u * id.y;
    if (t >= arrayLength(&tiles)) {
        return;
    }
    let size = textureDimensions(blended);
    let w = blend.weights;
    let origin = tiles[t];
    let end = min(origin + vec2<u32>(TILE), size);
    for (var y = origin.y; y < end.y; y++) {
        for (var x = origin.x; x < end.x; x++) {
            let p = vec2<u32>(x, y);
            let n = textureLoad(sources, p, 0, 0).rgb;
            let u = textureLoad(sources, p, 1, 0).rgb;
            let a = textureLoad(sources, p, 2, 0).rgb;
            let i = textureLoad(sources, p, 3, 0).rgb;
            let c = clamp(n + w.x * (u - n) + w.y * (a - n) + w.z * (i - n), vec3<f32>(0.0), vec3<f32>(1.0));
            textureStore(blended, p, vec4<f32>(linear_to_srgb(c), 1.0));
        }
    }
}
