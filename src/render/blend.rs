//! The frame's skin texture: the neutral and the \[u\], \[a\], \[i\] viseme textures blended with
//! the frame's weights, `n + Σ wᵢ (tᵢ − n)`, once per texel into one texture (with its mip chain)
//! that the face pass samples once per fragment.
//!
//! On a software rasteriser four filtered samples per fragment cost more than the rest of the
//! shading. Blending per texel is cheap because the face samples a small part of the texture
//! atlas (about a quarter of the default speaker's texels) and the viseme textures differ from the
//! neutral mostly around the mouth: the blend runs over the 8×8 tiles of each mip level where
//! some texel that a face triangle samples ([`sampled_texels`]) differs in a viseme from the
//! neutral by more than [`VISEME_TOLERANCE`], and only when the weights change. Every other tile
//! holds the neutral, which equals the blend there to within that tolerance or is never read.

use super::layout;
use crate::model::CloneTextures;

/// Viseme texels within this many 8-bit levels of the neutral count as equal to it. One level
/// is the rounding of nearly equal photos to 8 bits: on the default speaker 46 % of the texels
/// differ from the neutral by exactly one level and 4.5 % by more.
pub const VISEME_TOLERANCE: u8 = 1;

/// The side of a tile of the blend (texels; blend.wgsl's `TILE`): one invocation of the compute
/// shader blends one tile.
pub const TILE: u32 = 8;

/// Halves an image (box filter) down to 1×1: the mip chain of a texture.
pub fn mip_chain(img: &image::RgbaImage) -> Vec<image::RgbaImage> {
    let mut chain = vec![img.clone()];
    loop {
        let prev = chain.last().expect("the chain starts with the image");
        let (w, h) = prev.dimensions();
        if w == 1 && h == 1 {
            break;
        }
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let next = image::RgbaImage::from_fn(nw, nh, |x, y| {
            let mut acc = [0u32; 4];
            let mut count = 0;
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (sx, sy) = ((2 * x + dx).min(w - 1), (2 * y + dy).min(h - 1));
                let p = prev.get_pixel(sx, sy).0;
                for k in 0..4 {
                    acc[k] += p[k] as u32;
                }
                count += 1;
            }
            image::Rgba(acc.map(|a| ((a + count / 2) / count) as u8))
        });
        chain.push(next);
    }
    chain
}

/// The origins (texels) of the tiles of one mip level where a viseme texture differs from the
/// neutral by more than [`VISEME_TOLERANCE`] in some channel at a texel that `sampled` (one flag
/// per texel, row by row: [`sampled_texels`]) marks as read by the face.
pub fn differing_tiles(
    neutral: &image::RgbaImage,
    visemes: &[&image::RgbaImage],
    sampled: &[bool],
) -> Vec<[u32; 2]> {
    let (w, h) = neutral.dimensions();
    let mut tiles = Vec::new();
    for ty in (0..h).step_by(TILE as usize) {
        for tx in (0..w).step_by(TILE as usize) {
            let differs = (ty..(ty + TILE).min(h)).any(|y| {
                (tx..(tx + TILE).min(w)).any(|x| {
                    if !sampled[(y * w + x) as usize] {
                        return false;
                    }
                    let n = neutral.get_pixel(x, y).0;
                    visemes.iter().any(|t| {
                        let p = t.get_pixel(x, y).0;
                        (0..3).any(|c| p[c].abs_diff(n[c]) > VISEME_TOLERANCE)
                    })
                })
            });
            if differs {
                tiles.push([tx, ty]);
            }
        }
    }
    tiles
}

/// Which texels of a `width`×`height` mip level a bilinear sample inside one of `triangles`
/// (texture coordinates, the surfaces that sample the texture) can read, row by row.
///
/// A sample at `p` (in texels) reads the four texels whose centres lie less than one texel from
/// `p` along each axis, so a texel is read when its centre lies in a triangle grown by one texel:
/// each edge's half-plane moved out by `|n.x| + |n.y|` for the edge normal `n`, which contains
/// that Minkowski sum. The texture repeats along u (the sampler's address mode), so columns wrap.
pub fn sampled_texels(triangles: &[[[f32; 2]; 3]], width: u32, height: u32) -> Vec<bool> {
    let (w, h) = (width as i64, height as i64);
    let mut mask = vec![false; (w * h) as usize];
    for t in triangles {
        let p = t.map(|[u, v]| [u as f64 * w as f64, v as f64 * h as f64]);
        let area =
            (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[1][1] - p[0][1]) * (p[2][0] - p[0][0]);
        if area == 0.0 || !area.is_finite() {
            // A degenerate triangle covers no fragment.
            continue;
        }
        let sign = area.signum();
        // Each edge as `a·x + b·y + c ≥ −(|a| + |b|)` on the inside, grown by one texel.
        let edges = [(0, 1), (1, 2), (2, 0)].map(|(i, j)| {
            let (a, b) = (-(p[j][1] - p[i][1]) * sign, (p[j][0] - p[i][0]) * sign);
            (a, b, -(a * p[i][0] + b * p[i][1]), a.abs() + b.abs())
        });
        let lo = |k: usize| p.iter().map(|q| q[k]).fold(f64::INFINITY, f64::min) - 1.0;
        let hi = |k: usize| p.iter().map(|q| q[k]).fold(f64::NEG_INFINITY, f64::max) + 1.0;
        let (x0, x1) = (lo(0).floor() as i64, hi(0).ceil() as i64);
        let (y0, y1) = (
            lo(1).floor().max(0.0) as i64,
            hi(1).ceil().min(h as f64 - 1.0) as i64,
        );
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
                if edges
                    .iter()
                    .all(|&(a, b, c, grow)| a * cx + b * cy + c >= -grow)
                {
                    mask[(y * w + x.rem_euclid(w)) as usize] = true;
                }
            }
        }
    }
    mask
}

/// Workgroups per row of a dispatch (blend.wgsl's `ROW`).
const ROW: u32 = 65535;

/// One mip level's dispatch.
struct Level {
    bind_group: wgpu::BindGroup,
    tiles: u32,
}

/// The blended skin texture of one clone and the compute pass that updates it.
pub struct TextureBlend {
    /// sRGB view of the blended texture, all mip levels: what the face pass samples.
    view: wgpu::TextureView,
    weights: wgpu::Buffer,
    pipeline: wgpu::ComputePipeline,
    levels: Vec<Level>,
    /// The weights the texture holds now (all zero: the neutral it starts as).
    current: [f32; 3],
    tiles: usize,
    texels: usize,
}

impl TextureBlend {
    /// Uploads the four textures (with mip chains) and prepares the blend; the texture starts as
    /// the neutral. `sampled_by` holds the triangles (texture coordinates) of the surfaces that
    /// sample the texture: the blend leaves the texels that no sample inside them reads (the
    /// atlas's empty space, most of it) at the neutral, which no frame can show.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        textures: &CloneTextures,
        sampled_by: &[[[f32; 2]; 3]],
    ) -> Self {
        let (w, h) = textures.neutral.dimensions();
        let chains: Vec<Vec<image::RgbaImage>> =
            textures.all().iter().map(|t| mip_chain(t)).collect();
        let level_count = chains[0].len() as u32;
        let size = |layers| wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: layers,
        };
        let sources = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shape-free textures"),
            size: size(4),
            mip_level_count: level_count,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        // The bytes are sRGB; the storage view writes them as plain unorm (encoded by the
        // shader) and the face pass samples them through an sRGB view.
        let blended = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("blended skin texture"),
            size: size(1),
            mip_level_count: level_count,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::STORAGE_BINDING
                | wgpu::TextureUsages::COPY_DST
                | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[wgpu::TextureFormat::Rgba8UnormSrgb],
        });
        let write = |texture: &wgpu::Texture, layer: u32, level: u32, img: &image::RgbaImage| {
            let (lw, lh) = img.dimensions();
            queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: level,
                    origin: wgpu::Origin3d {
                        x: 0,
                        y: 0,
                        z: layer,
                    },
                    aspect: wgpu::TextureAspect::All,
                },
                img.as_raw(),
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(4 * lw),
                    rows_per_image: Some(lh),
                },
                wgpu::Extent3d {
                    width: lw,
                    height: lh,
                    depth_or_array_layers: 1,
                },
            );
        };
        for (layer, chain) in chains.iter().enumerate() {
            for (level, img) in chain.iter().enumerate() {
                write(&sources, layer as u32, level as u32, img);
            }
        }
        for (level, img) in chains[0].iter().enumerate() {
            write(&blended, 0, level as u32, img);
        }
        let weights = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("blend weights"),
            size: 16,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("texture blend"),
            entries: &[
                layout::uniform(0, wgpu::ShaderStages::COMPUTE),
                layout::texture(
                    1,
                    wgpu::ShaderStages::COMPUTE,
                    wgpu::TextureViewDimension::D2Array,
                    false,
                ),
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::StorageTexture {
                        access: wgpu::StorageTextureAccess::WriteOnly,
                        format: wgpu::TextureFormat::Rgba8Unorm,
                        view_dimension: wgpu::TextureViewDimension::D2,
                    },
                    count: None,
                },
                layout::storage(3, wgpu::ShaderStages::COMPUTE),
            ],
        });
        let mut levels = Vec::new();
        let (mut tile_total, mut texels) = (0, 0);
        for level in 0..level_count {
            let visemes: Vec<&image::RgbaImage> =
                chains[1..].iter().map(|c| &c[level as usize]).collect();
            let (lw, lh) = chains[0][level as usize].dimensions();
            let sampled = sampled_texels(sampled_by, lw, lh);
            let tiles = differing_tiles(&chains[0][level as usize], &visemes, &sampled);
            if tiles.is_empty() {
                continue;
            }
            tile_total += tiles.len();
            texels += tiles
                .iter()
                .map(|&[x, y]| (TILE.min(lw - x) * TILE.min(lh - y)) as usize)
                .sum::<usize>();
            use wgpu::util::DeviceExt;
            let tile_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("blend tiles"),
                contents: bytemuck::cast_slice(&tiles),
                usage: wgpu::BufferUsages::STORAGE,
            });
            let one_level = |format, dimension| wgpu::TextureViewDescriptor {
                format: Some(format),
                dimension: Some(dimension),
                base_mip_level: level,
                mip_level_count: Some(1),
                ..Default::default()
            };
            let source_view = sources.create_view(&one_level(
                wgpu::TextureFormat::Rgba8UnormSrgb,
                wgpu::TextureViewDimension::D2Array,
            ));
            let target_view = blended.create_view(&one_level(
                wgpu::TextureFormat::Rgba8Unorm,
                wgpu::TextureViewDimension::D2,
            ));
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("texture blend level"),
                layout: &layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: weights.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(&source_view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::TextureView(&target_view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: tile_buffer.as_entire_binding(),
                    },
                ],
            });
            levels.push(Level {
                bind_group,
                tiles: tiles.len() as u32,
            });
        }
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("blend.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/blend.wgsl").into()),
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("texture blend"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("texture blend"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let view = blended.create_view(&wgpu::TextureViewDescriptor {
            format: Some(wgpu::TextureFormat::Rgba8UnormSrgb),
            usage: Some(wgpu::TextureUsages::TEXTURE_BINDING),
            ..Default::default()
        });
        TextureBlend {
            view,
            weights,
            pipeline,
            levels,
            current: [0.0; 3],
            tiles: tile_total,
            texels,
        }
    }

    /// The blended texture (sRGB, all mip levels) for the face pass to sample.
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// How many tiles and texels (over all mip levels) a blend updates.
    pub fn extent(&self) -> (usize, usize) {
        (self.tiles, self.texels)
    }

    /// Records the blend for `weights` into `encoder` (the weights are written to `queue` now),
    /// unless the texture already holds those weights.
    pub fn encode(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        queue: &wgpu::Queue,
        weights: [f32; 3],
    ) {
        if self.current == weights {
            return;
        }
        self.current = weights;
        queue.write_buffer(
            &self.weights,
            0,
            bytemuck::cast_slice(&[weights[0], weights[1], weights[2], 0.0]),
        );
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("texture blend"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        for level in &self.levels {
            pass.set_bind_group(0, &level.bind_group, &[]);
            let groups = level.tiles.div_ceil(64);
            pass.dispatch_workgroups(groups.min(ROW), groups.div_ceil(ROW), 1);
        }
    }
}
