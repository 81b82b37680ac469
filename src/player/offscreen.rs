//! Drawing a [`Scene`] without a window: a headless device, a texture, a readback. `say -o` uses
//! it for frames, and tests use it as the reference the window's screenshot must match.

use super::window::{FrameState, Scene, SceneFactory};

/// A headless device and a render target of one size.
pub struct Offscreen {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: String,
    texture: wgpu::Texture,
    buffer: wgpu::Buffer,
    size: (u32, u32),
    padded_row: u32,
    scene: Box<dyn Scene>,
}

/// What can go wrong drawing offscreen.
#[derive(Debug, thiserror::Error)]
pub enum OffscreenError {
    #[error("no GPU adapter for offscreen drawing: {0}")]
    Adapter(String),
    #[error("cannot open the GPU device: {0}")]
    Device(String),
    #[error("cannot make the scene: {0}")]
    Scene(String),
    #[error("reading the frame back failed: {0}")]
    Readback(String),
}

/// The format frames are drawn in: 8-bit sRGB, like the window surfaces wgpu prefers.
pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

impl Offscreen {
    pub fn new(size: (u32, u32), scene: SceneFactory) -> Result<Self, OffscreenError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(pick(&instance))?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("offscreen"),
            ..Default::default()
        }))
        .map_err(|e| OffscreenError::Device(e.to_string()))?;
        let scene = scene(&device, &queue, FORMAT).map_err(OffscreenError::Scene)?;
        let (w, h) = (size.0.max(1), size.1.max(1));
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("offscreen frame"),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let padded_row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("offscreen readback"),
            size: padded_row as u64 * h as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Ok(Offscreen {
            device,
            queue,
            adapter: format!("{} ({:?})", info.name, info.backend),
            texture,
            buffer,
            size: (w, h),
            padded_row,
            scene,
        })
    }

    /// Draws one frame and returns its pixels.
    pub fn frame(&mut self, frame: &FrameState) -> Result<image::RgbaImage, OffscreenError> {
        let view = self
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        self.scene
            .render(&self.device, &self.queue, &view, self.size, frame);
        let (w, h) = self.size;
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("offscreen copy"),
            });
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([enc.finish()]);
        let slice = self.buffer.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| OffscreenError::Readback(e.to_string()))?;
        let mut pixels = Vec::with_capacity((w * h * 4) as usize);
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| OffscreenError::Readback(e.to_string()))?;
            for row in 0..h as usize {
                let start = row * self.padded_row as usize;
                pixels.extend_from_slice(&data[start..start + (w * 4) as usize]);
            }
        }
        self.buffer.unmap();
        image::RgbaImage::from_raw(w, h, pixels)
            .ok_or_else(|| OffscreenError::Readback("size mismatch".into()))
    }
}

async fn pick(instance: &wgpu::Instance) -> Result<wgpu::Adapter, OffscreenError> {
    if let Ok(want) = std::env::var("WGPU_ADAPTER_NAME") {
        let want = want.to_lowercase();
        for a in instance.enumerate_adapters(wgpu::Backends::all()).await {
            if a.get_info().name.to_lowercase().contains(&want) {
                return Ok(a);
            }
        }
    }
    instance
        .request_adapter(&wgpu::RequestAdapterOptions::default())
        .await
        .map_err(|e| OffscreenError::Adapter(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::player::window::{CameraControl, ClearScene};

    #[test]
    fn clear_scene_offscreen_has_the_parameters_colour() {
        let factory: SceneFactory = Box::new(|_, _, _| Ok(Box::new(ClearScene)));
        let mut off = match Offscreen::new((64, 48), factory) {
            Ok(o) => o,
            Err(e) => {
                eprintln!("skipped: {e}");
                return;
            }
        };
        let params = [1.0, 0.0, -0.5, 0.3, 0.0, 0.0];
        let img = off
            .frame(&FrameState {
                time: 0.0,
                params,
                camera: CameraControl::default(),
            })
            .unwrap();
        let want = ClearScene::colour(&params);
        let px = img.get_pixel(10, 10).0;
        for c in 0..3 {
            // sRGB encoding of the linear clear colour.
            let l = want[c];
            let e = if l <= 0.0031308 {
                12.92 * l
            } else {
                1.055 * l.powf(1.0 / 2.4) - 0.055
            };
            assert!(
                (px[c] as f64 - e * 255.0).abs() <= 1.5,
                "{px:?} vs {want:?}"
            );
        }
    }
}
