//! The photos of a synthetic session: each configuration's true mesh (not the linear model)
//! rendered by our renderer with the true speaker's skin textures and blend, from a front camera
//! whose pinhole calibration goes into `session.ron`.

use std::path::Path;

use glam::Vec3;
use image::RgbaImage;

use crate::model::clone::CloneTextures;
use crate::model::mesh::MeshSet;
use crate::model::speaker::SpeakerFile;
use crate::model::SpeakerClone;
use crate::render::offscreen::{srgb_to_linear, FORMAT};
use crate::render::scene::Antialias;
use crate::render::{Camera, FrameRenderer, GpuContext, HeadRenderer, Raster, RenderError, View};
use crate::session::CameraCalibration;

/// The renderer's front camera over `bounds`, and its pinhole calibration at `size`.
pub fn front_camera(bounds: ([f32; 3], [f32; 3]), size: (u32, u32)) -> (Camera, CameraCalibration) {
    let cam = Camera::framing(View::Front, bounds);
    let view = glam::camera::rh::view::look_at_mat4(cam.eye(), cam.target, Vec3::Y);
    // The renderer looks down −z with y up; a pinhole camera frame has y down and z forward.
    let flip = glam::Mat4::from_diagonal(glam::Vec4::new(1.0, -1.0, -1.0, 1.0));
    let pose = (flip * view)
        .transpose()
        .to_cols_array()
        .map(|v| v as f64)
        .to_vec();
    let fy = (size.1 as f64 / 2.0) / (cam.fov_y as f64 / 2.0).tan();
    let calib = CameraCalibration {
        intrinsics: vec![fy, fy, size.0 as f64 / 2.0, size.1 as f64 / 2.0],
        pose,
        size: vec![size.0, size.1],
    };
    (cam, calib)
}

/// Renders one photo per mesh: `meshes[c]` (no morph targets) with texture weights `blends[c]`
/// (B with only its constant column set).
pub struct PhotoRenderer {
    frame: FrameRenderer,
}

impl PhotoRenderer {
    pub fn new(
        neutral: &MeshSet,
        file: &SpeakerFile,
        textures: &CloneTextures,
        camera: Camera,
        size: (u32, u32),
    ) -> Result<PhotoRenderer, RenderError> {
        let clone = SpeakerClone {
            dir: Path::new(".").to_path_buf(),
            file: file.clone(),
            mesh: neutral.clone(),
            textures: textures.clone(),
        };
        let ctx = GpuContext::new_headless()?;
        // The GPU's passes: each photo swaps in a renderer of its own mesh (and the sessions
        // stay the same file for file whatever renderer the process prefers).
        let mut frame = FrameRenderer::with_raster(
            ctx,
            &clone,
            None,
            View::Front,
            size,
            srgb_to_linear([40, 40, 48]),
            Raster::Gpu,
        )?;
        frame.camera = camera;
        Ok(PhotoRenderer { frame })
    }

    /// The photo of `mesh` with texture weights `w` for the \[u\], \[a\], \[i\] textures.
    pub fn photo(
        &mut self,
        mesh: &MeshSet,
        file: &SpeakerFile,
        textures: &CloneTextures,
        w: [f64; 3],
    ) -> RgbaImage {
        let clone = SpeakerClone {
            dir: Path::new(".").to_path_buf(),
            file: file.clone(),
            mesh: mesh.clone(),
            textures: textures.clone(),
        };
        let f = &mut self.frame;
        // A camera's photo has no post-process look: the reference antialiasing.
        let gpu = HeadRenderer::with_units(
            &f.ctx.device,
            &f.ctx.queue,
            &clone,
            None,
            FORMAT,
            Antialias::Msaa4,
        );
        f.set_gpu(gpu);
        let mut b = [[0.0; 7]; 3];
        for k in 0..3 {
            b[k][0] = w[k];
        }
        f.set_texture_blend(b);
        f.frame(&[0.0; 6])
    }
}
