//! The face in the window: a [`Scene`] drawing a speaker clone, with the user's camera on top of
//! the standard views, through the GPU's `HeadRenderer::render(&TextureView, ..)` path
//! ([`HeadScene`]) or the CPU renderer, whose frames are copied into the surface
//! ([`CpuScene`]).

use image::RgbaImage;

use crate::model::clone::SpeakerClone;
use crate::render::{
    Antialias, Camera, FaceUnits, FrameParams, HeadRenderer, Raster, SoftRenderer,
};

use super::window::{CameraControl, DrawTarget, FrameState, Scene, SceneFactory, SurfaceInfo};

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

/// A clone drawn by the CPU renderer, each frame copied into the window's surface. The renderer
/// runs on a thread of its own, one frame ahead ([`Ahead`]): while the window copies and
/// presents frame k, frame k + 1 is drawn, so [`Scene::frames_behind`] is 1 and the window asks
/// for the time when a frame will be seen.
pub struct CpuScene {
    ahead: Ahead,
    /// The frames' pixels are blue first.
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
        renderer.set_bgra(bgra);
        let (bounds, background) = (head_bounds(clone), BACKGROUND);
        let draw = move |frame: &FrameState, size: (u32, u32), buffer: Vec<u8>| {
            renderer.render_into(&frame_params(frame, bounds, background), size, buffer)
        };
        Some(CpuScene {
            ahead: Ahead::new(Box::new(draw))?,
            bgra,
        })
    }

    /// Copies `img` into the surface texture behind `target`, and keeps its memory.
    fn show(&mut self, target: &DrawTarget, img: RgbaImage) {
        let (w, h) = img.dimensions();
        target.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: target.view.texture(),
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            img.as_raw(),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * w),
                rows_per_image: Some(h),
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        // The write's staging memory is freed only once a submission that carries it is seen
        // to be done; nothing else here submits, and without this every frame's copy of the
        // pixels stayed allocated.
        target.queue.submit([]);
        self.ahead.give_back(img);
    }
}

impl Scene for CpuScene {
    fn render(&mut self, target: &DrawTarget, frame: &FrameState) -> FrameState {
        let (shown, img) = self.ahead.next(frame, target.size);
        self.show(target, img);
        shown
    }

    fn render_now(&mut self, target: &DrawTarget, frame: &FrameState) {
        let img = self.ahead.now(frame, target.size);
        self.show(target, img);
    }

    fn cpu_frame(
        &mut self,
        size: (u32, u32),
        frame: &FrameState,
    ) -> Option<(FrameState, RgbaImage, bool)> {
        let (shown, img) = self.ahead.next(frame, size);
        Some((shown, img, self.bgra))
    }

    fn give_back(&mut self, img: RgbaImage) {
        self.ahead.give_back(img);
    }

    fn draws_on_cpu(&self) -> bool {
        true
    }

    fn frames_behind(&self) -> u32 {
        1
    }
}

/// Draws a frame at a size into the memory of a frame handed back.
type Draw = Box<dyn FnMut(&FrameState, (u32, u32), Vec<u8>) -> RgbaImage + Send>;

/// A frame for the thread to draw: its state, its size and the memory to draw it in.
type Job = (FrameState, (u32, u32), Vec<u8>);

/// Frames drawn one ahead on a thread of their own: [`Ahead::next`] hands over a frame to draw
/// and returns the one handed over on the call before, drawn meanwhile.
pub struct Ahead {
    jobs: Option<std::sync::mpsc::Sender<Job>>,
    done: std::sync::mpsc::Receiver<RgbaImage>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// The frame being drawn, and its size.
    pending: Option<(FrameState, (u32, u32))>,
    /// Frames handed back, their memory for the next ones.
    spare: Vec<Vec<u8>>,
}

impl Ahead {
    /// None when the thread cannot be started.
    pub fn new(mut draw: Draw) -> Option<Ahead> {
        let (jobs, inbox) = std::sync::mpsc::channel::<Job>();
        let (outbox, done) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("cpu renderer".into())
            .spawn(move || {
                for (frame, size, buffer) in inbox {
                    if outbox.send(draw(&frame, size, buffer)).is_err() {
                        break;
                    }
                }
            })
            .ok()?;
        Some(Ahead {
            jobs: Some(jobs),
            done,
            thread: Some(thread),
            pending: None,
            spare: Vec::new(),
        })
    }

    /// Hands `frame` at `size` to the thread.
    fn start(&mut self, frame: &FrameState, size: (u32, u32)) {
        let buffer = self.spare.pop().unwrap_or_default();
        if let Some(jobs) = &self.jobs {
            // A send fails only when the thread has ended (it panicked); `finish` then says so.
            let _ = jobs.send((*frame, size, buffer));
        }
    }

    /// The next frame the thread finishes.
    fn finish(&mut self) -> RgbaImage {
        self.done
            .recv()
            .expect("the CPU renderer's thread ended while drawing a frame")
    }

    /// Hands over `frame` and returns the frame handed over before, with its state. With none
    /// of this size in hand (the first call, or the size changed), `frame` is drawn at once and
    /// returned, and drawn again as the one the next call returns.
    pub fn next(&mut self, frame: &FrameState, size: (u32, u32)) -> (FrameState, RgbaImage) {
        let previous = self.pending.take();
        self.start(frame, size);
        let shown = match previous {
            Some((state, drawn)) if drawn == size => state,
            other => {
                if other.is_some() {
                    let old = self.finish();
                    self.give_back(old);
                }
                let img = self.finish();
                self.start(frame, size);
                self.pending = Some((*frame, size));
                return (*frame, img);
            }
        };
        let img = self.finish();
        self.pending = Some((*frame, size));
        (shown, img)
    }

    /// `frame` drawn now; a frame in hand is dropped.
    pub fn now(&mut self, frame: &FrameState, size: (u32, u32)) -> RgbaImage {
        if self.pending.take().is_some() {
            let old = self.finish();
            self.give_back(old);
        }
        self.start(frame, size);
        self.finish()
    }

    /// Keeps a frame's memory for the next ones.
    pub fn give_back(&mut self, img: RgbaImage) {
        self.spare.push(img.into_raw());
    }
}

impl Drop for Ahead {
    fn drop(&mut self) {
        // Closing the queue ends the thread once it has drawn what it holds.
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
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
    fn render(&mut self, target: &DrawTarget, frame: &FrameState) -> FrameState {
        let fp = frame_params(frame, self.bounds, self.background);
        self.renderer
            .render(target.view, target.queue, target.device, &fp);
        *frame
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

    /// A frame at `time` with nothing else set.
    fn at(time: f64) -> FrameState {
        FrameState {
            time,
            params: [0.0; 6],
            pose: crate::channels::Pose::default(),
            camera: CameraControl::default(),
        }
    }

    #[test]
    fn frames_drawn_ahead_come_back_one_call_late_with_their_own_state() {
        // The fake draws its frame's time (in tenths) into every byte, and counts its draws.
        let draws = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let counter = draws.clone();
        let draw = move |f: &FrameState, (w, h): (u32, u32), mut buf: Vec<u8>| {
            counter.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            buf.clear();
            buf.resize((4 * w * h) as usize, (f.time * 10.0) as u8);
            RgbaImage::from_raw(w, h, buf).unwrap()
        };
        let mut ahead = Ahead::new(Box::new(draw)).unwrap();
        let shade = |img: &RgbaImage| img.as_raw()[0];
        // The first frame is drawn at once (and again, as the next call's).
        let (s, img) = ahead.next(&at(0.1), (4, 2));
        assert_eq!((s.time, shade(&img), img.dimensions()), (0.1, 1, (4, 2)));
        ahead.give_back(img);
        let (s, img) = ahead.next(&at(0.2), (4, 2));
        assert_eq!((s.time, shade(&img)), (0.1, 1));
        ahead.give_back(img);
        for k in 3..6 {
            let (s, img) = ahead.next(&at(k as f64 / 10.0), (4, 2));
            assert_eq!((s.time, shade(&img)), ((k - 1) as f64 / 10.0, k as u8 - 1));
            ahead.give_back(img);
        }
        // A new size: the frame in hand is dropped and this one drawn at once.
        let (s, img) = ahead.next(&at(0.9), (2, 2));
        assert_eq!((s.time, shade(&img), img.dimensions()), (0.9, 9, (2, 2)));
        ahead.give_back(img);
        // `now` draws exactly what it is given.
        let img = ahead.now(&at(1.2), (2, 2));
        assert_eq!(shade(&img), 12);
        drop(ahead);
        // 0.1 twice, 0.2 to 0.5, 0.9 twice, 1.2.
        assert_eq!(draws.load(std::sync::atomic::Ordering::SeqCst), 9);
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
