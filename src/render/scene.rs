//! The face pass: one [`HeadRenderer`] per clone owns the GPU copy of the clone (deformation
//! buffers, static vertex attributes, textures) and draws a frame into any texture view with
//! depth test, antialiased by FXAA (default) or 4× MSAA ([`Antialias`]).

use glam::{Mat4, Vec3};
use wgpu::util::DeviceExt;

use super::blend::TextureBlend;
use super::camera::Camera;
use super::deform::{DeformData, GpuDeform, GpuVertex};
use super::layout;
use super::units::FaceUnits;
use crate::channels::Pose;
use crate::model::clone::{texture_weights, SpeakerClone, SKIN};
use crate::model::Part;
use crate::params::Params;

/// How the face pass smooths its edges (`--antialias`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Antialias {
    /// One sample per pixel, then FXAA, a post-process pass that blends across edges (the
    /// default; on lavapipe about 1.3× the frame time of `off` and 0.7× that of `msaa4`).
    #[default]
    Fxaa,
    /// Four samples per pixel: the smoothest edges, the reference look.
    #[value(name = "msaa4")]
    Msaa4,
    /// One sample per pixel, no smoothing: the fastest, with stair-stepped edges.
    Off,
}

impl Antialias {
    /// The name on the command line and in manifests.
    pub fn name(self) -> &'static str {
        match self {
            Antialias::Fxaa => "fxaa",
            Antialias::Msaa4 => "msaa4",
            Antialias::Off => "off",
        }
    }

    /// Samples per pixel of the face pass.
    pub fn samples(self) -> u32 {
        match self {
            Antialias::Fxaa | Antialias::Off => 1,
            Antialias::Msaa4 => 4,
        }
    }
}
/// Depth, and the stencil that marks the mouth's opening on screen for the cavity pass.
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth24PlusStencil8;

/// What changes from frame to frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameParams {
    pub params: Params,
    /// Blinks, gaze and head rotation ([`Pose::REST`]: none); drawn when the renderer has the
    /// clone's Face Units (blinks, gaze) and always for the head.
    pub pose: Pose,
    pub camera: Camera,
    /// Background colour, linear RGBA.
    pub background: [f32; 4],
}

/// Per-vertex attributes that never change: texture coordinates, base colour, material kind.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct StaticVertex {
    uv: [f32; 2],
    color: [u8; 4],
    kind: u32,
    /// 0 in open air, 1 deep inside the mouth (see `cavity.rs`).
    cavity: f32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct SceneUniform {
    pub view_proj: [[f32; 4]; 4],
    pub eye: [f32; 4],
    pub key_dir: [f32; 4],
    pub fill_dir: [f32; 4],
    pub rim_dir: [f32; 4],
    pub tex_weights: [f32; 4],
}

/// Material kinds: how the face pass and the CPU renderer shade a part. The face shader's
/// constants of the same names are written from these ([`with_material_kinds`]).
pub(super) mod kind {
    /// The textured skin.
    pub const SKIN: u32 = 0;
    pub const TEETH: u32 = 1;
    pub const TONGUE: u32 = 2;
    pub const EYES: u32 = 3;
    /// Any other part: its base colour, lit.
    pub const OTHER: u32 = 4;
}

/// The material kind of a part.
pub(super) fn material_kind(part: &Part) -> u32 {
    match part.name.as_str() {
        SKIN if !part.uvs.is_empty() => kind::SKIN,
        "upper_teeth" | "lower_teeth" | "teeth" => kind::TEETH,
        "tongue" => kind::TONGUE,
        "eyes" => kind::EYES,
        _ => kind::OTHER,
    }
}

/// `source` (WGSL) with the material kinds declared as its module-scope constants, which WGSL
/// lets the rest of the module use wherever they are declared.
fn with_material_kinds(source: &str) -> String {
    format!(
        "const SKIN: u32 = {}u;\nconst TEETH: u32 = {}u;\nconst TONGUE: u32 = {}u;\nconst EYES: u32 = {}u;\n{source}",
        kind::SKIN,
        kind::TEETH,
        kind::TONGUE,
        kind::EYES
    )
}

/// The triangles, in texture coordinates, of the parts that sample the skin texture.
pub fn textured_triangles(clone: &SpeakerClone) -> Vec<[[f32; 2]; 3]> {
    clone
        .mesh
        .parts
        .iter()
        .filter(|part| material_kind(part) == kind::SKIN)
        .flat_map(|part| {
            part.indices
                .chunks_exact(3)
                .map(|t| [0, 1, 2].map(|k| part.uvs[t[k] as usize]))
        })
        .collect()
}

/// The targets the pass renders into, recreated when the output size changes.
struct Attachments {
    size: (u32, u32),
    /// The face pass's colour: 4 samples to resolve (MSAA), or 1 for the FXAA pass to read;
    /// None when the face pass draws straight into the target.
    color: Option<wgpu::TextureView>,
    depth: wgpu::TextureView,
    /// The FXAA pass's input (the colour above); None with MSAA.
    fxaa: Option<wgpu::BindGroup>,
}

/// The six-parameter model on the CPU, positions only, to find where a frame's head lies on
/// screen (the FXAA pass runs there only).
struct Outline {
    neutral: Vec<Vec3>,
    /// `targets[k * n + v]`.
    targets: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    /// The vertices on the mesh's open edges (edges of one triangle only, corners welded by
    /// position): the rim of the mouth, and of open shells such as the teeth. The inside of the
    /// head shows only through them.
    rim: Vec<u32>,
    /// Scratch space kept across frames: the vertices on screen, each band's columns, and the
    /// bands' rectangles.
    screen: Vec<glam::Vec2>,
    span: Vec<(f32, f32)>,
    bands: Vec<[u32; 4]>,
}

/// Rows per band of the FXAA pass's coverage.
const BAND: u32 = 16;

impl Outline {
    fn of(data: &DeformData) -> Outline {
        let v3 = |p: &[f32; 4]| Vec3::new(p[0], p[1], p[2]);
        let triangles: Vec<[u32; 3]> = data
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        Outline {
            neutral: data.neutral.iter().map(|v| v3(&v.position)).collect(),
            targets: data.targets.iter().map(v3).collect(),
            rim: open_edge_vertices(data, &triangles),
            triangles,
            screen: Vec::new(),
            span: Vec::new(),
            bands: Vec::new(),
        }
    }

    /// The pixels (x, y, width, height) where the inside of the head can show: the rectangle
    /// around the [rim](Outline::rim) on screen, widened as [`Outline::bands`] widens; None
    /// when no rim is on screen (or the mesh has none).
    fn rim_box(
        &self,
        params: &Params,
        head: Mat4,
        view_proj: Mat4,
        margin: f32,
        (w, h): (u32, u32),
    ) -> Option<[u32; 4]> {
        if self.rim.is_empty() {
            return None;
        }
        let to_screen = screen_of(view_proj, (w, h));
        let (mut lo, mut hi) = (glam::Vec2::INFINITY, glam::Vec2::NEG_INFINITY);
        for &v in &self.rim {
            let Some(s) = to_screen(head.transform_point3(self.position(params, v as usize)))
            else {
                // Behind the camera: the whole target.
                return Some([0, 0, w, h]);
            };
            lo = lo.min(s);
            hi = hi.max(s);
        }
        let pad = self.padding(&to_screen, margin);
        let x0 = (lo.x - pad).floor().clamp(0.0, w as f32) as u32;
        let y0 = (lo.y - pad).floor().clamp(0.0, h as f32) as u32;
        let x1 = (hi.x + pad).ceil().clamp(0.0, w as f32) as u32;
        let y1 = (hi.y + pad).ceil().clamp(0.0, h as f32) as u32;
        (x1 > x0 && y1 > y0).then_some([x0, y0, x1 - x0, y1 - y0])
    }

    /// Vertex `v` under the six parameters: `M + A·a`.
    fn position(&self, params: &Params, v: usize) -> Vec3 {
        let n = self.neutral.len();
        let mut p = self.neutral[v];
        for (k, a) in params.iter().enumerate() {
            p += *a as f32 * self.targets[k * n + v];
        }
        p
    }

    /// The pixels a screen rectangle is widened by: two, and `margin` millimetres (what the seal
    /// and channel units may add) at the head's largest scale on screen, times 1.5.
    fn padding(&self, to_screen: &impl Fn(Vec3) -> Option<glam::Vec2>, margin: f32) -> f32 {
        let centre = self.neutral[0];
        let ppm = to_screen(centre).map_or(0.0, |c| {
            [Vec3::X, Vec3::Y, Vec3::Z]
                .iter()
                .filter_map(|&e| to_screen(centre + e))
                .map(|s| (s - c).length())
                .fold(0.0, f32::max)
        });
        2.0 + 1.5 * margin * ppm
    }

    /// For each band of [`BAND`] rows, the pixels (x, y, width, height) that the frame's
    /// triangles can touch in it, widened by `margin` millimetres (what the seal and channel
    /// units may add) and two pixels, cut to the target of `size`. The positions are the six
    /// parameters' `M + A·a`, turned by `head`.
    fn bands(
        &mut self,
        params: &Params,
        head: Mat4,
        view_proj: Mat4,
        margin: f32,
        (w, h): (u32, u32),
    ) -> &[[u32; 4]] {
        let to_screen = screen_of(view_proj, (w, h));
        self.screen.clear();
        self.bands.clear();
        for v in 0..self.neutral.len() {
            let Some(s) = to_screen(head.transform_point3(self.position(params, v))) else {
                // Behind the camera: the whole target.
                self.bands.push([0, 0, w, h]);
                return &self.bands;
            };
            self.screen.push(s);
        }
        let screen = &self.screen;
        let pad = self.padding(&to_screen, margin);
        let span = &mut self.span;
        span.clear();
        span.resize(
            h.div_ceil(BAND) as usize,
            (f32::INFINITY, f32::NEG_INFINITY),
        );
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| screen[i as usize]);
            let lo = a.min(b).min(c) - glam::Vec2::splat(pad);
            let hi = a.max(b).max(c) + glam::Vec2::splat(pad);
            if hi.y < 0.0 || lo.y >= h as f32 || hi.x < 0.0 || lo.x >= w as f32 {
                continue;
            }
            let first = (lo.y.max(0.0) as u32 / BAND) as usize;
            let last = ((hi.y.min(h as f32 - 1.0)) as u32 / BAND) as usize;
            for s in &mut span[first..=last] {
                s.0 = s.0.min(lo.x);
                s.1 = s.1.max(hi.x);
            }
        }
        self.bands.extend(
            span.iter()
                .enumerate()
                .filter(|(_, s)| s.1 >= s.0)
                .map(|(band, &(x0, x1))| {
                    let y = band as u32 * BAND;
                    let x0 = x0.floor().clamp(0.0, w as f32) as u32;
                    let x1 = x1.ceil().clamp(0.0, w as f32) as u32;
                    [x0, y, x1 - x0, BAND.min(h - y)]
                })
                .filter(|r| r[2] > 0),
        );
        &self.bands
    }
}

/// Where a point lands on a target of `size` (pixels, y down) through `view_proj`; None
/// behind the camera.
fn screen_of(view_proj: Mat4, (w, h): (u32, u32)) -> impl Fn(Vec3) -> Option<glam::Vec2> {
    move |p: Vec3| {
        let clip = view_proj * p.extend(1.0);
        (clip.w > 1e-3).then(|| {
            glam::Vec2::new(
                (clip.x / clip.w + 1.0) * 0.5 * w as f32,
                (1.0 - clip.y / clip.w) * 0.5 * h as f32,
            )
        })
    }
}

/// The open edges of `triangles` ([`super::deform::open_edges`] over the neutral positions).
pub(super) fn open_edges(data: &DeformData, triangles: &[[u32; 3]]) -> Vec<(u32, u32)> {
    let positions: Vec<[f32; 3]> = data
        .neutral
        .iter()
        .map(|g| [g.position[0], g.position[1], g.position[2]])
        .collect();
    super::deform::open_edges(&positions, triangles.iter().copied())
}

/// The vertices on the open edges of `triangles` ([`open_edges`]).
pub(super) fn open_edge_vertices(data: &DeformData, triangles: &[[u32; 3]]) -> Vec<u32> {
    let rim: std::collections::BTreeSet<u32> = open_edges(data, triangles)
        .into_iter()
        .flat_map(|(a, b)| [a, b])
        .collect();
    rim.into_iter().collect()
}

/// Triangles (indices into the deformed vertices) whose parity fill marks the skin's openings on
/// screen: one triangle from a fixed corner to each open edge of the skin. A pixel inside the
/// outline of the open edges, as projected, lies in an odd number of them, one outside in an
/// even number, whatever the outline's shape.
pub(super) fn opening_fan(data: &DeformData) -> Vec<u32> {
    let Some(skin) = data.parts.iter().find(|p| p.name == SKIN) else {
        return Vec::new();
    };
    let first = skin.first_index as usize;
    let triangles: Vec<[u32; 3]> = data.indices[first..first + skin.index_count as usize]
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    let edges = open_edges(data, &triangles);
    let Some(&(apex, _)) = edges.first() else {
        return Vec::new();
    };
    edges
        .iter()
        .filter(|&&(a, b)| a != apex && b != apex)
        .flat_map(|&(a, b)| [apex, a, b])
        .collect()
}

/// Draws one clone. Create once; call [`HeadRenderer::render`] every frame.
pub struct HeadRenderer {
    deform: GpuDeform,
    static_vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    scene: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    bind_group_layout: wgpu::BindGroupLayout,
    /// The frame's skin texture.
    blend: TextureBlend,
    pipelines: FacePipelines,
    /// The skin's openings ([`opening_fan`]) and their index count.
    opening: wgpu::Buffer,
    opening_count: u32,
    fxaa: Fxaa,
    outline: Outline,
    /// Run FXAA over the whole target instead of the head's bands (a check of the bands).
    fxaa_whole_target: bool,
    antialias: Antialias,
    format: wgpu::TextureFormat,
    attachments: Option<Attachments>,
    texture_blend: [[f64; 7]; 3],
}

impl HeadRenderer {
    /// Uploads `clone` and builds the pipelines for targets of `format`.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        clone: &SpeakerClone,
        format: wgpu::TextureFormat,
    ) -> HeadRenderer {
        HeadRenderer::with_units(device, queue, clone, None, format, Antialias::default())
    }

    /// As [`HeadRenderer::new`], with the channel Face Units the poses' blinks and gaze move,
    /// antialiased by `antialias`.
    pub fn with_units(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        clone: &SpeakerClone,
        units: Option<&FaceUnits>,
        format: wgpu::TextureFormat,
        antialias: Antialias,
    ) -> HeadRenderer {
        let (mesh, units) = super::eyes::drawn(&clone.mesh, units);
        let data = DeformData::with_units(&mesh, units.as_deref());
        let deform = GpuDeform::with_pivot(device, &data, head_pivot(clone));
        let cavity = super::cavity::cavity_factors(&mesh);
        let mut statics = Vec::with_capacity(data.vertex_count());
        for part in &mesh.parts {
            let kind = material_kind(part);
            let c = part
                .base_color
                .map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8);
            for v in 0..part.vertex_count() {
                statics.push(StaticVertex {
                    uv: part.uvs.get(v).copied().unwrap_or([0.0, 0.0]),
                    color: c,
                    kind,
                    cavity: cavity[statics.len()],
                });
            }
        }
        let static_vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("static vertex attributes"),
            contents: bytemuck::cast_slice(&statics),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("indices"),
            contents: bytemuck::cast_slice(&data.indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        let scene = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("scene uniform"),
            size: std::mem::size_of::<SceneUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let blend = TextureBlend::new(device, queue, &clone.textures, &textured_triangles(clone));
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shape-free textures"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("face"),
            entries: &[
                layout::uniform(0, wgpu::ShaderStages::VERTEX_FRAGMENT),
                layout::texture(
                    1,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::TextureViewDimension::D2,
                    true,
                ),
                layout::sampler(2),
            ],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("face"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: scene.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(blend.view()),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&sampler),
                },
            ],
        });
        let pipelines = face_pipelines(device, &layout, format, antialias.samples());
        let fan = opening_fan(&data);
        let opening = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mouth opening"),
            // A buffer may not be empty; without openings nothing is drawn from it.
            contents: bytemuck::cast_slice(if fan.is_empty() { &[0u32; 3] } else { &fan }),
            usage: wgpu::BufferUsages::INDEX,
        });
        HeadRenderer {
            deform,
            static_vertices,
            indices,
            index_count: data.indices.len() as u32,
            scene,
            bind_group,
            bind_group_layout: layout,
            blend,
            pipelines,
            opening,
            opening_count: fan.len() as u32,
            fxaa: Fxaa::new(device, format),
            outline: Outline::of(&data),
            fxaa_whole_target: false,
            antialias,
            format,
            attachments: None,
            texture_blend: clone.file.texture_blend,
        }
    }

    /// The colour format this renderer draws into.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// Switches the antialiasing for the next frames (rebuilds the pipelines).
    pub fn set_antialias(&mut self, device: &wgpu::Device, antialias: Antialias) {
        if antialias == self.antialias {
            return;
        }
        self.antialias = antialias;
        self.pipelines = face_pipelines(
            device,
            &self.bind_group_layout,
            self.format,
            antialias.samples(),
        );
        self.attachments = None;
    }

    /// Runs FXAA over the whole target (`true`) instead of only the rows and columns the head
    /// can reach: the same image, slower; tests compare the two.
    pub fn set_fxaa_whole_target(&mut self, whole: bool) {
        self.fxaa_whole_target = whole;
    }

    /// How many tiles and texels (over all mip levels) the per-frame texture blend updates.
    pub fn blend_extent(&self) -> (usize, usize) {
        self.blend.extent()
    }

    /// Replaces the texture-blend matrix B (tests show one texture at a time with it).
    pub fn set_texture_blend(&mut self, blend: [[f64; 7]; 3]) {
        self.texture_blend = blend;
    }

    /// The deformation pass (benches time it alone).
    pub fn deform(&self) -> &GpuDeform {
        &self.deform
    }

    /// Deforms the clone for `frame.params` and draws it into `target` (a view of a texture of
    /// this renderer's format, single-sampled: the MSAA image is resolved into it, or the FXAA
    /// pass writes it).
    pub fn render(
        &mut self,
        target: &wgpu::TextureView,
        queue: &wgpu::Queue,
        device: &wgpu::Device,
        frame: &FrameParams,
    ) {
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("frame"),
        });
        self.encode(&mut encoder, target, queue, device, frame, None);
        queue.submit([encoder.finish()]);
    }

    /// As [`HeadRenderer::render`], but records the passes into `encoder` for the caller to
    /// submit (with whatever it adds after them, such as a readback copy). The uniforms are
    /// written to `queue` now, so submit before encoding the next frame. With `timestamps`, the
    /// deformation pass writes queries `first` and `first + 1` of the set and the face pass
    /// `first + 2` and `first + 3` (beginning and end of each).
    pub fn encode(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        queue: &wgpu::Queue,
        device: &wgpu::Device,
        frame: &FrameParams,
        timestamps: Option<(&wgpu::QuerySet, u32)>,
    ) {
        let size = target.texture().size();
        let (w, h) = (size.width, size.height);
        // set_antialias drops the attachments, so only the size is checked here.
        if self.attachments.as_ref().map(|a| a.size) != Some((w, h)) {
            self.attachments = Some(make_attachments(
                device,
                self.format,
                (w, h),
                self.antialias,
                &self.fxaa,
            ));
        }
        let att = self
            .attachments
            .as_ref()
            .expect("attachments were just made");
        let motion = self.deform.set_frame(queue, &frame.params, &frame.pose);
        let uniform = self.scene_uniform(frame, w as f32 / h as f32);
        queue.write_buffer(&self.scene, 0, bytemuck::bytes_of(&uniform));
        let [wu, wa, wi, _] = uniform.tex_weights;
        self.blend.update(queue, [wu, wa, wi]);
        self.deform.encode_timed(
            encoder,
            timestamps.map(|(set, first)| wgpu::ComputePassTimestampWrites {
                query_set: set,
                beginning_of_pass_write_index: Some(first),
                end_of_pass_write_index: Some(first + 1),
            }),
        );
        let view_proj = Mat4::from_cols_array_2d(&uniform.view_proj);
        let cavity_box = self.outline.rim_box(
            &frame.params,
            motion.head,
            view_proj,
            motion.unit_reach_mm,
            (w, h),
        );
        let [r, g, b, a] = frame.background.map(f64::from);
        let msaa = self.antialias == Antialias::Msaa4;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("face"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: att.color.as_ref().unwrap_or(target),
                depth_slice: None,
                resolve_target: msaa.then_some(target),
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a }),
                    store: if msaa {
                        wgpu::StoreOp::Discard
                    } else {
                        wgpu::StoreOp::Store
                    },
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &att.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(0),
                    store: wgpu::StoreOp::Discard,
                }),
            }),
            timestamp_writes: timestamps.map(|(set, first)| wgpu::RenderPassTimestampWrites {
                query_set: set,
                beginning_of_pass_write_index: Some(first + 2),
                end_of_pass_write_index: Some(first + 3),
            }),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipelines.face);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_vertex_buffer(0, self.deform.output.slice(..));
        pass.set_vertex_buffer(1, self.static_vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..self.index_count, 0, 0..1);
        // The back faces, after the front ones: where a front face is nearer they fail the depth
        // test, elsewhere (the inside of the mouth) they are the cheap cavity colour. They are
        // drawn only where the inside of the head can show: inside the mouth's opening on screen,
        // which the opening's parity fill marks in the stencil first, and only in the rectangle
        // around the mouth's rim, so that the rasteriser drops the triangles outside it before
        // any fragment. (Elsewhere a back face comes first only where the surface folds over
        // itself, at a silhouette, where the lips press into each other or where a tucked lip
        // folds; there the surface behind it shows.)
        if let Some([x, y, bw, bh]) = cavity_box.filter(|_| self.opening_count > 0) {
            pass.set_scissor_rect(x, y, bw, bh);
            pass.set_pipeline(&self.pipelines.opening);
            pass.set_index_buffer(self.opening.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.opening_count, 0, 0..1);
            pass.set_stencil_reference(1);
            pass.set_pipeline(&self.pipelines.cavity);
            pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..self.index_count, 0, 0..1);
        }
        drop(pass);
        if let Some(input) = &att.fxaa {
            let whole = [[0, 0, w, h]];
            let bands = if self.fxaa_whole_target {
                &whole[..]
            } else {
                self.outline.bands(
                    &frame.params,
                    motion.head,
                    view_proj,
                    motion.unit_reach_mm,
                    (w, h),
                )
            };
            self.fxaa
                .encode(encoder, target, input, frame.background, bands);
        }
    }

    fn scene_uniform(&self, frame: &FrameParams, aspect: f32) -> SceneUniform {
        scene_uniform(&self.texture_blend, frame, aspect)
    }
}

/// The face pass's uniform for `frame` on a target of `aspect` (width / height), with the
/// texture-blend matrix `blend`: the camera, the lights (which follow the camera) and the
/// viseme textures' weights.
pub(super) fn scene_uniform(
    blend: &[[f64; 7]; 3],
    frame: &FrameParams,
    aspect: f32,
) -> SceneUniform {
    let cam = &frame.camera;
    let (right, up, back) = cam.axes();
    let dir = |v: Vec3| {
        let v = v.normalize();
        [v.x, v.y, v.z, 0.0]
    };
    let w = texture_weights(blend, &frame.params);
    let eye = cam.eye();
    SceneUniform {
        view_proj: cam.view_proj(aspect).to_cols_array_2d(),
        eye: [eye.x, eye.y, eye.z, 1.0],
        // Key from the upper right of the camera, fill from its left, rim from behind above.
        key_dir: dir(right * 0.55 + up * 0.6 + back * 0.75),
        fill_dir: dir(-right * 0.8 + up * 0.1 + back * 0.6),
        rim_dir: dir(-back * 0.7 + up * 0.6 - right * 0.3),
        tex_weights: [w[0] as f32, w[1] as f32, w[2] as f32, 0.0],
    }
}

/// The point the head turns about: in the neck, at the bottom of the framed box, half-way
/// between its front and back.
pub fn head_pivot(clone: &SpeakerClone) -> [f32; 3] {
    let (lo, hi) = clone.framing_bounds();
    [0.5 * (lo[0] + hi[0]), lo[1], 0.5 * (lo[2] + hi[2])]
}

fn make_attachments(
    device: &wgpu::Device,
    format: wgpu::TextureFormat,
    (w, h): (u32, u32),
    antialias: Antialias,
    fxaa: &Fxaa,
) -> Attachments {
    let samples = antialias.samples();
    let make = |label: &str, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
        device
            .create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
            .create_view(&Default::default())
    };
    let target = wgpu::TextureUsages::RENDER_ATTACHMENT;
    let (color, fxaa) = match antialias {
        Antialias::Off => (None, None),
        Antialias::Msaa4 => (Some(make("msaa colour", format, target)), None),
        Antialias::Fxaa => {
            let color = make(
                "face colour",
                format,
                target | wgpu::TextureUsages::TEXTURE_BINDING,
            );
            let input = fxaa.bind(device, &color);
            (Some(color), Some(input))
        }
    };
    Attachments {
        size: (w, h),
        color,
        depth: make("depth", DEPTH_FORMAT, target),
        fxaa,
    }
}

/// The FXAA pass (`shaders/fxaa.wgsl`): reads the face pass's colour and writes the target.
struct Fxaa {
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    pipeline: wgpu::RenderPipeline,
}

impl Fxaa {
    fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Fxaa {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("fxaa"),
            entries: &[
                layout::texture(
                    0,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::TextureViewDimension::D2,
                    true,
                ),
                layout::sampler(1),
            ],
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("fxaa"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let module =
            super::shader_module(device, "fxaa.wgsl", include_str!("../../shaders/fxaa.wgsl"));
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("fxaa"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("fxaa"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_fullscreen"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_fxaa"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        Fxaa {
            layout,
            sampler,
            pipeline,
        }
    }

    fn bind(&self, device: &wgpu::Device, color: &wgpu::TextureView) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("fxaa input"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(color),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
            ],
        })
    }

    /// Writes `target`: the background, and the antialiased face pass inside the `bands`
    /// (x, y, width, height in pixels). Outside them the face pass drew nothing within two
    /// pixels, so FXAA, which reads a pixel's neighbours, would find no edge there and return
    /// the background.
    fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        input: &wgpu::BindGroup,
        background: [f32; 4],
        bands: &[[u32; 4]],
    ) {
        let [r, g, b, a] = background.map(f64::from);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("fxaa"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, input, &[]);
        for &[x, y, bw, bh] in bands {
            pass.set_scissor_rect(x, y, bw, bh);
            pass.draw(0..3, 0..1);
        }
    }
}

/// The face pass's pipelines. The face pipeline (front faces) and the cavity pipeline (back
/// faces) are depth-tested against each other: together they draw what one pipeline without
/// culling would, but the back faces only inside the mouth's opening.
struct FacePipelines {
    /// Front faces, fully shaded.
    face: wgpu::RenderPipeline,
    /// The mouth's opening on screen, into the stencil.
    opening: wgpu::RenderPipeline,
    /// Back faces (seen through the open mouth), in the cavity colour, inside the opening.
    /// Drawing them apart keeps the full shading off the many back faces a software rasteriser
    /// would otherwise shade.
    cavity: wgpu::RenderPipeline,
}

fn face_pipelines(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    format: wgpu::TextureFormat,
    samples: u32,
) -> FacePipelines {
    let module = super::shader_module(
        device,
        "face.wgsl",
        &with_material_kinds(include_str!("../../shaders/face.wgsl")),
    );
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("face"),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    let deformed = [
        wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32x3,
            offset: 0,
            shader_location: 0,
        },
        wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32x3,
            offset: 16,
            shader_location: 1,
        },
    ];
    let statics = [
        wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32x2,
            offset: 0,
            shader_location: 2,
        },
        wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Unorm8x4,
            offset: 8,
            shader_location: 3,
        },
        wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Uint32,
            offset: 12,
            shader_location: 4,
        },
        wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32,
            offset: 16,
            shader_location: 5,
        },
    ];
    let primitive = |cull_mode| wgpu::PrimitiveState {
        topology: wgpu::PrimitiveTopology::TriangleList,
        front_face: wgpu::FrontFace::Ccw,
        cull_mode: Some(cull_mode),
        ..Default::default()
    };
    let depth_stencil = wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(true),
        depth_compare: Some(wgpu::CompareFunction::Less),
        stencil: Default::default(),
        bias: Default::default(),
    };
    let multisample = wgpu::MultisampleState {
        count: samples,
        mask: !0,
        alpha_to_coverage_enabled: false,
    };
    let targets = [Some(wgpu::ColorTargetState {
        format,
        blend: None,
        write_mask: wgpu::ColorWrites::ALL,
    })];
    let inside_opening = wgpu::StencilFaceState {
        compare: wgpu::CompareFunction::Equal,
        fail_op: wgpu::StencilOperation::Keep,
        depth_fail_op: wgpu::StencilOperation::Keep,
        pass_op: wgpu::StencilOperation::Keep,
    };
    // The opening: every triangle flips the stencil's low bit, with no depth test and no colour,
    // so the pixels inside the rim's outline on screen end with it set (parity fill).
    let flip = wgpu::StencilFaceState {
        compare: wgpu::CompareFunction::Always,
        fail_op: wgpu::StencilOperation::Keep,
        depth_fail_op: wgpu::StencilOperation::Keep,
        pass_op: wgpu::StencilOperation::Invert,
    };
    let positions_only = [Some(wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<GpuVertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &deformed[..1],
    })];
    let no_colour = [Some(wgpu::ColorTargetState {
        format,
        blend: None,
        write_mask: wgpu::ColorWrites::empty(),
    })];
    // The positions-only pipelines of vs_cavity and fs_cavity: the opening and the cavity.
    let positions_pipeline =
        |label: &str,
         primitive: wgpu::PrimitiveState,
         depth_stencil: wgpu::DepthStencilState,
         targets: &[Option<wgpu::ColorTargetState>]| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_cavity"),
                    compilation_options: Default::default(),
                    buffers: &positions_only,
                },
                primitive,
                depth_stencil: Some(depth_stencil),
                multisample,
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_cavity"),
                    compilation_options: Default::default(),
                    targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
    let opening = positions_pipeline(
        "mouth opening",
        wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull_mode: None,
            ..Default::default()
        },
        wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::Always),
            stencil: wgpu::StencilState {
                front: flip,
                back: flip,
                read_mask: 1,
                write_mask: 1,
            },
            bias: Default::default(),
        },
        &no_colour,
    );
    // Back faces only, where the mouth's opening marked the stencil.
    let cavity = positions_pipeline(
        "cavity",
        primitive(wgpu::Face::Front),
        wgpu::DepthStencilState {
            stencil: wgpu::StencilState {
                front: inside_opening,
                back: inside_opening,
                read_mask: 1,
                write_mask: 0,
            },
            ..depth_stencil.clone()
        },
        &targets,
    );
    let face = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("face"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<GpuVertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &deformed,
                }),
                Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<StaticVertex>() as u64,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &statics,
                }),
            ],
        },
        // Front faces only; the back faces are the cavity pipeline's.
        primitive: primitive(wgpu::Face::Back),
        depth_stencil: Some(depth_stencil),
        multisample,
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &targets,
        }),
        multiview_mask: None,
        cache: None,
    });
    FacePipelines {
        face,
        opening,
        cavity,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_clone::test_clone_mesh;
    use crate::model::MeshSet;

    /// A camera at 400 mm in front of the bite plane looking at `target`, on a 640×480 target.
    fn camera_at(target: Vec3) -> Mat4 {
        let proj = glam::camera::rh::proj::directx::perspective(0.5, 640.0 / 480.0, 10.0, 2000.0);
        proj * glam::camera::rh::view::look_at_mat4(Vec3::new(0.0, 0.0, 400.0), target, Vec3::Y)
    }

    #[test]
    fn the_rim_is_the_mouth_slit_and_closed_parts_have_none() {
        let mesh = test_clone_mesh();
        let data = DeformData::from_mesh(&mesh);
        let outline = Outline::of(&data);
        assert!(
            !outline.rim.is_empty(),
            "the test clone's mouth slit is open"
        );
        for &v in &outline.rim {
            let p = outline.neutral[v as usize];
            // The slit: the quads of the skin's front with |x| < 22 and |y| < 2.6 (one quad of
            // margin for their corners).
            assert!(
                p.z > 0.0 && p.x.abs() < 30.0 && p.y.abs() < 6.0,
                "rim vertex {v} at {p} is not on the mouth slit"
            );
        }
        // The tongue alone (a closed ellipsoid whose seam and poles repeat positions): no rim.
        let tongue = MeshSet {
            parts: vec![mesh.parts[3].clone()],
        };
        assert_eq!(mesh.parts[3].name, "tongue");
        let closed = Outline::of(&DeformData::from_mesh(&tongue));
        assert!(closed.rim.is_empty(), "{} rim vertices", closed.rim.len());
    }

    #[test]
    fn the_opening_fan_marks_the_mouth_slit_by_parity() {
        let data = DeformData::from_mesh(&test_clone_mesh());
        let fan = opening_fan(&data);
        assert!(!fan.is_empty(), "the test clone's mouth slit is open");
        let skin = data.parts.iter().find(|p| p.name == SKIN).unwrap();
        let skin_vertices = skin.first_vertex..skin.first_vertex + skin.vertex_count;
        assert!(fan.iter().all(|v| skin_vertices.contains(v)));
        let view_proj = camera_at(Vec3::ZERO);
        let to_screen = screen_of(view_proj, (640, 480));
        let corner = |v: u32| {
            let p = data.neutral[v as usize].position;
            to_screen(Vec3::new(p[0], p[1], p[2])).unwrap()
        };
        // How many of the fan's triangles hold a point on screen.
        let count = |q: glam::Vec2| {
            fan.chunks_exact(3)
                .filter(|t| {
                    let [a, b, c] = [corner(t[0]), corner(t[1]), corner(t[2])];
                    let s = [(a, b), (b, c), (c, a)].map(|(u, w)| (w - u).perp_dot(q - u));
                    s.iter().all(|&x| x >= 0.0) || s.iter().all(|&x| x <= 0.0)
                })
                .count()
        };
        // The slit: |x| < 22 and |y| < 2.6 mm on the skin's front.
        let rim_z = {
            let outline = Outline::of(&data);
            let z: Vec<f32> = outline
                .rim
                .iter()
                .map(|&v| outline.neutral[v as usize].z)
                .collect();
            z.iter().sum::<f32>() / z.len() as f32
        };
        let at = |x: f32, y: f32| to_screen(Vec3::new(x, y, rim_z)).unwrap();
        for (x, y) in [(0.0, 0.0), (10.0, 0.5), (-15.0, -0.5)] {
            assert_eq!(
                count(at(x, y)) % 2,
                1,
                "({x}, {y}) in the slit is not marked"
            );
        }
        for (x, y) in [(0.0, 12.0), (0.0, -12.0), (35.0, 0.0)] {
            assert_eq!(count(at(x, y)) % 2, 0, "({x}, {y}) off the slit is marked");
        }
    }

    #[test]
    fn the_cavity_box_holds_the_mouth_on_screen() {
        let data = DeformData::from_mesh(&test_clone_mesh());
        let outline = Outline::of(&data);
        let size = (640, 480);
        let view_proj = camera_at(Vec3::ZERO);
        let params = [1.5, 0.0, 0.0, 0.0, 0.0, 0.0];
        let [x, y, w, h] = outline
            .rim_box(&params, Mat4::IDENTITY, view_proj, 0.0, size)
            .expect("the mouth faces the camera");
        let to_screen = screen_of(view_proj, size);
        for &v in &outline.rim {
            let s = to_screen(outline.position(&params, v as usize)).unwrap();
            assert!(
                s.x >= x as f32
                    && s.x <= (x + w) as f32
                    && s.y >= y as f32
                    && s.y <= (y + h) as f32,
                "rim vertex {v} at {s} is outside the box {:?}",
                [x, y, w, h]
            );
        }
        // The slit is about 44 mm wide: far less than the frame at 400 mm.
        assert!(w < 320 && h < 240, "box {:?}", [x, y, w, h]);
        // Looking far to the side, the mouth off the frame: nothing to draw.
        let away = camera_at(Vec3::new(3000.0, 0.0, 0.0));
        assert_eq!(
            outline.rim_box(&params, Mat4::IDENTITY, away, 0.0, size),
            None
        );
    }
}
