//! The frame's skin texture: the neutral and the \[u\], \[a\], \[i\] viseme textures blended with
//! the frame's weights, `n + Σ wᵢ (tᵢ − n)` in linear light, once per texel into one texture (with
//! its mip chain) that the face pass samples once per fragment.
//!
//! On a software rasteriser four filtered samples per fragment cost more than the rest of the
//! shading. Blending per texel is cheap because the face samples a small part of the texture
//! atlas (about a quarter of the default speaker's texels) and the viseme textures differ from the
//! neutral mostly around the mouth: the blend runs over the 8×8 tiles of each mip level where
//! some texel that a face triangle samples ([`sampled_texels`]) differs in a viseme from the
//! neutral by more than [`VISEME_TOLERANCE`], and only when the weights change. Every other tile
//! holds the neutral, which equals the blend there to within that tolerance or is never read.
//!
//! Each of those tiles is blended with the frame's weights rounded to steps of its own, fine
//! enough that the rounding moves none of its texels by more than [`STALE_LEVELS`] of an 8-bit
//! level (the steps go by the tile's largest difference from the neutral and the sRGB curve's
//! slope at the darkest value the tile can take), and a frame blends again only the tiles whose
//! rounded weights changed, uploading the rows between the first and the last of them. Most
//! tiles differ from the neutral by a few levels only, and follow the weights in coarse steps.
//! A tile's content is a function of the frame's weights alone, so a frame is the same whatever
//! was drawn before it; at zero weights every tile is the neutral, texel for texel.
//!
//! The blend runs on the CPU and its rows are uploaded: on lavapipe, frames ran about a tenth
//! faster than with a compute pass over the same texels, whose texture loads and stores cost the
//! software GPU more than the arithmetic.
//! The sources are kept in linear light, as the neutral and the three differences, and the
//! result is encoded to sRGB through a table of 65,536 steps: at weights (0.3, 0.8, 0.5), 0.6 %
//! of the default speaker's texels come out one level from the exact blend (44 % did from the
//! compute pass, whose power function lavapipe approximates).

use super::offscreen::{linear_to_srgb, srgb_to_linear};

/// An sRGB byte in linear light (`srgb_to_linear` of each byte, made once).
pub(crate) static DECODE: std::sync::LazyLock<[f32; 256]> =
    std::sync::LazyLock::new(|| std::array::from_fn(|i| srgb_to_linear([i as u8, 0, 0])[0]));
use crate::model::CloneTextures;

/// Viseme texels within this many 8-bit levels of the neutral count as equal to it. One level
/// is the rounding of nearly equal photos to 8 bits: on the default speaker 46 % of the texels
/// differ from the neutral by exactly one level and 4.5 % by more.
pub const VISEME_TOLERANCE: u8 = 1;

/// The side of a tile of the blend (texels).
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

/// One mip level's band of rows that the blend rewrites.
struct Band {
    level: u32,
    width: u32,
    /// The band's first row.
    y0: u32,
    /// The band's rows (RGBA8, sRGB bytes): the neutral outside the blended tiles.
    bytes: Vec<u8>,
    /// Each blended texel: its byte offset in `bytes`, then in linear light the neutral and the
    /// three visemes' differences from it (n, u − n, a − n, i − n), three channels each.
    texels: Vec<(u32, [f32; 12])>,
    /// The blended tiles, each a run of `texels`.
    tiles: Vec<Tile>,
}

/// One blended tile, and what it holds now.
struct Tile {
    /// Its texels in the band's list, and its rows in the band.
    texels: std::ops::Range<usize>,
    rows: std::ops::Range<u32>,
    /// The step each weight is rounded to for this tile (0 for a viseme that does not differ
    /// from the neutral here): see [`Tile::rounded`].
    steps: [f32; 3],
    /// The rounded weights the tile holds the blend of (zero: the neutral).
    held: [f32; 3],
}

impl Tile {
    /// The steps for a tile whose texels differ from the neutral by at most `reach` (per
    /// viseme, linear light) and reach no darker than `darkest` for weights in [0, 1]. A weight
    /// rounded to its step moves by at most half of it, which moves a texel's linear value by at
    /// most `step/2 · reach`; where it moves the sRGB curve rises at most as steeply as at
    /// `darkest`. So each viseme gets a third of [`STALE_LEVELS`].
    fn steps(reach: [f32; 3], darkest: f32) -> [f32; 3] {
        let slope = srgb_slope(darkest);
        reach.map(|r| {
            if r > 0.0 {
                2.0 * STALE_LEVELS / 3.0 / (r * slope)
            } else {
                0.0
            }
        })
    }

    /// `weights` rounded to the tile's steps: what the tile is blended with. It depends on the
    /// frame's weights alone, never on earlier frames, so a frame looks the same whatever was
    /// drawn before it.
    fn rounded(&self, weights: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|k| {
            let step = self.steps[k];
            if step > 0.0 {
                // Within [0, 1] still, and as close to the weight.
                ((weights[k] / step).round() * step).clamp(0.0, 1.0)
            } else {
                0.0
            }
        })
    }
}

/// How far (8-bit levels) a tile's rounded weights may move its texels from the blend at the
/// frame's weights. With the rounding to 8 bits a texel is then within one level of the exact
/// blend.
pub const STALE_LEVELS: f32 = 0.5;

/// The slope of the sRGB encoding (8-bit levels per unit of linear light) at `x`, which only
/// falls as `x` rises.
fn srgb_slope(x: f32) -> f32 {
    if x <= 0.0031308 {
        12.92 * 255.0
    } else {
        255.0 * 1.055 / 2.4 * x.powf(-7.0 / 12.0)
    }
}

/// The blended skin texture of one clone on the GPU: a [`TexelBlend`] whose changed rows are
/// uploaded.
pub struct TextureBlend {
    texture: wgpu::Texture,
    /// sRGB view of the blended texture, all mip levels: what the face pass samples.
    view: wgpu::TextureView,
    texels: TexelBlend,
}

/// The blend on the CPU: which tiles of which mip levels follow the weights, the rows it
/// rewrites, and the weights each tile holds. It hands the rows that change to a writer: the
/// GPU texture's upload, or the CPU renderer's copy of the mip chain.
pub struct TexelBlend {
    bands: Vec<Band>,
    /// The weights the texture holds now (all zero: the neutral it starts as), from this mip
    /// level on (the levels above it may hold older weights).
    current: ([f32; 3], u32),
    /// Tiles and texels blended so far, over all updates.
    blended: (u64, u64),
}

/// The sRGB byte of a linear value in [0, 1] (clamped), through the blend's table of 65,536
/// steps.
pub(crate) fn encode_srgb(x: f32) -> u8 {
    ENCODE[(x.clamp(0.0, 1.0) * u16::MAX as f32 + 0.5) as usize]
}

/// Linear light in [0, 1], at 65,536 steps, to the sRGB byte (made once, for every blend).
static ENCODE: std::sync::LazyLock<Vec<u8>> = std::sync::LazyLock::new(|| {
    (0..=u16::MAX)
        .map(|i| {
            let s = linear_to_srgb(i as f64 / u16::MAX as f64);
            (s * 255.0).round().clamp(0.0, 255.0) as u8
        })
        .collect()
});

impl TextureBlend {
    /// Uploads the neutral (with its mip chain) as the blended texture and prepares the blend.
    /// `sampled_by` holds the triangles (texture coordinates) of the surfaces that sample the
    /// texture: the blend leaves the texels that no sample inside them reads (the atlas's empty
    /// space, most of it) at the neutral, which no frame can show.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        textures: &CloneTextures,
        sampled_by: &[[[f32; 2]; 3]],
    ) -> Self {
        let (w, h) = textures.neutral.dimensions();
        let chains: Vec<Vec<image::RgbaImage>> =
            textures.all().iter().map(|t| mip_chain(t)).collect();
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("blended skin texture"),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
            mip_level_count: chains[0].len() as u32,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            usage: wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_DST
                | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        for (level, img) in chains[0].iter().enumerate() {
            write_rows(queue, &texture, level as u32, 0, img.width(), img.as_raw());
        }
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        TextureBlend {
            texture,
            view,
            texels: TexelBlend::new(&chains, sampled_by),
        }
    }

    /// The blended texture (sRGB, all mip levels) for the face pass to sample.
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// How many tiles and texels (over all mip levels) a blend may update.
    pub fn extent(&self) -> (usize, usize) {
        self.texels.extent()
    }

    /// How many tiles and texels all the updates so far blended (the others' rounded weights
    /// had not changed).
    pub fn blended(&self) -> (u64, u64) {
        self.texels.blended()
    }

    /// Blends for `weights` (each clamped to [0, 1], as [`crate::model::clone::texture_weights`]
    /// gives them) and writes the rows of the tiles that changed to `queue` (they reach the
    /// texture before the next submission's commands run).
    pub fn update(&mut self, queue: &wgpu::Queue, weights: [f32; 3]) {
        let texture = &self.texture;
        self.texels.update(weights, |level, y0, width, bytes| {
            write_rows(queue, texture, level, y0, width, bytes)
        });
    }
}

impl TexelBlend {
    /// Prepares the blend of the mip `chains` of the neutral and the \[u\], \[a\], \[i\]
    /// textures, in that order (sRGB bytes, [`mip_chain`]); it holds the neutral at first.
    /// `sampled_by` as for [`TextureBlend::new`].
    pub fn new(chains: &[Vec<image::RgbaImage>], sampled_by: &[[[f32; 2]; 3]]) -> Self {
        let mut bands = Vec::new();
        for (level, neutral) in chains[0].iter().enumerate() {
            let visemes: Vec<&image::RgbaImage> = chains[1..].iter().map(|c| &c[level]).collect();
            let (lw, lh) = neutral.dimensions();
            let sampled = sampled_texels(sampled_by, lw, lh);
            let level_tiles = differing_tiles(neutral, &visemes, &sampled);
            let (Some(y0), Some(y1)) = (
                level_tiles.iter().map(|t| t[1]).min(),
                level_tiles.iter().map(|t| (t[1] + TILE).min(lh)).max(),
            ) else {
                continue;
            };
            let mut band_texels = Vec::new();
            let mut band_tiles = Vec::new();
            let decode = &*DECODE;
            for &[tx, ty] in &level_tiles {
                let first = band_texels.len();
                for y in ty..(ty + TILE).min(lh) {
                    for x in tx..(tx + TILE).min(lw) {
                        let linear = |img: &image::RgbaImage| {
                            let p = img.get_pixel(x, y).0;
                            [
                                decode[p[0] as usize],
                                decode[p[1] as usize],
                                decode[p[2] as usize],
                            ]
                        };
                        let n = linear(neutral);
                        let mut v = [0.0f32; 12];
                        v[..3].copy_from_slice(&n[..3]);
                        for (k, t) in visemes.iter().enumerate() {
                            let t = linear(t);
                            for c in 0..3 {
                                v[3 * (k + 1) + c] = t[c] - n[c];
                            }
                        }
                        band_texels.push((4 * (lw * (y - y0) + x), v));
                    }
                }
                let texels = first..band_texels.len();
                let tile = &band_texels[texels.clone()];
                let reach = std::array::from_fn(|k| {
                    tile.iter()
                        .flat_map(|(_, v)| v[3 * (k + 1)..3 * (k + 2)].iter())
                        .fold(0.0f32, |m, d| m.max(d.abs()))
                });
                // The darkest any texel can get with the weights in [0, 1]: each viseme that
                // darkens it, all the way.
                let darkest = tile
                    .iter()
                    .flat_map(|(_, v)| {
                        (0..3).map(|c| v[c] + (1..4).map(|k| v[3 * k + c].min(0.0)).sum::<f32>())
                    })
                    .fold(f32::INFINITY, f32::min);
                band_tiles.push(Tile {
                    steps: Tile::steps(reach, darkest),
                    texels,
                    rows: ty - y0..(ty + TILE).min(lh) - y0,
                    held: [0.0; 3],
                });
            }
            bands.push(Band {
                level: level as u32,
                width: lw,
                y0,
                bytes: neutral.as_raw()[(4 * lw * y0) as usize..(4 * lw * y1) as usize].to_vec(),
                texels: band_texels,
                tiles: band_tiles,
            });
        }
        TexelBlend {
            bands,
            current: ([0.0; 3], 0),
            blended: (0, 0),
        }
    }

    /// How many tiles and texels (over all mip levels) a blend may update.
    pub fn extent(&self) -> (usize, usize) {
        self.bands.iter().fold((0, 0), |(tiles, texels), b| {
            (tiles + b.tiles.len(), texels + b.texels.len())
        })
    }

    /// How many tiles and texels all the updates so far blended (the others' rounded weights
    /// had not changed).
    pub fn blended(&self) -> (u64, u64) {
        self.blended
    }

    /// Blends for `weights` (each clamped to [0, 1], as [`crate::model::clone::texture_weights`]
    /// gives them) and hands the rows of the tiles that changed to `write` as (mip level, first
    /// row, width, the rows' RGBA8 sRGB bytes).
    pub fn update(&mut self, weights: [f32; 3], mut write: impl FnMut(u32, u32, u32, &[u8])) {
        self.blend(weights, 0, &mut |_, _, _| {}, &mut write);
    }

    /// As [`TexelBlend::update`], but hands each texel blended again to `texel` as (mip level,
    /// its index in the level, its sRGB bytes), for mip levels `first_level` and smaller only:
    /// the levels above keep what they hold until an update asks for them.
    pub fn update_texels(
        &mut self,
        weights: [f32; 3],
        first_level: u32,
        mut texel: impl FnMut(u32, usize, [u8; 3]),
    ) {
        self.blend(weights, first_level, &mut texel, &mut |_, _, _, _| {});
    }

    fn blend(
        &mut self,
        weights: [f32; 3],
        first_level: u32,
        texel: &mut impl FnMut(u32, usize, [u8; 3]),
        write: &mut impl FnMut(u32, u32, u32, &[u8]),
    ) {
        let weights = weights.map(|w| w.clamp(0.0, 1.0));
        let (held, from) = self.current;
        if held == weights && from <= first_level {
            return;
        }
        self.current = (weights, first_level);
        let steps = u16::MAX as f32;
        let encode = &*ENCODE;
        for band in self.bands.iter_mut().filter(|b| b.level >= first_level) {
            // The rows of the tiles blended again, which are uploaded.
            let mut rows: Option<std::ops::Range<u32>> = None;
            let first_texel = band.y0 as usize * band.width as usize;
            for tile in &mut band.tiles {
                let held = tile.rounded(weights);
                if held == tile.held {
                    continue;
                }
                let [wu, wa, wi] = held;
                for (at, v) in &band.texels[tile.texels.clone()] {
                    let at = *at as usize;
                    let rgb: [u8; 3] = std::array::from_fn(|c| {
                        let x = v[c] + wu * v[3 + c] + wa * v[6 + c] + wi * v[9 + c];
                        encode[(x.clamp(0.0, 1.0) * steps + 0.5) as usize]
                    });
                    band.bytes[at..at + 3].copy_from_slice(&rgb);
                    texel(band.level, first_texel + at / 4, rgb);
                }
                tile.held = held;
                self.blended.0 += 1;
                self.blended.1 += tile.texels.len() as u64;
                rows = Some(match rows {
                    Some(r) => r.start.min(tile.rows.start)..r.end.max(tile.rows.end),
                    None => tile.rows.clone(),
                });
            }
            let Some(rows) = rows else {
                continue;
            };
            let row_bytes = 4 * band.width as usize;
            write(
                band.level,
                band.y0 + rows.start,
                band.width,
                &band.bytes[rows.start as usize * row_bytes..rows.end as usize * row_bytes],
            );
        }
    }
}

/// Writes whole rows (RGBA8, `width` texels each) into `texture`'s mip `level` from row `y0`.
fn write_rows(
    queue: &wgpu::Queue,
    texture: &wgpu::Texture,
    level: u32,
    y0: u32,
    width: u32,
    bytes: &[u8],
) {
    let rows = bytes.len() as u32 / (4 * width);
    queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: level,
            origin: wgpu::Origin3d { x: 0, y: y0, z: 0 },
            aspect: wgpu::TextureAspect::All,
        },
        bytes,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(4 * width),
            rows_per_image: Some(rows),
        },
        wgpu::Extent3d {
            width,
            height: rows,
            depth_or_array_layers: 1,
        },
    );
}
