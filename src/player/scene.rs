//! The face in the window: a [`Scene`] drawing a speaker clone, with the user's camera on top of
//! the standard views, through the GPU's `HeadRenderer::render(&TextureView, ..)` path
//! ([`HeadScene`]) or the CPU renderer, whose frames are copied into the surface
//! ([`CpuScene`]).

use crate::model::clone::SpeakerClone;
use crate::render::{
    Antialias, Camera, FaceUnits, FrameParams, HeadRenderer, Raster, SoftRenderer,
};

use super::window::{CameraControl, FrameState, Scene, SceneFactory, SurfaceInfo};

/// Background of the player and of `say -o`, linear RGBA (the `frame` command's #303338).
pub const BACKGROUND: [f32; 4] = [0.029556, 0.033105, 0.039546, 1.0];

/// A clone drawn by the renderer.
pub struct HeadScene {
    renderer: HeadRenderer,
    bounds: ([f32; 3], [f32; 3]),
    background: [f32; 4],
}

impl HeadScene {
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        clone: &SpeakerClone,
        units: Option<&FaceUnits>,
        format: wgpu::TextureFormat,
        antialias: Antialias,
    ) -> Self {
        let mut renderer = HeadRenderer::with_units(device, queue, clone, units, format, antialias);
        renderer.set_texture_blend(clone.file.texture_blend);
        HeadScene {
            renderer,
            bounds: head_bounds(clone),
            background: BACKGROUND,
        }
    }

    /// A factory for the window, which knows the surface only once it is open; `units` are
    /// the Face Units the poses' blinks and gaze move. It draws with the CPU renderer
    /// ([`CpuScene`]) where the process's [`Raster`] asks for it (by default on a software
    /// GPU, except with 4× MSAA) and the surface takes copies in an sRGB format of 8-bit
    /// channels; else with the GPU's passes.
    pub fn factory(
        clone: SpeakerClone,
        units: Option<FaceUnits>,
        antialias: Antialias,
    ) -> SceneFactory {
        Box::new(move |device, queue, info: SurfaceInfo| {
            let wanted = match crate::render::default_raster() {
                Raster::Auto => {
                    info.device_type == wgpu::DeviceType::Cpu && antialias != Antialias::Msaa4
                }
                Raster::Cpu => true,
                Raster::Gpu => false,
            };
            if wanted && info.writable {
                if let Some(scene) = CpuScene::new(&clone, units.as_ref(), info.format, antialias) {
                    return Ok(Box::new(scene) as Box<dyn Scene>);
                }
            }
            if wanted {
                log::warn!(
                    "the window's surface ({:?}) takes no copies of CPU frames: drawing with the GPU's passes",
                    info.format
                );
            }
            Ok(Box::new(HeadScene::new(
                device,
                queue,
                &clone,
                units.as_ref(),
                info.format,
                antialias,
            )) as Box<dyn Scene>)
        })
    }
}

/// A clone drawn by the CPU renderer, each frame copied into the window's surface.
pub struct CpuScene {
    renderer: SoftRenderer,
    bounds: ([f32; 3], [f32; 3]),
    background: [f32; 4],
    /// The surface stores blue, green, red (else red, green, blue).
    bgra: bool,
}

impl CpuScene {
    /// None when the surface's format is not one the CPU renderer's sRGB bytes can go into.
    pub fn new(
        clone: &SpeakerClone,
        units: Option<&FaceUnits>,
        format: wgpu::TextureFormat,
        antialias: Antialias,
    ) -> Option<Self> {
        let bgra = match format {
            wgpu::TextureFormat::Rgba8UnormSrgb => false,
            wgpu::TextureFormat::Bgra8UnormSrgb => true,
            _ => return None,
        };
        let mut renderer = SoftRenderer::new(clone, units, antialias);
        renderer.set_texture_blend(clone.file.texture_blend);
        Some(CpuScene {
            renderer,
            bounds: head_bounds(clone),
            background: BACKGROUND,
            bgra,
        })
    }
}

impl Scene for CpuScene {
    fn render(
        &mut self,
        _device: &wgpu::Device,
        queue: &wgpu::Queue,
        target: &wgpu::TextureView,
        size: (u32, u32),
        frame: &FrameState,
    ) {
        let fp = frame_params(frame, self.bounds, self.background);
        let mut img = self.renderer.render(&fp, size);
        if self.bgra {
            for px in img.chunks_exact_mut(4) {
                px.swap(0, 2);
            }
        }
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: target.texture(),
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            img.as_raw(),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * size.0),
                rows_per_image: Some(size.1),
            },
            wgpu::Extent3d {
                width: size.0,
                height: size.1,
                depth_or_array_layers: 1,
            },
        );
        // The write's staging memory is freed only once a submission that carries it is seen
        // to be done; nothing else here submits, and without this every frame's copy of the
        // pixels stayed allocated.
        queue.submit([]);
    }
}

/// The box the standard views frame: the skin's, as the offscreen renderer frames it.
pub fn head_bounds(clone: &SpeakerClone) -> ([f32; 3], [f32; 3]) {
    clone.framing_bounds()
}

/// What the renderers draw for the window's `frame` of a head in `bounds`.
fn frame_params(
    frame: &FrameState,
    bounds: ([f32; 3], [f32; 3]),
    background: [f32; 4],
) -> FrameParams {
    FrameParams {
        params: frame.params,
        pose: frame.pose,
        camera: camera_for(&frame.camera, bounds),
        background,
    }
}

/// The renderer's camera for the user's controls: the standard view, turned and zoomed.
pub fn camera_for(control: &CameraControl, bounds: ([f32; 3], [f32; 3])) -> Camera {
    let mut cam = Camera::framing(control.view, bounds);
    cam.yaw += control.yaw;
    cam.pitch = (cam.pitch + control.pitch).clamp(-1.45, 1.45);
    cam.distance /= control.zoom.max(1e-3);
    cam
}

impl Scene for HeadScene {
    fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        target: &wgpu::TextureView,
        _size: (u32, u32),
        frame: &FrameState,
    ) {
        let fp = frame_params(frame, self.bounds, self.background);
        self.renderer.render(target, queue, device, &fp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::View;

    #[test]
    fn default_controls_give_the_standard_view() {
        let b = ([-80.0, -90.0, -180.0], [80.0, 140.0, 20.0]);
        for v in View::ALL {
            let c = CameraControl {
                view: v,
                ..CameraControl::default()
            };
            assert_eq!(camera_for(&c, b), Camera::framing(v, b));
        }
        let zoomed = camera_for(
            &CameraControl {
                zoom: 2.0,
                ..CameraControl::default()
            },
            b,
        );
        assert!((zoomed.distance * 2.0 - Camera::framing(View::Front, b).distance).abs() < 1e-3);
    }

    #[test]
    fn background_is_the_frame_commands_default() {
        let want = crate::render::offscreen::srgb_to_linear([0x30, 0x33, 0x38]);
        for k in 0..4 {
            assert!(
                (BACKGROUND[k] - want[k]).abs() < 1e-5,
                "{BACKGROUND:?} vs {want:?}"
            );
        }
    }
}
