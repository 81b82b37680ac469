//! The per-frame texture blend (`render::blend`): the blended texture equals the blend
//! `n + Σ wᵢ (tᵢ − n)` computed on the CPU in linear light, at every mip level, to within the
//! tolerance; the tiles that are not blended hold the neutral; the texels no face triangle
//! samples are left out; the texture returns to the neutral when the weights go back to zero;
//! and a texture that follows the weights in small steps, re-blending only the tiles whose
//! rounded weights change, ends as a blend made at once does, within a level of the exact one.

use image::{Rgba, RgbaImage};
use talkinghead::model::CloneTextures;
use talkinghead::render::blend::{mip_chain, sampled_texels, TextureBlend, VISEME_TOLERANCE};
use talkinghead::render::offscreen::srgb_to_linear;
use talkinghead::render::{AdapterChoice, GpuContext};

const SIDE: u32 = 64;

/// Two triangles over the whole texture: every texel sampled.
const WHOLE: [[[f32; 2]; 3]; 2] = [
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
    [[0.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
];

/// A neutral with a gradient, and visemes that differ from it in one corner only (by far more
/// than the tolerance), plus one-level noise elsewhere, which the blend may leave out.
fn textures() -> CloneTextures {
    let neutral = RgbaImage::from_fn(SIDE, SIDE, |x, y| {
        Rgba([(40 + 2 * x) as u8, (60 + 2 * y) as u8, 120, 255])
    });
    let viseme = |shift: [i32; 3]| {
        RgbaImage::from_fn(SIDE, SIDE, |x, y| {
            let n = neutral.get_pixel(x, y).0;
            let inside = x >= 40 && y < 24;
            let c = |k: usize| {
                let d = if inside {
                    shift[k]
                } else {
                    ((x + y + k as u32) % 2) as i32
                };
                (n[k] as i32 + d).clamp(0, 255) as u8
            };
            Rgba([c(0), c(1), c(2), 255])
        })
    };
    CloneTextures {
        u: viseme([-60, 30, 90]),
        a: viseme([80, -40, 10]),
        i: viseme([20, 70, -50]),
        neutral,
    }
}

fn read_level(ctx: &GpuContext, blend: &TextureBlend, level: u32) -> RgbaImage {
    let texture = blend.view().texture();
    let side = (SIDE >> level).max(1);
    let row = (4 * side).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: (row * side) as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: level,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(side),
            },
        },
        wgpu::Extent3d {
            width: side,
            height: side,
            depth_or_array_layers: 1,
        },
    );
    ctx.queue.submit([encoder.finish()]);
    buffer.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("the readback");
    let data = buffer
        .slice(..)
        .get_mapped_range()
        .expect("mapped")
        .to_vec();
    RgbaImage::from_fn(side, side, |x, y| {
        let at = (y * row + 4 * x) as usize;
        Rgba([data[at], data[at + 1], data[at + 2], data[at + 3]])
    })
}

/// The blend of one texel on the CPU, in linear light, back to 8-bit sRGB.
fn cpu_blend(n: [u8; 4], t: [[u8; 4]; 3], w: [f32; 3]) -> [u8; 3] {
    let lin = |p: [u8; 4]| srgb_to_linear([p[0], p[1], p[2]]);
    let (ln, lt) = (lin(n), t.map(lin));
    std::array::from_fn(|c| {
        let v = (ln[c] + (0..3).map(|k| w[k] * (lt[k][c] - ln[c])).sum::<f32>()).clamp(0.0, 1.0);
        let s = if v <= 0.0031308 {
            12.92 * v
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0).round() as u8
    })
}

#[test]
fn the_blended_texture_is_the_blend_at_every_level() {
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("a software adapter (lavapipe)");
    let tex = textures();
    let mut blend = TextureBlend::new(&ctx.device, &ctx.queue, &tex, &WHOLE);
    let (tiles, _) = blend.extent();
    assert!(tiles > 0, "the corner that differs must be blended");
    let w = [0.3, 0.8, 0.5];
    blend.update(&ctx.queue, w);
    let chains: Vec<Vec<RgbaImage>> = tex.all().iter().map(|t| mip_chain(t)).collect();
    for level in [0u32, 1, 3] {
        let got = read_level(&ctx, &blend, level);
        let l = level as usize;
        let mut worst = 0u8;
        for (x, y, p) in got.enumerate_pixels() {
            let at = |k: usize| chains[k][l].get_pixel(x, y).0;
            let want = cpu_blend(at(0), [at(1), at(2), at(3)], w);
            for (got, want) in p.0.iter().zip(want) {
                worst = worst.max(got.abs_diff(want));
            }
        }
        // One level of rounding, and the tolerance where a tile was left at the neutral (times
        // the weights' sum, at most 1.6 here).
        assert!(
            worst <= 1 + 2 * VISEME_TOLERANCE,
            "level {level}: a texel is {worst} levels from the CPU blend"
        );
        // Inside the corner the blend is far from the neutral.
        let n = chains[0][l].get_pixel(got.width() - 1, 0).0;
        let b = got.get_pixel(got.width() - 1, 0).0;
        assert!(
            (0..3).any(|c| b[c].abs_diff(n[c]) > 20),
            "level {level}: the corner was not blended"
        );
    }
    // Back to zero weights: the neutral again, texel for texel.
    blend.update(&ctx.queue, [0.0; 3]);
    let got = read_level(&ctx, &blend, 0);
    let differing = got
        .pixels()
        .zip(tex.neutral.pixels())
        .filter(|(a, b)| a.0[..3] != b.0[..3])
        .count();
    assert_eq!(
        differing, 0,
        "texels that differ from the neutral at zero weights"
    );
}

/// Weights that change in small steps, as in speech: each tile is blended with the weights
/// rounded to its own steps and blended again only when they change, so some steps leave tiles
/// as they are; the texture at the end is the one a blend made at once gives, byte for byte,
/// and where the visemes differ it is within a level of the exact blend.
#[test]
fn a_texture_that_follows_small_steps_ends_as_the_blend_made_at_once() {
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("a software adapter (lavapipe)");
    let tex = textures();
    let mut stepped = TextureBlend::new(&ctx.device, &ctx.queue, &tex, &WHOLE);
    let target = [0.3f32, 0.8, 0.5];
    let steps = 400;
    for s in 1..=steps {
        let f = s as f32 / steps as f32;
        // Past the target and back, as a gesture overshoots.
        let f = if s % 2 == 0 { f } else { (f * 1.3).min(1.0) };
        stepped.update(&ctx.queue, target.map(|w| w * f));
    }
    stepped.update(&ctx.queue, target);
    let (tiles, _) = stepped.extent();
    let (blended, _) = stepped.blended();
    assert!(
        blended < (tiles * steps) as u64,
        "every tile was blended at every step ({blended} blends of {tiles} tiles)"
    );
    let mut direct = TextureBlend::new(&ctx.device, &ctx.queue, &tex, &WHOLE);
    direct.update(&ctx.queue, target);
    let chains: Vec<Vec<RgbaImage>> = tex.all().iter().map(|t| mip_chain(t)).collect();
    for level in [0u32, 1, 3] {
        let (a, b) = (
            read_level(&ctx, &stepped, level),
            read_level(&ctx, &direct, level),
        );
        let differing = a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
        assert_eq!(
            differing, 0,
            "level {level}: texels that depend on the steps before the last"
        );
    }
    // Where the visemes differ (the corner), the rounded weights keep every texel within a
    // level of the exact blend, whatever the weights.
    let mut rng = Xorshift(0x9e37_79b9_7f4a_7c15);
    for _ in 0..12 {
        let w = [rng.unit(), rng.unit(), rng.unit()];
        direct.update(&ctx.queue, w);
        for level in [0u32, 1, 3] {
            let got = read_level(&ctx, &direct, level);
            let (l, side) = (level as usize, got.width());
            let mut worst = 0u8;
            for (x, y, p) in got.enumerate_pixels() {
                if x < 40 * side / SIDE || y >= 24 * side / SIDE {
                    continue;
                }
                let at = |k: usize| chains[k][l].get_pixel(x, y).0;
                let want = cpu_blend(at(0), [at(1), at(2), at(3)], w);
                for (got, want) in p.0.iter().zip(want) {
                    worst = worst.max(got.abs_diff(want));
                }
            }
            assert!(
                worst <= 1,
                "weights {w:?}, level {level}: a texel in the corner is {worst} levels from the exact blend"
            );
        }
    }
}

/// A small deterministic generator (xorshift) for the sampling test.
struct Xorshift(u64);

impl Xorshift {
    fn unit(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

#[test]
fn every_texel_a_bilinear_sample_inside_a_triangle_reads_is_marked() {
    let mut rng = Xorshift(0x9e37_79b9_7f4a_7c15);
    let (w, h) = (37u32, 23u32);
    let mut marked_total = 0;
    for _ in 0..200 {
        // Small triangles, some across the u = 0 / 1 seam (the texture repeats along u).
        let centre = [rng.unit() * 1.2 - 0.1, 0.1 + 0.8 * rng.unit()];
        let t: [[f32; 2]; 3] = std::array::from_fn(|_| {
            [
                centre[0] + 0.2 * (rng.unit() - 0.5),
                centre[1] + 0.2 * (rng.unit() - 0.5),
            ]
        });
        let mask = sampled_texels(&[t], w, h);
        marked_total += mask.iter().filter(|&&m| m).count();
        for _ in 0..200 {
            let (mut a, mut b) = (rng.unit(), rng.unit());
            if a + b > 1.0 {
                (a, b) = (1.0 - a, 1.0 - b);
            }
            let uv = [0, 1].map(|k| t[0][k] + a * (t[1][k] - t[0][k]) + b * (t[2][k] - t[0][k]));
            // The four texels a bilinear sample at uv reads: repeat along u, clamp along v.
            let (x, y) = (uv[0] * w as f32 - 0.5, uv[1] * h as f32 - 0.5);
            for dy in 0..2 {
                for dx in 0..2 {
                    let tx = (x.floor() as i64 + dx).rem_euclid(w as i64) as u32;
                    let ty = (y.floor() as i64 + dy).clamp(0, h as i64 - 1) as u32;
                    assert!(
                        mask[(ty * w + tx) as usize],
                        "texel ({tx}, {ty}) read at {uv:?} inside {t:?} is not marked"
                    );
                }
            }
        }
    }
    // The triangles cover about 1 % of the texture each; the mask grows them by a texel.
    assert!(
        marked_total < 200 * (w * h) as usize / 10,
        "the masks mark {marked_total} texels over 200 small triangles: far more than they read"
    );
}

#[test]
fn texels_no_triangle_samples_stay_neutral() {
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("a software adapter (lavapipe)");
    let tex = textures();
    // One triangle over the left part of the differing corner (x 40-63, y 0-23).
    let face = [[
        [40.0 / 64.0, 0.0],
        [52.0 / 64.0, 0.0],
        [40.0 / 64.0, 20.0 / 64.0],
    ]];
    let mut blend = TextureBlend::new(&ctx.device, &ctx.queue, &tex, &face);
    let mut whole = TextureBlend::new(&ctx.device, &ctx.queue, &tex, &WHOLE);
    assert!(
        blend.extent().0 < whole.extent().0,
        "the triangle must leave tiles out"
    );
    let w = [0.3, 0.8, 0.5];
    blend.update(&ctx.queue, w);
    whole.update(&ctx.queue, w);
    let got = read_level(&ctx, &blend, 0);
    let full = read_level(&ctx, &whole, 0);
    let mask = sampled_texels(&face, SIDE, SIDE);
    for (x, y, p) in got.enumerate_pixels() {
        let sampled = mask[(y * SIDE + x) as usize];
        if sampled {
            assert_eq!(
                p.0,
                full.get_pixel(x, y).0,
                "sampled texel ({x}, {y}) differs from the whole texture's blend"
            );
        }
    }
    // The corner's far right is never sampled: it keeps the neutral.
    assert_eq!(got.get_pixel(63, 0).0, tex.neutral.get_pixel(63, 0).0);
    assert_ne!(full.get_pixel(63, 0).0, tex.neutral.get_pixel(63, 0).0);
}
