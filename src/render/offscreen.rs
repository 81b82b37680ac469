//! Offscreen rendering: an sRGB texture to draw into and its readback (rows padded to 256 bytes
//! on the GPU, unpadded into an [`image::RgbaImage`]), and [`FrameRenderer`], which keeps every
//! GPU resource across frames so that a batch of frames costs one draw and one readback each.

use image::RgbaImage;

use super::camera::{Camera, View};
use super::context::{ContextError, GpuContext};
use super::scene::{FrameParams, HeadRenderer};
use crate::model::SpeakerClone;
use crate::params::Params;

/// The offscreen colour format: 8-bit sRGB, what PNG files hold.
pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// What can go wrong rendering offscreen.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Context(#[from] ContextError),
    #[error("cannot render {width}x{height}: each side must be between 1 and {max} pixels")]
    Size { width: u32, height: u32, max: u32 },
}

/// A texture to render into and a buffer to read it back through.
pub struct Offscreen {
    pub width: u32,
    pub height: u32,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
}

impl Offscreen {
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Result<Offscreen, RenderError> {
        let max = ctx.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Size { width, height, max });
        }
        let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("offscreen"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        let padded_row = (4 * width).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let readback = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("offscreen readback"),
            size: padded_row as u64 * height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Offscreen {
            width,
            height,
            texture,
            view,
            readback,
            padded_row,
        })
    }

    /// The view to pass to [`HeadRenderer::render`].
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// Copies the texture out (after the frame's work) as an image.
    pub fn read(&self, ctx: &GpuContext) -> RgbaImage {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            self.texture.size(),
        );
        ctx.queue.submit([encoder.finish()]);
        let padded = super::read_buffer(&ctx.device, &self.readback);
        let row = 4 * self.width as usize;
        let mut pixels = Vec::with_capacity(row * self.height as usize);
        for r in padded.chunks_exact(self.padded_row as usize) {
            pixels.extend_from_slice(&r[..row]);
        }
        RgbaImage::from_raw(self.width, self.height, pixels)
            .expect("the readback holds width × height pixels")
    }
}

/// Everything needed to render frames of one clone offscreen, created once.
pub struct FrameRenderer {
    pub ctx: GpuContext,
    pub renderer: HeadRenderer,
    pub offscreen: Offscreen,
    pub camera: Camera,
    /// Linear RGBA.
    pub background: [f32; 4],
}

impl FrameRenderer {
    /// A renderer of `clone` seen from `view`, at `width`×`height`, on a headless context.
    pub fn new(
        clone: &SpeakerClone,
        view: View,
        (width, height): (u32, u32),
        background: [f32; 4],
    ) -> Result<FrameRenderer, RenderError> {
        Self::with_context(
            GpuContext::new_headless()?,
            clone,
            view,
            (width, height),
            background,
        )
    }

    /// As [`FrameRenderer::new`], on a given context (tests pick the software adapter).
    pub fn with_context(
        ctx: GpuContext,
        clone: &SpeakerClone,
        view: View,
        (width, height): (u32, u32),
        background: [f32; 4],
    ) -> Result<FrameRenderer, RenderError> {
        let offscreen = Offscreen::new(&ctx, width, height)?;
        let renderer = HeadRenderer::new(&ctx.device, &ctx.queue, clone, FORMAT);
        let bounds = clone.framing_bounds();
        Ok(FrameRenderer {
            ctx,
            renderer,
            offscreen,
            camera: Camera::framing(view, bounds),
            background,
        })
    }

    /// Replaces the texture-blend matrix B of `speaker.ron` for the next frames.
    pub fn set_texture_blend(&mut self, blend: [[f64; 7]; 3]) {
        self.renderer.set_texture_blend(blend);
    }

    /// Renders the clone for `params` and reads the frame back.
    pub fn frame(&mut self, params: &Params) -> RgbaImage {
        let frame = FrameParams {
            params: *params,
            camera: self.camera,
            background: self.background,
        };
        self.renderer.render(
            self.offscreen.view(),
            &self.ctx.queue,
            &self.ctx.device,
            &frame,
        );
        self.offscreen.read(&self.ctx)
    }
}

/// One frame of `clone`: a convenience that sets everything up and renders once. For many frames
/// keep a [`FrameRenderer`] instead.
pub fn render_image(
    clone: &SpeakerClone,
    params: &Params,
    view: View,
    size: (u32, u32),
    background: [f32; 4],
) -> Result<RgbaImage, RenderError> {
    Ok(FrameRenderer::new(clone, view, size, background)?.frame(params))
}

/// An sRGB colour (`#rrggbb` bytes) as the linear RGBA the renderer clears with.
pub fn srgb_to_linear([r, g, b]: [u8; 3]) -> [f32; 4] {
    let f = |c: u8| {
        let c = c as f32 / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    [f(r), f(g), f(b), 1.0]
}
