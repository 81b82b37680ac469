//! The per-frame texture blend (`render::blend`): the blended texture equals the blend
//! `n + Σ wᵢ (tᵢ − n)` computed on the CPU in linear light, at every mip level, to within the
//! tolerance; the tiles that are not blended hold the neutral; and the texture returns to the
//! neutral when the weights go back to zero.

use image::{Rgba, RgbaImage};
use talkinghead::model::CloneTextures;
use talkinghead::render::blend::{mip_chain, TextureBlend, VISEME_TOLERANCE};
use talkinghead::render::offscreen::srgb_to_linear;
use talkinghead::render::{AdapterChoice, GpuContext};

const SIDE: u32 = 64;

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
    let mut blend = TextureBlend::new(&ctx.device, &ctx.queue, &tex);
    let (tiles, _) = blend.extent();
    assert!(tiles > 0, "the corner that differs must be blended");
    let w = [0.3, 0.8, 0.5];
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    blend.encode(&mut encoder, &ctx.queue, w);
    ctx.queue.submit([encoder.finish()]);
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
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    blend.encode(&mut encoder, &ctx.queue, [0.0; 3]);
    ctx.queue.submit([encoder.finish()]);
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
