//! Drawing the head with wgpu: the GPU context, the per-frame deformation (compute), the face
//! pass (shading, texture blend, mouth cavity), cameras, and offscreen capture. The deformation
//! also draws the non-articulatory channels' Face Units and head rotation ([`units`]).
//!
//! [`HeadRenderer::render`] draws one frame into any texture view: a window's surface or an
//! offscreen texture; only the frame loop around it differs.

pub mod blend;
pub mod camera;
pub mod cavity;
pub mod context;
pub mod deform;
mod eyes;
mod layout;
pub mod offscreen;
pub mod scene;
pub mod sheet;
pub mod soft;
mod text;
pub mod units;

pub use camera::{Camera, View};
pub use context::{AdapterChoice, ContextError, GpuContext};
pub use deform::{deform_cpu, deform_cpu_posed, DeformData, GpuDeform, GpuVertex};
pub use offscreen::{
    default_raster, render_image, set_default_raster, FrameRenderer, Offscreen, Raster,
    RenderError, StageTimes,
};
pub use scene::{head_pivot, Antialias, FrameParams, HeadRenderer};
pub use soft::SoftRenderer;
pub use text::{format_color, parse_color, parse_size, MAX_SIDE};
pub use units::FaceUnits;

/// A shader module from WGSL source.
pub(crate) fn shader_module(device: &wgpu::Device, label: &str, src: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    })
}

/// Maps a `MAP_READ` buffer after the queue's work, and copies its bytes out.
pub(crate) fn read_buffer(device: &wgpu::Device, buffer: &wgpu::Buffer) -> Vec<u8> {
    let slice = buffer.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .expect("the GPU device was lost while waiting for a readback");
    rx.recv()
        .expect("the readback callback ran")
        .expect("the GPU could not map the readback buffer");
    let bytes = slice
        .get_mapped_range()
        .expect("the mapped readback range")
        .to_vec();
    buffer.unmap();
    bytes
}
