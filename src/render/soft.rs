//! The face pass on the CPU: the same deformation, shading, mouth cavity and FXAA as the wgpu
//! path ([`super::HeadRenderer`]), written for this one kind of mesh and run on the CPU's
//! threads, for machines without a GPU.
//!
//! On a software Vulkan driver (lavapipe) most of a frame's time is fixed cost inside the
//! driver: binning and setting up every submitted triangle, three compute dispatches, and a
//! generic shader interpreter for every fragment (`render.rs` in `benches/` measures it). This
//! renderer does only what the head needs:
//! - the deformation over each vertex's nonzero deltas, and the normals (`deform::CpuDeform`);
//! - a visibility pass per band of rows: per pixel, the nearest front face and its depth, then
//!   the back faces nearer than it where the even-odd fill of the skin's open edges marks the
//!   mouth's opening (what the GPU's stencil marks);
//! - one shading per visible pixel, the WGSL shader's arithmetic, eight pixels at a time;
//! - FXAA over the rectangle the head covers, with the four diagonal lumas shared between
//!   neighbouring pixels.
//!
//! Edges are watertight: corners are snapped to a fixed-point grid and the edge functions are
//! integer, so a pixel centre on an edge shared by two triangles belongs to exactly one of them
//! (the top-left rule). Texture filtering is trilinear, at a level of detail taken once per
//! triangle (at its centroid, from the longer of the two derivative vectors of the
//! perspective-correct texture coordinates), where a GPU takes it per 2×2 pixels; the tests
//! bound the difference from the GPU's image.

use std::sync::Mutex;
use std::time::Instant;

use glam::{Mat4, Vec3, Vec4};
use image::RgbaImage;
use wide::f32x8;

use super::blend::{encode_srgb, mip_chain, TexelBlend, DECODE};
use super::deform::{CpuDeform, CpuFrame, DeformData};
use super::scene::{
    head_pivot, kind, material_kind, open_edges, scene_uniform, textured_triangles, Antialias,
    FrameParams, SceneUniform,
};
use super::units::FaceUnits;
use crate::model::clone::SpeakerClone;

/// Material kinds, the face pass's numbers in the byte a vertex keeps.
const SKIN: u8 = kind::SKIN as u8;
const TEETH: u8 = kind::TEETH as u8;
const TONGUE: u8 = kind::TONGUE as u8;
const EYES: u8 = kind::EYES as u8;

/// No triangle at this pixel.
const EMPTY: u32 = u32::MAX;
/// Set in a pixel's triangle when a back face (the cavity) is what shows there.
const BACK: u32 = 1 << 31;
/// Rows per unit of work that one thread takes at a time.
const BAND: usize = 16;
/// FXAA's reach: the pixels around the head's that it may change.
const MARGIN: i32 = 2;

/// Per-vertex attributes that never change.
#[derive(Clone, Copy, Debug)]
struct Attr {
    uv: [f32; 2],
    color: [f32; 3],
    kind: u8,
    cavity: f32,
}

/// One skin-texture mip level in linear light (the sRGB bytes decoded; w unused), as the
/// blend keeps it up to date.
struct Level {
    width: usize,
    height: usize,
    texels: Vec<Vec4>,
}

/// A triangle on screen, as the visibility passes read it (set up once per frame).
///
/// Its edges are evaluated in fixed point, corners snapped to 1/[`SUBPIXEL`] of a pixel as a
/// GPU's rasteriser does: exact integer arithmetic, so that the two triangles on an edge get
/// exactly opposite values there, and a pixel centre on it goes to the one it is a top or left
/// edge of (the bias). No pixel is missed or drawn twice.
#[derive(Clone, Copy, Debug, Default)]
struct Raster {
    /// Pixel rectangle (x0, y0, x1, y1), end exclusive, in target pixels.
    bbox: [i32; 4],
    /// Edge i (opposite corner i), positive inside: `a·X + b·Y + c` at fixed-point position
    /// (X, Y), minus one where a centre on the edge is outside.
    a: [i64; 3],
    b: [i64; 3],
    c: [i64; 3],
    /// Depth: `z = z[0]·x + z[1]·y + z[2]` at pixel position (x, y).
    z: [f32; 3],
    /// Twice the area (pixels²).
    area: f32,
}

/// Fixed-point steps per pixel of the rasteriser.
const SUBPIXEL: i64 = 256;

/// A triangle's attributes as the shading reads them: each, divided by w, is affine on
/// screen, `A·(x − ox) + B·(y − oy) + C` from the triangle's first corner (ox, oy).
#[derive(Clone, Copy, Debug, Default)]
struct Interp {
    origin: [f32; 2],
    /// 1/w; the position (3); the normal (3); the texture coordinates (2); the cavity factor.
    planes: [[f32; 3]; PLANES],
    color: [f32; 3],
    kind: u8,
    /// The skin texture's level of detail (clamped to its levels), taken at the centroid.
    lod: f32,
}

/// The attributes [`Interp`] carries.
const PLANES: usize = 10;

/// Where the frames' time went (seconds, summed).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SoftTimes {
    pub frames: u64,
    /// Deformation, normals, projection and the triangles' setup.
    pub deform: f64,
    /// The visibility passes (and the texture blend beside them).
    pub visible: f64,
    /// Shading the visible pixels.
    pub shade: f64,
    /// FXAA (or the 2×2 downsampling of `msaa4`).
    pub antialias: f64,
}

impl SoftTimes {
    /// The time spent since `earlier` (an earlier reading of the same renderer).
    pub fn since(&self, earlier: &SoftTimes) -> SoftTimes {
        SoftTimes {
            frames: self.frames - earlier.frames,
            deform: self.deform - earlier.deform,
            visible: self.visible - earlier.visible,
            shade: self.shade - earlier.shade,
            antialias: self.antialias - earlier.antialias,
        }
    }
}

/// Renders one clone's frames on the CPU. Create once; call [`SoftRenderer::render`] per frame.
pub struct SoftRenderer {
    deform: CpuDeform,
    /// Twice each skin triangle's area in texels² of the texture's top level (0 for the other
    /// parts): with its area on screen, the least mip level it samples.
    uv_area: Vec<f32>,
    /// The first mip level the frame's skin samples.
    first_level: u32,
    attrs: Vec<Attr>,
    /// The skin's open edges (the rims of the mouth, the eyes and the neck), whose even-odd
    /// fill on screen marks where the inside of the head can show.
    opening: Vec<(u32, u32)>,
    blend: TexelBlend,
    levels: Vec<Level>,
    texture_blend: [[f64; 7]; 3],
    antialias: Antialias,
    threads: usize,
    /// Where red, green and blue go in each pixel's four bytes ([0, 1, 2]: RGBA).
    order: [usize; 3],
    // Per-frame state, kept to reuse its memory.
    frame: CpuFrame,
    /// Screen x, y (pixels, y down), depth (0..1) and 1/w of each vertex; None behind the eye.
    screen: Vec<Option<[f32; 4]>>,
    /// The triangles on screen: each one's raster and attributes, and its index in
    /// `triangles`.
    rasters: Vec<Raster>,
    interps: Vec<Interp>,
    kept: Vec<u32>,
    /// Whether each of `rasters` faces the camera.
    facing: Vec<bool>,
    /// For each band of [`BAND`] rows of the head's rectangle, its front and back faces
    /// (indices into `rasters`).
    front_bins: Vec<Vec<u32>>,
    back_bins: Vec<Vec<u32>>,
    /// The open edges on screen (x, y of both ends), and the rectangle around them.
    segments: Vec<[f32; 4]>,
    opening_box: [i32; 4],
    depth: Vec<f32>,
    ids: Vec<u32>,
    parity: Vec<u8>,
    linear: Vec<[f32; 3]>,
    times: SoftTimes,
}

/// An sRGB colour in linear light.
fn decoded(rgb: [u8; 3]) -> Vec4 {
    Vec4::new(
        DECODE[rgb[0] as usize],
        DECODE[rgb[1] as usize],
        DECODE[rgb[2] as usize],
        0.0,
    )
}

impl SoftRenderer {
    /// Prepares `clone` (with the channel Face Units that poses move, when given) for frames
    /// antialiased by `antialias`.
    pub fn new(
        clone: &SpeakerClone,
        units: Option<&FaceUnits>,
        antialias: Antialias,
    ) -> SoftRenderer {
        let (mesh, units) = super::eyes::drawn(&clone.mesh, units);
        let data = DeformData::with_units(&mesh, units.as_deref());
        let n = data.vertex_count();
        let deform = CpuDeform::new(&data, head_pivot(clone));
        let cavity = super::cavity::cavity_factors(&mesh);
        let mut attrs = Vec::with_capacity(n);
        for part in &mesh.parts {
            let kind = material_kind(part) as u8;
            // The GPU reads the base colour as 8-bit unorm.
            let color = part
                .base_color
                .map(|x| (x.clamp(0.0, 1.0) * 255.0).round() / 255.0);
            for v in 0..part.vertex_count() {
                attrs.push(Attr {
                    uv: part.uvs.get(v).copied().unwrap_or([0.0, 0.0]),
                    color: [color[0], color[1], color[2]],
                    kind,
                    cavity: cavity[attrs.len()],
                });
            }
        }
        let triangles = deform.triangles();
        let skin_triangles: Vec<[u32; 3]> = data
            .parts
            .iter()
            .find(|p| p.name == crate::model::clone::SKIN)
            .map(|p| {
                let first = p.first_index as usize / 3;
                triangles[first..first + p.index_count as usize / 3].to_vec()
            })
            .unwrap_or_default();
        let chains: Vec<Vec<RgbaImage>> =
            clone.textures.all().iter().map(|t| mip_chain(t)).collect();
        let blend = TexelBlend::new(&chains, &textured_triangles(clone));
        let levels = chains[0]
            .iter()
            .map(|img| Level {
                width: img.width() as usize,
                height: img.height() as usize,
                texels: img.pixels().map(|p| decoded([p[0], p[1], p[2]])).collect(),
            })
            .collect();
        let (tw, th) = clone.textures.neutral.dimensions();
        let uv_area = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| attrs[v as usize]);
                if a.kind != SKIN {
                    return 0.0;
                }
                let (e1, e2) = (
                    [b.uv[0] - a.uv[0], b.uv[1] - a.uv[1]],
                    [c.uv[0] - a.uv[0], c.uv[1] - a.uv[1]],
                );
                (e1[0] * e2[1] - e1[1] * e2[0]).abs() * tw as f32 * th as f32
            })
            .collect();
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get().min(16));
        SoftRenderer {
            opening: open_edges(&data, &skin_triangles),
            deform,
            uv_area,
            first_level: 0,
            attrs,
            blend,
            levels,
            texture_blend: clone.file.texture_blend,
            antialias,
            threads,
            order: [0, 1, 2],
            frame: CpuFrame::default(),
            screen: Vec::new(),
            rasters: Vec::new(),
            interps: Vec::new(),
            kept: Vec::new(),
            facing: Vec::new(),
            front_bins: Vec::new(),
            back_bins: Vec::new(),
            segments: Vec::new(),
            opening_box: [0; 4],
            depth: Vec::new(),
            ids: Vec::new(),
            parity: Vec::new(),
            linear: Vec::new(),
            times: SoftTimes::default(),
        }
    }

    /// Switches the antialiasing of the next frames.
    pub fn set_antialias(&mut self, antialias: Antialias) {
        self.antialias = antialias;
    }

    /// Writes the next frames' pixels as blue, green, red, alpha (`true`: the byte order of a
    /// BGRA surface) or as red, green, blue, alpha (`false`, the default).
    pub fn set_bgra(&mut self, bgra: bool) {
        self.order = if bgra { [2, 1, 0] } else { [0, 1, 2] };
    }

    /// Replaces the texture-blend matrix B of `speaker.ron`.
    pub fn set_texture_blend(&mut self, blend: [[f64; 7]; 3]) {
        self.texture_blend = blend;
    }

    /// Where the time of the frames so far went.
    pub fn times(&self) -> SoftTimes {
        self.times
    }

    /// Draws `frame` at `width`×`height`: sRGB bytes, as the GPU's sRGB target would hold
    /// them (red, green, blue, alpha, or blue first after [`SoftRenderer::set_bgra`]).
    pub fn render(&mut self, frame: &FrameParams, size: (u32, u32)) -> RgbaImage {
        self.render_into(frame, size, Vec::new())
    }

    /// As [`SoftRenderer::render`], into the memory of `buffer` (a frame handed back, say), so
    /// that a stream of frames allocates none.
    pub fn render_into(
        &mut self,
        frame: &FrameParams,
        (width, height): (u32, u32),
        buffer: Vec<u8>,
    ) -> RgbaImage {
        let img = if self.antialias == Antialias::Msaa4 {
            // Four samples per pixel as a 2×2 grid, averaged in linear light.
            let big = self.draw(frame, (2 * width, 2 * height), false, Vec::new());
            let t = Instant::now();
            let out = downsample(&big);
            self.times.antialias += t.elapsed().as_secs_f64();
            out
        } else {
            let fxaa = self.antialias == Antialias::Fxaa;
            self.draw(frame, (width, height), fxaa, buffer)
        };
        self.times.frames += 1;
        img
    }

    /// One frame at `size`, with FXAA or without, in the memory of `buffer`.
    fn draw(
        &mut self,
        frame: &FrameParams,
        (w, h): (u32, u32),
        fxaa: bool,
        mut buffer: Vec<u8>,
    ) -> RgbaImage {
        let t0 = Instant::now();
        let uniform = scene_uniform(&self.texture_blend, frame, w as f32 / h as f32);
        self.deform.run(&frame.params, &frame.pose, &mut self.frame);
        let view_proj = Mat4::from_cols_array_2d(&uniform.view_proj);
        let region = self.project(view_proj, (w, h));
        let t1 = Instant::now();
        self.times.deform += (t1 - t0).as_secs_f64();
        let bg = frame.background;
        let bg_bytes = [
            encode_srgb(bg[0]),
            encode_srgb(bg[1]),
            encode_srgb(bg[2]),
            (bg[3].clamp(0.0, 1.0) * 255.0).round() as u8,
        ];
        // The background as the pixels store it.
        let mut out_bg = bg_bytes;
        for c in 0..3 {
            out_bg[self.order[c]] = bg_bytes[c];
        }
        buffer.resize((4 * w * h) as usize, 0);
        for px in buffer.chunks_exact_mut(4) {
            px.copy_from_slice(&out_bg);
        }
        let mut img = RgbaImage::from_raw(w, h, buffer).expect("w × h pixels");
        let Some(region) = region else {
            self.times.visible += t1.elapsed().as_secs_f64();
            return img;
        };
        self.visible_and_shade(&uniform, region, (w, h), &mut img, out_bg, fxaa);
        let t2 = Instant::now();
        if fxaa {
            self.fxaa(region, (w, h), &mut img, bg_bytes);
            self.times.antialias += t2.elapsed().as_secs_f64();
        }
        img
    }

    /// Projects the vertices, sets up the triangles on screen and sorts them into bands;
    /// returns the pixels (x0, y0, x1, y1) the head may change, FXAA's reach included, or None
    /// when it is off screen.
    fn project(&mut self, view_proj: Mat4, (w, h): (u32, u32)) -> Option<[i32; 4]> {
        let (wf, hf) = (w as f32, h as f32);
        self.screen.clear();
        self.screen.extend(self.frame.positions.iter().map(|&p| {
            let c = view_proj * p.extend(1.0);
            (c.w > 1e-3 && c.z >= 0.0 && c.z <= c.w).then(|| {
                let iw = 1.0 / c.w;
                [
                    (c.x * iw + 1.0) * 0.5 * wf,
                    (1.0 - c.y * iw) * 0.5 * hf,
                    c.z * iw,
                    iw,
                ]
            })
        }));
        let screen = &self.screen;
        let target = [0, 0, w as i32, h as i32];
        let (mut lo, mut hi) = ([i32::MAX; 2], [i32::MIN; 2]);
        self.rasters.clear();
        self.kept.clear();
        self.facing.clear();
        // The least level of detail of the skin's texture on screen: the texture's area over the
        // screen's, per triangle. A pixel's level (the longer of its two derivative vectors)
        // is at least that; perspective and rounding may take it a little under, hence the
        // level below.
        let mut least_lod = f32::INFINITY;
        for (k, (t, &uv_area)) in self
            .deform
            .triangles()
            .iter()
            .zip(&self.uv_area)
            .enumerate()
        {
            let Some((r, front)) = setup(t, screen, target) else {
                continue;
            };
            if front && uv_area > 0.0 {
                least_lod = least_lod.min(0.5 * (uv_area / r.area).log2());
            }
            lo = [lo[0].min(r.bbox[0]), lo[1].min(r.bbox[1])];
            hi = [hi[0].max(r.bbox[2]), hi[1].max(r.bbox[3])];
            self.rasters.push(r);
            self.kept.push(k as u32);
            self.facing.push(front);
        }
        self.first_level = (least_lod - 1.0).floor().clamp(0.0, 64.0) as u32;
        if hi[0] <= lo[0] || hi[1] <= lo[1] {
            return None;
        }
        let region = [
            (lo[0] - MARGIN).max(0),
            (lo[1] - MARGIN).max(0),
            (hi[0] + MARGIN).min(w as i32),
            (hi[1] + MARGIN).min(h as i32),
        ];
        // The attributes' planes.
        self.interps.clear();
        for &k in &self.kept {
            let t = self.deform.triangles()[k as usize];
            let top = &self.levels[0];
            let texture = (
                (top.width as f32, top.height as f32),
                (self.levels.len() - 1) as f32,
            );
            self.interps.push(interp(
                &t,
                screen,
                &self.frame.positions,
                &self.frame.normals,
                &self.attrs,
                texture,
            ));
        }
        // Each triangle into the bands its rows reach.
        let bands = ((region[3] - region[1]) as usize).div_ceil(BAND);
        for bins in [&mut self.front_bins, &mut self.back_bins] {
            bins.resize_with(bands.max(bins.len()), Vec::new);
            bins.iter_mut().for_each(Vec::clear);
        }
        for (id, (r, &front)) in self.rasters.iter().zip(&self.facing).enumerate() {
            let first = (r.bbox[1] - region[1]) as usize / BAND;
            let last = (r.bbox[3] - 1 - region[1]) as usize / BAND;
            let bins = if front {
                &mut self.front_bins
            } else {
                &mut self.back_bins
            };
            for bin in &mut bins[first..=last] {
                bin.push(id as u32);
            }
        }
        // The open edges on screen, and the rectangle around them (where the cavity can show).
        self.segments.clear();
        self.opening_box = [i32::MAX, i32::MAX, i32::MIN, i32::MIN];
        for &(a, b) in &self.opening {
            let (Some(p), Some(q)) = (screen[a as usize], screen[b as usize]) else {
                continue;
            };
            self.segments.push([p[0], p[1], q[0], q[1]]);
            let f = &mut self.opening_box;
            *f = [
                f[0].min(p[0].min(q[0]).floor() as i32 - 1),
                f[1].min(p[1].min(q[1]).floor() as i32 - 1),
                f[2].max(p[0].max(q[0]).ceil() as i32 + 1),
                f[3].max(p[1].max(q[1]).ceil() as i32 + 1),
            ];
        }
        let f = &mut self.opening_box;
        *f = [
            f[0].max(region[0]),
            f[1].max(region[1]),
            f[2].min(region[2]),
            f[3].min(region[3]),
        ];
        Some(region)
    }

    /// The visibility passes (while one thread blends the skin texture), then the shading, band
    /// by band on the threads; writes the shaded pixels of `region` into `img` (and their
    /// linear values for FXAA); `bg_bytes` is the background in the pixels' byte order.
    fn visible_and_shade(
        &mut self,
        uniform: &SceneUniform,
        region: [i32; 4],
        size: (u32, u32),
        img: &mut RgbaImage,
        bg_bytes: [u8; 4],
        fxaa: bool,
    ) {
        let [x0, y0, x1, y1] = region;
        let rw = (x1 - x0) as usize;
        let rh = (y1 - y0) as usize;
        let count = rw * rh;
        let t0 = Instant::now();
        let threads = self.threads.min(rh.div_ceil(BAND)).max(1);
        self.depth.resize(count, 1.0);
        self.ids.resize(count, EMPTY);
        self.parity.resize(count, 0);
        self.linear.resize(if fxaa { count } else { 0 }, [0.0; 3]);
        let pass = Passes {
            rasters: &self.rasters,
            front: &self.front_bins,
            back: &self.back_bins,
            segments: &self.segments,
            opening_box: self.opening_box,
            x: (x0, x1),
        };
        {
            let bands = self.depth[..count]
                .chunks_mut(BAND * rw)
                .zip(self.ids[..count].chunks_mut(BAND * rw))
                .zip(self.parity[..count].chunks_mut(BAND * rw))
                .enumerate();
            let work = Mutex::new(bands);
            let visible = || {
                while let Some((k, ((depth, ids), parity))) =
                    work.lock().ok().and_then(|mut it| it.next())
                {
                    pass.visibility(k, y0 + (k * BAND) as i32, depth, ids, parity);
                }
            };
            // Only the mip levels this frame's skin can sample.
            let [wu, wa, wi, _] = uniform.tex_weights;
            let (blend, levels, first_level) =
                (&mut self.blend, &mut self.levels, self.first_level);
            let mut blend_job = move || {
                blend.update_texels([wu, wa, wi], first_level, |level, at, rgb| {
                    levels[level as usize].texels[at] = decoded(rgb);
                });
            };
            if threads > 1 {
                std::thread::scope(|s| {
                    s.spawn(|| {
                        blend_job();
                        visible();
                    });
                    for _ in 2..threads {
                        s.spawn(visible);
                    }
                    visible();
                });
            } else {
                blend_job();
                visible();
            }
        }
        let t1 = Instant::now();
        self.times.visible += (t1 - t0).as_secs_f64();
        let v = |a: [f32; 4]| Vec3::new(a[0], a[1], a[2]);
        let ctx = Shading {
            interps: &self.interps,
            levels: &self.levels,
            eye: v(uniform.eye),
            key: v(uniform.key_dir),
            fill: v(uniform.fill_dir),
            rim: v(uniform.rim_dir),
            order: self.order,
        };
        let row_bytes = 4 * size.0 as usize;
        let out = &mut img.as_mut()[y0 as usize * row_bytes..y1 as usize * row_bytes];
        let ids = &self.ids[..count];
        let mut linear = self.linear.chunks_mut(BAND * rw);
        let bands = out
            .chunks_mut(BAND * row_bytes)
            .enumerate()
            .map(|(k, out)| (k, out, linear.next()));
        let work = Mutex::new(bands);
        let job = || {
            while let Some((k, out, lin)) = work.lock().ok().and_then(|mut it| it.next()) {
                let first = k * BAND * rw;
                let rows = out.len() / row_bytes;
                let ids = &ids[first..first + rows * rw];
                ctx.band(ids, (x0, y0 + (k * BAND) as i32, rw), out, lin, bg_bytes);
            }
        };
        run_on_threads(threads, &job);
        self.times.shade += t1.elapsed().as_secs_f64();
    }

    /// FXAA over `region` of `img`, from the linear values the shading kept.
    fn fxaa(&mut self, region: [i32; 4], (w, h): (u32, u32), img: &mut RgbaImage, bg: [u8; 4]) {
        let [x0, y0, x1, y1] = region;
        let rw = (x1 - x0) as usize;
        let rh = (y1 - y0) as usize;
        let image = Linear {
            pixels: &self.linear,
            region,
            size: (w as i32, h as i32),
            background: [0, 1, 2].map(|c| DECODE[bg[c] as usize]),
        };
        let row_bytes = 4 * w as usize;
        let order = self.order;
        let out = &mut img.as_mut()[y0 as usize * row_bytes..y1 as usize * row_bytes];
        let bands = Mutex::new(out.chunks_mut(BAND * row_bytes).enumerate());
        let job = || {
            // The luma at the pixel corners of the band's rows (one row more than the band).
            let mut corners = vec![0.0f32; (rw + 1) * (BAND + 1)];
            while let Some((k, rows)) = bands.lock().ok().and_then(|mut it| it.next()) {
                let first = y0 + (k * BAND) as i32;
                let n = rows.len() / row_bytes;
                for (j, row) in corners.chunks_mut(rw + 1).take(n + 1).enumerate() {
                    image.corner_row(first + j as i32, row);
                }
                for (r, row) in rows.chunks_mut(row_bytes).enumerate() {
                    let y = first + r as i32;
                    for i in 0..rw {
                        let x = x0 + i as i32;
                        let c = |dj: usize, di: usize| corners[(r + dj) * (rw + 1) + i + di];
                        let m = image.pixels[(y - y0) as usize * rw + i];
                        let lumas = [c(0, 0), c(0, 1), c(1, 0), c(1, 1)];
                        let Some(rgb) =
                            fxaa_pixel(m, lumas, (x, y), &|px, py| image.sample(px, py))
                        else {
                            continue;
                        };
                        let at = 4 * x as usize;
                        for c in 0..3 {
                            row[at + order[c]] = encode_srgb(rgb[c]);
                        }
                        row[at + 3] = 255;
                    }
                }
            }
        };
        run_on_threads(self.threads.min(rh.div_ceil(BAND)).max(1), &job);
    }
}

/// Runs `job` on `threads` threads (the calling one among them) until it returns on each.
fn run_on_threads(threads: usize, job: &(impl Fn() + Sync)) {
    std::thread::scope(|s| {
        for _ in 1..threads {
            s.spawn(job);
        }
        job();
    });
}

/// Sets up triangle `t` for pixels inside `clip` (x0, y0, x1, y1); None when it covers no
/// pixel centre there or has a corner behind the eye. Also says whether it faces the camera
/// (counter-clockwise in normalised device coordinates, y up).
fn setup(t: &[u32; 3], screen: &[Option<[f32; 4]>], clip: [i32; 4]) -> Option<(Raster, bool)> {
    let [Some(a), Some(b), Some(c)] = t.map(|i| screen[i as usize]) else {
        return None;
    };
    let fixed = |p: [f32; 4]| {
        [
            (p[0] * SUBPIXEL as f32).round() as i64,
            (p[1] * SUBPIXEL as f32).round() as i64,
        ]
    };
    let mut q = [fixed(a), fixed(b), fixed(c)];
    // Twice the signed area with y down; counter-clockwise with y up is negative here.
    let area =
        (q[1][0] - q[0][0]) * (q[2][1] - q[0][1]) - (q[1][1] - q[0][1]) * (q[2][0] - q[0][0]);
    if area == 0 {
        return None;
    }
    let front = area < 0;
    if front {
        q.swap(1, 2);
    }
    let lo = [
        q[0][0].min(q[1][0]).min(q[2][0]),
        q[0][1].min(q[1][1]).min(q[2][1]),
    ];
    let hi = [
        q[0][0].max(q[1][0]).max(q[2][0]),
        q[0][1].max(q[1][1]).max(q[2][1]),
    ];
    // Pixels whose centres (x + 1/2) can lie inside.
    let first = |v: i64| (v - SUBPIXEL / 2).div_euclid(SUBPIXEL) as i32 + 1;
    let last = |v: i64| (v - SUBPIXEL / 2).div_euclid(SUBPIXEL) as i32 + 1;
    let bbox = [
        (first(lo[0] - 1)).max(clip[0]),
        (first(lo[1] - 1)).max(clip[1]),
        (last(hi[0])).min(clip[2]),
        (last(hi[1])).min(clip[3]),
    ];
    if bbox[0] >= bbox[2] || bbox[1] >= bbox[3] {
        return None;
    }
    let mut out = Raster {
        bbox,
        ..Default::default()
    };
    for i in 0..3 {
        let (p, r) = (q[(i + 1) % 3], q[(i + 2) % 3]);
        let (dx, dy) = (r[0] - p[0], r[1] - p[1]);
        // edge(p, r, X) = dx·(Y − p.y) − dy·(X − p.x), positive inside.
        out.a[i] = -dy;
        out.b[i] = dx;
        // Left edges (the inside to their right) and top edges (the inside below) own the
        // centres on them.
        let top_left = -dy > 0 || (dy == 0 && dx > 0);
        out.c[i] = dy * p[0] - dx * p[1] - if top_left { 0 } else { 1 };
    }
    // The depth plane, from the unsnapped corners.
    let area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    let zx = ((b[2] - a[2]) * (c[1] - a[1]) - (c[2] - a[2]) * (b[1] - a[1])) / area2;
    let zy = ((c[2] - a[2]) * (b[0] - a[0]) - (b[2] - a[2]) * (c[0] - a[0])) / area2;
    out.z = [zx, zy, a[2] - zx * a[0] - zy * a[1]];
    out.area = area2.abs();
    Some((out, front))
}

/// The planes of triangle `t`'s attributes (see [`Interp`]).
fn interp(
    t: &[u32; 3],
    screen: &[Option<[f32; 4]>],
    positions: &[Vec3],
    normals: &[Vec3],
    attrs: &[Attr],
    (texture, last_level): ((f32, f32), f32),
) -> Interp {
    let s = t.map(|i| screen[i as usize].unwrap_or_default());
    let (a, b, c) = (s[0], s[1], s[2]);
    let area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    // Barycentric gradients: corner i's weight is ga[i]·(x − ax) + gb[i]·(y − ay) + [i == 0].
    let ga = [
        (b[1] - c[1]) / area2,
        (c[1] - a[1]) / area2,
        (a[1] - b[1]) / area2,
    ];
    let gb = [
        (c[0] - b[0]) / area2,
        (a[0] - c[0]) / area2,
        (b[0] - a[0]) / area2,
    ];
    let corner = |i: usize| -> [f32; PLANES] {
        let v = t[i] as usize;
        let (p, n, at) = (positions[v], normals[v], &attrs[v]);
        let iw = s[i][3];
        [
            1.0, p.x, p.y, p.z, n.x, n.y, n.z, at.uv[0], at.uv[1], at.cavity,
        ]
        .map(|x| x * iw)
    };
    let q = [corner(0), corner(1), corner(2)];
    let attr = &attrs[t[0] as usize];
    let planes: [[f32; 3]; PLANES] = std::array::from_fn(|k| {
        [
            ga[0] * q[0][k] + ga[1] * q[1][k] + ga[2] * q[2][k],
            gb[0] * q[0][k] + gb[1] * q[1][k] + gb[2] * q[2][k],
            q[0][k],
        ]
    });
    // The texture's derivatives at the centroid: uv = U / W with U and W affine on screen, so
    // du/dx = (U_x − u·W_x) / W; the level of detail goes by the longer of the two.
    let (dx, dy) = (
        (b[0] + c[0]) / 3.0 - 2.0 * a[0] / 3.0,
        (b[1] + c[1]) / 3.0 - 2.0 * a[1] / 3.0,
    );
    let at = |k: usize| planes[k][0] * dx + planes[k][1] * dy + planes[k][2];
    let inv = 1.0 / at(0);
    let uv = [at(7) * inv, at(8) * inv];
    let d = |axis: usize, c: usize| (planes[7 + c][axis] - uv[c] * planes[0][axis]) * inv;
    let (tw, th) = texture;
    let rx = (d(0, 0) * tw).powi(2) + (d(0, 1) * th).powi(2);
    let ry = (d(1, 0) * tw).powi(2) + (d(1, 1) * th).powi(2);
    let lod = (0.5 * rx.max(ry).max(1e-20).log2()).clamp(0.0, last_level);
    Interp {
        origin: [a[0], a[1]],
        planes,
        color: attr.color,
        kind: attr.kind,
        lod: if lod.is_finite() { lod } else { 0.0 },
    }
}

/// Calls `f` with the offset (in the band's buffers, `rw` pixels a row, first row `y0`) and the
/// depth of each pixel centre of rows `y0..y1` that triangle `r` covers.
#[inline(always)]
fn cover(r: &Raster, (x0, y0, y1, rw): (i32, i32, i32, usize), mut f: impl FnMut(usize, f32)) {
    let ys = r.bbox[1].max(y0);
    let ye = r.bbox[3].min(y1);
    let (xs, xe) = (r.bbox[0], r.bbox[2]);
    let centre = |v: i32| v as i64 * SUBPIXEL + SUBPIXEL / 2;
    let step = r.a.map(|a| a * SUBPIXEL);
    for y in ys..ye {
        let (px, py) = (centre(xs), centre(y));
        let mut e: [i64; 3] = std::array::from_fn(|i| r.a[i] * px + r.b[i] * py + r.c[i]);
        let mut z = r.z[0] * (xs as f32 + 0.5) + r.z[1] * (y as f32 + 0.5) + r.z[2];
        let row = (y - y0) as usize * rw;
        for x in xs..xe {
            if (e[0] | e[1] | e[2]) >= 0 {
                f(row + (x - x0) as usize, z);
            }
            for i in 0..3 {
                e[i] += step[i];
            }
            z += r.z[0];
        }
    }
}

/// What the visibility passes of every band read.
struct Passes<'a> {
    rasters: &'a [Raster],
    front: &'a [Vec<u32>],
    back: &'a [Vec<u32>],
    segments: &'a [[f32; 4]],
    opening_box: [i32; 4],
    /// The head's columns.
    x: (i32, i32),
}

impl Passes<'_> {
    /// The visibility of band `k` (rows from `y0`): the nearest front face at each pixel, then,
    /// inside the mouth's opening (the fan's parity), the back faces nearer than it, marked
    /// [`BACK`].
    fn visibility(&self, k: usize, y0: i32, depth: &mut [f32], ids: &mut [u32], parity: &mut [u8]) {
        let (x0, x1) = self.x;
        let rw = (x1 - x0) as usize;
        let y1 = y0 + (depth.len() / rw) as i32;
        let area = (x0, y0, y1, rw);
        depth.fill(1.0);
        ids.fill(EMPTY);
        for &id in &self.front[k] {
            cover(&self.rasters[id as usize], area, |at, z| {
                if z < depth[at] {
                    depth[at] = z;
                    ids[at] = id;
                }
            });
        }
        let [fx0, fy0, fx1, fy1] = self.opening_box;
        if self.segments.is_empty() || fy0 >= y1 || fy1 <= y0 || fx0 >= fx1 {
            return;
        }
        // The even-odd fill of the open edges: each edge flips the pixels to the right of where
        // it crosses a row's pixel centres (rows from its upper end, inclusive, to its lower
        // one, exclusive, so that a loop's corners count once), then a running parity along
        // each row.
        parity.fill(0);
        for &[ax, ay, bx, by] in self.segments {
            let (top, bottom) = (ay.min(by), ay.max(by));
            let first = ((top - 0.5).ceil() as i32).max(y0);
            let end = (((bottom - 0.5).ceil()) as i32).min(y1);
            for y in first..end {
                let py = y as f32 + 0.5;
                let x = ax + (py - ay) * (bx - ax) / (by - ay);
                // The first pixel whose centre lies right of the crossing.
                let col = (floor(x - 0.5) + 1).max(fx0);
                if col < fx1 {
                    parity[(y - y0) as usize * rw + (col - x0) as usize] ^= 1;
                }
            }
        }
        for y in fy0.max(y0)..fy1.min(y1) {
            let row = (y - y0) as usize * rw;
            let mut inside = 0;
            for p in &mut parity[row + (fx0 - x0) as usize..row + (fx1 - x0) as usize] {
                inside ^= *p;
                *p = inside;
            }
        }
        for &id in &self.back[k] {
            let r = &self.rasters[id as usize];
            if r.bbox[0] >= fx1 || r.bbox[2] <= fx0 || r.bbox[1] >= fy1 || r.bbox[3] <= fy0 {
                continue;
            }
            cover(r, area, |at, z| {
                if parity[at] == 1 && z < depth[at] {
                    depth[at] = z;
                    ids[at] = id | BACK;
                }
            });
        }
    }
}

/// What the shading of a pixel reads: the frame's triangles and lights, and the texture.
struct Shading<'a> {
    interps: &'a [Interp],
    levels: &'a [Level],
    eye: Vec3,
    key: Vec3,
    fill: Vec3,
    rim: Vec3,
    /// Where red, green and blue go in a pixel's bytes.
    order: [usize; 3],
}

impl Shading<'_> {
    /// Shades one band: `ids` its pixels' triangles (`rw` a row, from pixel (x0, y0)), `out`
    /// its rows of the image; keeps the linear values in `linear` for FXAA when asked.
    fn band(
        &self,
        ids: &[u32],
        (x0, y0, rw): (i32, i32, usize),
        out: &mut [u8],
        mut linear: Option<&mut [[f32; 3]]>,
        bg: [u8; 4],
    ) {
        let rows = ids.len() / rw;
        let row_bytes = out.len() / rows;
        let order = self.order;
        let mut batch = Batch::default();
        // Writes a pixel's colour (row r, column i of the band) to the image and the linear
        // copy.
        let mut put = |(r, i): (usize, usize), rgb: Option<[f32; 3]>| {
            let o = r * row_bytes + 4 * (x0 as usize + i);
            let px = &mut out[o..o + 4];
            match rgb {
                Some(c) => {
                    for k in 0..3 {
                        px[order[k]] = encode_srgb(c[k]);
                    }
                    px[3] = 255;
                }
                None => px.copy_from_slice(&bg),
            }
            if let Some(lin) = linear.as_deref_mut() {
                lin[r * rw + i] = order.map(|c| DECODE[px[c] as usize]);
            }
        };
        for (r, row) in ids.chunks_exact(rw).enumerate() {
            let y = y0 + r as i32;
            for (i, &id) in row.iter().enumerate() {
                if id == EMPTY {
                    put((r, i), None);
                    continue;
                }
                let t = &self.interps[(id & !BACK) as usize];
                if let Some(rgb) = self.prepare(t, id & BACK != 0, x0 + i as i32, y, &mut batch) {
                    put((r, i), Some(rgb));
                    continue;
                }
                batch.at[batch.len] = (r, i);
                batch.len += 1;
                if batch.len == LANES {
                    let lit = self.light(&batch);
                    for (l, rgb) in lit.into_iter().enumerate() {
                        put(batch.at[l], Some(rgb));
                    }
                    batch.len = 0;
                }
            }
        }
        if batch.len > 0 {
            let lit = self.light(&batch);
            for (l, rgb) in lit.into_iter().enumerate().take(batch.len) {
                put(batch.at[l], Some(rgb));
            }
        }
    }

    /// Interpolates triangle `t`'s attributes at pixel (x, y) and sets the material's inputs
    /// of the lighting into the batch's next lane; returns the colour itself instead where
    /// there is nothing to light (the cavity, for a back face).
    #[inline(always)]
    fn prepare(
        &self,
        t: &Interp,
        back: bool,
        x: i32,
        y: i32,
        batch: &mut Batch,
    ) -> Option<[f32; 3]> {
        let dx = x as f32 + 0.5 - t.origin[0];
        let dy = y as f32 + 0.5 - t.origin[1];
        let at = |k: usize| t.planes[k][0] * dx + t.planes[k][1] * dy + t.planes[k][2];
        let inv = 1.0 / at(0);
        let world = Vec3::new(at(1), at(2), at(3)) * inv;
        if back {
            return Some(cavity_color(world));
        }
        let n = Vec3::new(at(4), at(5), at(6)) * inv;
        let mut albedo = Vec3::from(t.color);
        let mut shininess = 20.0;
        let mut spec = 0.05;
        let mut wrap = 0.2;
        let mut scale = 1.0;
        let cavity = at(9) * inv;
        let kind = t.kind;
        if kind == SKIN {
            let texture = self.sample([at(7) * inv, at(8) * inv], t.lod);
            // The inside of the mouth is wet mucosa: redder than the skin texture there.
            albedo = texture.lerp(Vec3::new(0.35, 0.08, 0.08), cavity);
            spec = 0.07 * (1.0 - cavity);
            wrap = 0.35;
            scale = 1.0 + (0.04 - 1.0) * cavity;
        } else if kind == TEETH || kind == TONGUE {
            shininess = 40.0;
            spec = if kind == TEETH { 0.3 } else { 0.1 };
            // Even the incisors sit in the lips' shade.
            scale = 0.8 * (1.0 + (0.1 - 1.0) * cavity);
        } else if kind == EYES {
            // Sclera, with an iris (within 20° of straight ahead, its last degree the dark limbal
            // ring) and a pupil (within 7.7°) where the eyeball's normal faces forward: the drawn
            // eyeballs (render::eyes) are fine spheres whose normals face forward in the middle of
            // the lids.
            let forward = n.normalize_or_zero().z;
            if forward > 0.991 {
                albedo = Vec3::new(0.03, 0.02, 0.02);
            } else if forward > 0.951 {
                // Lighter by the pupil, darker outwards.
                let t = (0.991 - forward) / 0.04;
                albedo = Vec3::new(0.30, 0.20, 0.11).lerp(Vec3::new(0.19, 0.12, 0.07), t);
            } else if forward > 0.94 {
                // The limbal ring, the iris's dark rim.
                albedo = Vec3::new(0.09, 0.06, 0.04);
            }
            shininess = 80.0;
            spec = 0.5;
            wrap = 0.0;
        }
        let l = batch.len;
        for c in 0..3 {
            batch.world[c][l] = world[c];
            batch.normal[c][l] = n[c];
            batch.albedo[c][l] = albedo[c];
        }
        batch.shininess[l] = shininess;
        batch.spec[l] = spec;
        batch.wrap[l] = wrap;
        batch.scale[l] = scale;
        None
    }

    /// The lighting of a batch's lanes, as the GPU's shader: Lambert with a little wrap (skin
    /// scatters light past the terminator), a soft Blinn lobe, and a rim light; then the
    /// material's scale. Lane by lane the same arithmetic, written so that the compiler runs
    /// the lanes side by side in vector registers.
    #[inline(never)]
    fn light(&self, b: &Batch) -> [[f32; 3]; LANES] {
        let v = |x: &[f32; LANES]| f32x8::from_array(*x);
        let c = f32x8::splat;
        let zero = c(0.0);
        // `x` scaled to unit length (zero stays zero).
        let unit = |x: f32x8, y: f32x8, z: f32x8| {
            let len2 = x * x + y * y + z * z;
            let inv = len2.simd_gt(zero).select(c(1.0) / len2.sqrt(), zero);
            (x * inv, y * inv, z * inv)
        };
        let dot = |(x, y, z): (f32x8, f32x8, f32x8), d: Vec3| x * c(d.x) + y * c(d.y) + z * c(d.z);
        let (k, e) = (self.key, self.eye);
        let n = unit(v(&b.normal[0]), v(&b.normal[1]), v(&b.normal[2]));
        let view = unit(
            c(e.x) - v(&b.world[0]),
            c(e.y) - v(&b.world[1]),
            c(e.z) - v(&b.world[2]),
        );
        let wrap = v(&b.wrap);
        let key = dot(n, k);
        let diffuse_key = ((key + wrap) / (c(1.0) + wrap)).max(zero);
        let diffuse_fill = ((dot(n, self.fill) + wrap) / (c(1.0) + wrap)).max(zero);
        let h = unit(c(k.x) + view.0, c(k.y) + view.1, c(k.z) + view.2);
        let nh = (n.0 * h.0 + n.1 * h.1 + n.2 * h.2).max(zero);
        // nh to the 20th, 40th or 80th, by squaring.
        let p5 = nh * nh * nh * nh * nh;
        let p20 = (p5 * p5) * (p5 * p5);
        let p40 = p20 * p20;
        let shininess = v(&b.shininess);
        let power = shininess
            .simd_lt(c(30.0))
            .select(p20, shininess.simd_lt(c(60.0)).select(p40, p40 * p40));
        let specular = key.simd_ge(zero).select(v(&b.spec) * power, zero);
        let facing = c(1.0) - (n.0 * view.0 + n.1 * view.1 + n.2 * view.2).max(zero);
        let rim = facing * facing * facing * dot(n, self.rim).max(zero);
        let scale = v(&b.scale);
        let light = [
            c(0.95) * diffuse_key + c(0.75 * 0.35) * diffuse_fill + c(0.16),
            c(0.97 * 0.95) * diffuse_key + c(0.82 * 0.35) * diffuse_fill + c(0.16),
            c(0.93 * 0.95) * diffuse_key + c(0.35) * diffuse_fill + c(0.18),
        ];
        let rim_colour = [0.9 * 0.35, 0.9 * 0.35, 0.35];
        let rgb: [[f32; LANES]; 3] = std::array::from_fn(|ch| {
            ((v(&b.albedo[ch]) * light[ch] + specular + c(rim_colour[ch]) * rim) * scale).to_array()
        });
        std::array::from_fn(|l| [rgb[0][l], rgb[1][l], rgb[2][l]])
    }

    /// The skin texture at `uv`, trilinear at level of detail `lod`; u repeats, v is clamped.
    #[inline(always)]
    fn sample(&self, uv: [f32; 2], lod: f32) -> Vec3 {
        let l0 = lod as usize;
        let f = lod - l0 as f32;
        let a = self.bilinear(l0, uv);
        if f > 0.0 {
            a.lerp(self.bilinear(l0 + 1, uv), f)
        } else {
            a
        }
    }

    #[inline(always)]
    fn bilinear(&self, level: usize, uv: [f32; 2]) -> Vec3 {
        let l = &self.levels[level];
        let (w, h) = (l.width as i32, l.height as i32);
        let tx = uv[0] * w as f32 - 0.5;
        let ty = uv[1] * h as f32 - 0.5;
        let (ix, iy) = (floor(tx), floor(ty));
        let (ax, ay) = (tx - ix as f32, ty - iy as f32);
        let x0 = if (0..w).contains(&ix) {
            ix
        } else {
            ix.rem_euclid(w)
        };
        let x1 = if x0 + 1 == w { 0 } else { x0 + 1 };
        let y0 = iy.clamp(0, h - 1) as usize;
        let y1 = (iy + 1).clamp(0, h - 1) as usize;
        let texel = |x: i32, y: usize| l.texels[y * l.width + x as usize];
        let top = texel(x0, y0).lerp(texel(x1, y0), ax);
        let bottom = texel(x0, y1).lerp(texel(x1, y1), ax);
        top.lerp(bottom, ay).truncate()
    }
}

/// Pixels lit together.
const LANES: usize = 8;

/// The inputs of the lighting for up to [`LANES`] pixels, lane by lane, and where the pixels
/// are in their band.
#[derive(Default)]
struct Batch {
    len: usize,
    /// Row and column in the band.
    at: [(usize, usize); LANES],
    world: [[f32; LANES]; 3],
    /// Interpolated, not yet normalised.
    normal: [[f32; LANES]; 3],
    albedo: [[f32; LANES]; 3],
    shininess: [f32; LANES],
    spec: [f32; LANES],
    wrap: [f32; LANES],
    scale: [f32; LANES],
}

/// ⌊x⌋ for |x| < 2³¹.
#[inline(always)]
fn floor(x: f32) -> i32 {
    let i = x as i32;
    i - (x < i as f32) as i32
}

/// The face pass's image in linear light over the head's rectangle; the background elsewhere.
struct Linear<'a> {
    pixels: &'a [[f32; 3]],
    region: [i32; 4],
    size: (i32, i32),
    background: [f32; 3],
}

impl Linear<'_> {
    /// Pixel (x, y), clamped to the image's edges.
    #[inline(always)]
    fn at(&self, x: i32, y: i32) -> [f32; 3] {
        let [x0, y0, x1, y1] = self.region;
        let (x, y) = (x.clamp(0, self.size.0 - 1), y.clamp(0, self.size.1 - 1));
        if x >= x0 && x < x1 && y >= y0 && y < y1 {
            self.pixels[(y - y0) as usize * (x1 - x0) as usize + (x - x0) as usize]
        } else {
            self.background
        }
    }

    /// The luma at the corners (x0 + i, y) of the region's columns, i in 0..=width: of the
    /// average of the four pixels that meet there, a bilinear sample at the corner.
    fn corner_row(&self, y: i32, out: &mut [f32]) {
        let [x0, y0, x1, y1] = self.region;
        let rw = (x1 - x0) as usize;
        let quad = |a: [f32; 3], b: [f32; 3], c: [f32; 3], d: [f32; 3]| {
            luma(std::array::from_fn(|k| 0.25 * (a[k] + b[k] + c[k] + d[k])))
        };
        if y > y0 && y < y1 && rw > 1 {
            // Both rows inside the region: the inner corners read them directly.
            let above = &self.pixels[(y - 1 - y0) as usize * rw..][..rw];
            let below = &self.pixels[(y - y0) as usize * rw..][..rw];
            for (i, l) in out[1..rw].iter_mut().enumerate() {
                *l = quad(above[i], above[i + 1], below[i], below[i + 1]);
            }
            for i in [0, rw] {
                let x = x0 + i as i32;
                out[i] = quad(
                    self.at(x - 1, y - 1),
                    self.at(x, y - 1),
                    self.at(x - 1, y),
                    self.at(x, y),
                );
            }
            return;
        }
        for (i, l) in out.iter_mut().enumerate() {
            let x = x0 + i as i32;
            *l = quad(
                self.at(x - 1, y - 1),
                self.at(x, y - 1),
                self.at(x - 1, y),
                self.at(x, y),
            );
        }
    }

    /// Bilinear, clamped to the edges, at a position in pixels.
    fn sample(&self, px: f32, py: f32) -> [f32; 3] {
        let (tx, ty) = (px - 0.5, py - 0.5);
        let (ix, iy) = (floor(tx), floor(ty));
        let (ax, ay) = (tx - ix as f32, ty - iy as f32);
        let (p00, p10, p01, p11) = (
            self.at(ix, iy),
            self.at(ix + 1, iy),
            self.at(ix, iy + 1),
            self.at(ix + 1, iy + 1),
        );
        std::array::from_fn(|k| {
            let top = p00[k] + ax * (p10[k] - p00[k]);
            let bottom = p01[k] + ax * (p11[k] - p01[k]);
            top + ay * (bottom - top)
        })
    }
}

/// The inside of the head seen through the open mouth: deeper is darker.
fn cavity_color(world: Vec3) -> [f32; 3] {
    let depth = (-world.z / 60.0).clamp(0.0, 1.0);
    let near = Vec3::new(0.09, 0.025, 0.03);
    let far = Vec3::new(0.02, 0.005, 0.008);
    near.lerp(far, depth).into()
}

/// Perceptual luma of a linear colour (the square root stands in for the sRGB curve).
#[inline(always)]
fn luma(c: [f32; 3]) -> f32 {
    (c[0] * 0.299 + c[1] * 0.587 + c[2] * 0.114).sqrt()
}

/// FXAA for one pixel: its colour `m`, the lumas at its four corners (nw, ne, sw, se), and a
/// bilinear `sample` of the image at a position in pixels. None where the pixel is left alone.
#[inline(always)]
fn fxaa_pixel(
    m: [f32; 3],
    [nw, ne, sw, se]: [f32; 4],
    (x, y): (i32, i32),
    sample: &impl Fn(f32, f32) -> [f32; 3],
) -> Option<[f32; 3]> {
    const SPAN_MAX: f32 = 8.0;
    const REDUCE_MUL: f32 = 1.0 / 8.0;
    const REDUCE_MIN: f32 = 1.0 / 128.0;
    // Contrast (in luma) below which a pixel is left alone.
    const EDGE_MIN: f32 = 1.0 / 24.0;
    let lm = luma(m);
    let lo = lm.min(nw.min(ne).min(sw.min(se)));
    let hi = lm.max(nw.max(ne).max(sw.max(se)));
    if hi - lo < EDGE_MIN.max(hi * 0.125) {
        return None;
    }
    let dir = [-((nw + ne) - (sw + se)), (nw + sw) - (ne + se)];
    let reduce = ((nw + ne + sw + se) * 0.25 * REDUCE_MUL).max(REDUCE_MIN);
    let scale = 1.0 / (dir[0].abs().min(dir[1].abs()) + reduce);
    let dir = dir.map(|d| (d * scale).clamp(-SPAN_MAX, SPAN_MAX));
    let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
    let at = |t: f32| sample(cx + dir[0] * t, cy + dir[1] * t);
    let (s1, s2) = (at(1.0 / 3.0 - 0.5), at(2.0 / 3.0 - 0.5));
    let a: [f32; 3] = std::array::from_fn(|k| 0.5 * (s1[k] + s2[k]));
    let (s3, s4) = (at(-0.5), at(0.5));
    let b: [f32; 3] = std::array::from_fn(|k| 0.5 * a[k] + 0.25 * (s3[k] + s4[k]));
    let lb = luma(b);
    Some(if lb < lo || lb > hi { a } else { b })
}

/// Halves an sRGB image, averaging each 2×2 block in linear light (alpha as stored).
fn downsample(big: &RgbaImage) -> RgbaImage {
    let (w, h) = (big.width() / 2, big.height() / 2);
    RgbaImage::from_fn(w, h, |x, y| {
        let mut acc = [0.0f32; 4];
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let p = big.get_pixel(2 * x + dx, 2 * y + dy).0;
            for c in 0..3 {
                acc[c] += DECODE[p[c] as usize];
            }
            acc[3] += p[3] as f32;
        }
        image::Rgba([
            encode_srgb(acc[0] * 0.25),
            encode_srgb(acc[1] * 0.25),
            encode_srgb(acc[2] * 0.25),
            (acc[3] * 0.25).round() as u8,
        ])
    })
}
