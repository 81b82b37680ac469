//! The face pass: one [`HeadRenderer`] per clone owns the GPU copy of the clone (deformation
//! buffers, static vertex attributes, textures) and draws a frame into any texture view with
//! depth test and 4× MSAA, resolving into the (sRGB) target.

use glam::Vec3;
use wgpu::util::DeviceExt;

use super::camera::Camera;
use super::deform::{DeformData, GpuDeform, GpuVertex};
use super::units::FaceUnits;
use crate::channels::Pose;
use crate::model::clone::{texture_weights, SpeakerClone, SKIN};
use crate::model::Part;
use crate::params::Params;

/// MSAA sample count of the face pass.
pub const SAMPLES: u32 = 4;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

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
struct SceneUniform {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    key_dir: [f32; 4],
    fill_dir: [f32; 4],
    rim_dir: [f32; 4],
    tex_weights: [f32; 4],
}

/// Material kinds (face.wgsl's constants).
fn material_kind(part: &Part) -> u32 {
    match part.name.as_str() {
        SKIN if !part.uvs.is_empty() => 0,
        "upper_teeth" | "lower_teeth" | "teeth" => 1,
        "tongue" => 2,
        "eyes" => 3,
        _ => 4,
    }
}

/// Halves an image (box filter) down to 1×1: the mip chain of a texture.
fn mip_chain(img: &image::RgbaImage) -> Vec<image::RgbaImage> {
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

/// The targets the pass renders into, recreated when the output size changes.
struct Attachments {
    size: (u32, u32),
    msaa: wgpu::TextureView,
    depth: wgpu::TextureView,
}

/// Draws one clone. Create once; call [`HeadRenderer::render`] every frame.
pub struct HeadRenderer {
    deform: GpuDeform,
    static_vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    scene: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    /// Front faces, fully shaded.
    pipeline: wgpu::RenderPipeline,
    /// Back faces (seen through the open mouth), in the cavity colour. Drawing them apart keeps
    /// the full shading off the many back faces a software rasteriser would otherwise shade.
    cavity_pipeline: wgpu::RenderPipeline,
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
        HeadRenderer::with_units(device, queue, clone, None, format)
    }

    /// As [`HeadRenderer::new`], with the channel Face Units the poses' blinks and gaze move.
    pub fn with_units(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        clone: &SpeakerClone,
        units: Option<&FaceUnits>,
        format: wgpu::TextureFormat,
    ) -> HeadRenderer {
        let data = DeformData::with_units(&clone.mesh, units);
        let deform = GpuDeform::with_pivot(device, &data, head_pivot(clone));
        let cavity = super::cavity::cavity_factors(&clone.mesh);
        let mut statics = Vec::with_capacity(data.vertex_count());
        for part in &clone.mesh.parts {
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
        let texture_view = upload_textures(device, queue, clone);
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
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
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
                    resource: wgpu::BindingResource::TextureView(&texture_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&sampler),
                },
            ],
        });
        let (pipeline, cavity_pipeline) = face_pipelines(device, &layout, format);
        HeadRenderer {
            deform,
            static_vertices,
            indices,
            index_count: data.indices.len() as u32,
            scene,
            bind_group,
            pipeline,
            cavity_pipeline,
            format,
            attachments: None,
            texture_blend: clone.file.texture_blend,
        }
    }

    /// The colour format this renderer draws into.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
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
    /// this renderer's format, single-sampled: the MSAA image is resolved into it).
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
        if self.attachments.as_ref().map(|a| a.size) != Some((w, h)) {
            self.attachments = Some(make_attachments(device, self.format, w, h));
        }
        let att = self
            .attachments
            .as_ref()
            .expect("attachments were just made");
        self.deform.set_frame(queue, &frame.params, &frame.pose);
        queue.write_buffer(
            &self.scene,
            0,
            bytemuck::bytes_of(&self.scene_uniform(frame, w as f32 / h as f32)),
        );
        self.deform.encode_timed(
            encoder,
            timestamps.map(|(set, first)| wgpu::ComputePassTimestampWrites {
                query_set: set,
                beginning_of_pass_write_index: Some(first),
                end_of_pass_write_index: Some(first + 1),
            }),
        );
        let [r, g, b, a] = frame.background.map(f64::from);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("face"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &att.msaa,
                depth_slice: None,
                resolve_target: Some(target),
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a }),
                    store: wgpu::StoreOp::Discard,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &att.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: timestamps.map(|(set, first)| wgpu::RenderPassTimestampWrites {
                query_set: set,
                beginning_of_pass_write_index: Some(first + 2),
                end_of_pass_write_index: Some(first + 3),
            }),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_vertex_buffer(0, self.deform.output.slice(..));
        pass.set_vertex_buffer(1, self.static_vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..self.index_count, 0, 0..1);
        // The back faces, after the front ones: where a front face is nearer they fail the depth
        // test, elsewhere (the inside of the mouth) they are the cheap cavity colour.
        pass.set_pipeline(&self.cavity_pipeline);
        pass.draw_indexed(0..self.index_count, 0, 0..1);
    }

    fn scene_uniform(&self, frame: &FrameParams, aspect: f32) -> SceneUniform {
        let cam = &frame.camera;
        let (right, up, back) = cam.axes();
        let dir = |v: Vec3| {
            let v = v.normalize();
            [v.x, v.y, v.z, 0.0]
        };
        let w = texture_weights(&self.texture_blend, &frame.params);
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
    w: u32,
    h: u32,
) -> Attachments {
    let make = |label: &str, format: wgpu::TextureFormat| {
        device
            .create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: SAMPLES,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                view_formats: &[],
            })
            .create_view(&Default::default())
    };
    Attachments {
        size: (w, h),
        msaa: make("msaa colour", format),
        depth: make("depth", DEPTH_FORMAT),
    }
}

/// The four textures as one 2D array (layers neutral, u, a, i) with mipmaps, sRGB.
fn upload_textures(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    clone: &SpeakerClone,
) -> wgpu::TextureView {
    let (w, h) = clone.textures.neutral.dimensions();
    let chains: Vec<Vec<image::RgbaImage>> =
        clone.textures.all().iter().map(|t| mip_chain(t)).collect();
    let levels = chains[0].len() as u32;
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("shape-free textures"),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 4,
        },
        mip_level_count: levels,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8UnormSrgb,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (layer, chain) in chains.iter().enumerate() {
        for (level, img) in chain.iter().enumerate() {
            let (lw, lh) = img.dimensions();
            queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &texture,
                    mip_level: level as u32,
                    origin: wgpu::Origin3d {
                        x: 0,
                        y: 0,
                        z: layer as u32,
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
        }
    }
    texture.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    })
}

/// The face pipeline (front faces) and the cavity pipeline (back faces), both depth-tested
/// against each other: together they draw what one pipeline without culling would.
fn face_pipelines(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    format: wgpu::TextureFormat,
) -> (wgpu::RenderPipeline, wgpu::RenderPipeline) {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("face.wgsl"),
        source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/face.wgsl").into()),
    });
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
        count: SAMPLES,
        mask: !0,
        alpha_to_coverage_enabled: false,
    };
    let targets = [Some(wgpu::ColorTargetState {
        format,
        blend: None,
        write_mask: wgpu::ColorWrites::ALL,
    })];
    let cavity = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("cavity"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_cavity"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<GpuVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &deformed[..1],
            })],
        },
        // Back faces only.
        primitive: primitive(wgpu::Face::Front),
        depth_stencil: Some(depth_stencil.clone()),
        multisample,
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_cavity"),
            compilation_options: Default::default(),
            targets: &targets,
        }),
        multiview_mask: None,
        cache: None,
    });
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
    (face, cavity)
}
