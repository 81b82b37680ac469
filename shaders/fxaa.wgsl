// Post-process antialiasing of the single-sampled face pass: FXAA in its compact form (after
// Timothy Lottes' FXAA, the variant with one search along the edge's direction). For each pixel
// the luma of its four diagonal neighbours gives the edge's direction; across an edge the colour
// is averaged along it over up to SPAN_MAX pixels. Flat pixels (most of the background) keep
// their colour.

@group(0) @binding(0) var color: texture_2d<f32>;
@group(0) @binding(1) var linear_clamp: sampler;

const SPAN_MAX: f32 = 8.0;
const REDUCE_MUL: f32 = 1.0 / 8.0;
const REDUCE_MIN: f32 = 1.0 / 128.0;
// Contrast (in luma) below which a pixel is left alone.
const EDGE_MIN: f32 = 1.0 / 24.0;

struct Out {
    @builtin(position) clip: vec4<f32>,
}

// One triangle that covers the screen.
@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> Out {
    let xy = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    var out: Out;
    out.clip = vec4<f32>(xy * 2.0 - 1.0, 0.0, 1.0);
    return out;
}

// Perceptual luma of a linear colour (the square root stands in for the sRGB curve).
fn luma(c: vec3<f32>) -> f32 {
    return sqrt(dot(c, vec3<f32>(0.299, 0.587, 0.114)));
}

@fragment
fn fs_fxaa(in: Out) -> @location(0) vec4<f32> {
    let texel = 1.0 / vec2<f32>(textureDimensions(color));
    let uv = in.clip.xy * texel;
    let rgb_m = textureSampleLevel(color, linear_clamp, uv, 0.0).rgb;
    // Diagonal neighbours; with bilinear filtering each averages four pixels.
    let nw = luma(textureSampleLevel(color, linear_clamp, uv + vec2<f32>(-0.5, -0.5) * texel, 0.0).rgb);
    let ne = luma(textureSampleLevel(color, linear_clamp, uv + vec2<f32>(0.5, -0.5) * texel, 0.0).rgb);
    let sw = luma(textureSampleLevel(color, linear_clamp, uv + vec2<f32>(-0.5, 0.5) * texel, 0.0).rgb);
    let se = luma(textureSampleLevel(color, linear_clamp, uv + vec2<f32>(0.5, 0.5) * texel, 0.0).rgb);
    let m = luma(rgb_m);
    let lo = min(m, min(min(nw, ne), min(sw, se)));
    let hi = max(m, max(max(nw, ne), max(sw, se)));
    if (hi - lo < max(EDGE_MIN, hi * 0.125)) {
        return vec4<f32>(rgb_m, 1.0);
    }
    var dir = vec2<f32>(-((nw + ne) - (sw + se)), (nw + sw) - (ne + se));
    let reduce = max((nw + ne + sw + se) * 0.25 * REDUCE_MUL, REDUCE_MIN);
    let scale = 1.0 / (min(abs(dir.x), abs(dir.y)) + reduce);
    dir = clamp(dir * scale, vec2<f32>(-SPAN_MAX), vec2<f32>(SPAN_MAX)) * texel;
    let a = 0.5 * (textureSampleLevel(color, linear_clamp, uv + dir * (1.0 / 3.0 - 0.5), 0.0).rgb
        + textureSampleLevel(color, linear_clamp, uv + dir * (2.0 / 3.0 - 0.5), 0.0).rgb);
    let b = 0.5 * a + 0.25 * (textureSampleLevel(color, linear_clamp, uv - dir * 0.5, 0.0).rgb
        + textureSampleLevel(color, linear_clamp, uv + dir * 0.5, 0.0).rgb);
    let lb = luma(b);
    if (lb < lo || lb > hi) {
        return vec4<f32>(a, 1.0);
    }
    return vec4<f32>(b, 1.0);
}
