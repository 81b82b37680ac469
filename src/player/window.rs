//! The player's window (winit 0.30): a surface with an explicitly chosen present mode, the
//! user's controls, the title showing time and phone, and the testing hooks `--frames N` and
//! `--screenshot FILE.png`. What is drawn is behind [`Scene`]: it gets a texture view, so the same
//! code draws into the window and into an offscreen texture under test.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use super::audio::AudioOutput;
use super::clock::Clock;
use super::track::{phone_at, TimedPhone};
use crate::channels::Pose;
use crate::params::Params;
use crate::render::{AdapterChoice, GpuContext, View};

/// Where the user has put the camera: a standard view, then an orbit (radians) and a zoom factor
/// (> 1 is closer) from dragging and the wheel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraControl {
    pub view: View,
    pub yaw: f32,
    pub pitch: f32,
    pub zoom: f32,
}

impl Default for CameraControl {
    fn default() -> Self {
        CameraControl {
            view: View::Front,
            yaw: 0.0,
            pitch: 0.0,
            zoom: 1.0,
        }
    }
}

/// What one frame shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameState {
    /// Animation time, seconds.
    pub time: f64,
    pub params: Params,
    /// Blinks, gaze and head motion.
    pub pose: Pose,
    pub camera: CameraControl,
}

/// Where a scene draws: a view of a texture of the format the scene was made for, `size` pixels,
/// on `device`.
pub struct DrawTarget<'a> {
    pub device: &'a wgpu::Device,
    pub queue: &'a wgpu::Queue,
    pub view: &'a wgpu::TextureView,
    pub size: (u32, u32),
}

/// What is drawn. `render` draws a whole frame into the target and says which: `frame`, or for a
/// scene that draws [`Scene::frames_behind`] frames late, the one it was given that many calls
/// before.
pub trait Scene {
    fn render(&mut self, target: &DrawTarget, frame: &FrameState) -> FrameState;
    /// Draws exactly `frame` into the target, however late `render` draws (a screenshot drawn
    /// offscreen).
    fn render_now(&mut self, target: &DrawTarget, frame: &FrameState) {
        self.render(target, frame);
    }
    /// A scene that draws on the CPU hands its frames over instead, for a window that shows
    /// pixels without the GPU: the state drawn (as `render` says it), the sRGB pixels, and
    /// whether they are blue first (BGRA) rather than red first. `None`: it draws only into
    /// textures.
    fn cpu_frame(
        &mut self,
        _size: (u32, u32),
        _frame: &FrameState,
    ) -> Option<(FrameState, image::RgbaImage, bool)> {
        None
    }
    /// Takes back the memory of a frame `cpu_frame` gave.
    fn give_back(&mut self, _img: image::RgbaImage) {}
    /// Whether `cpu_frame` hands frames over.
    fn draws_on_cpu(&self) -> bool {
        false
    }
    /// How many calls late `render` draws the frame it is given: the window then asks for the
    /// time that many frame intervals ahead, so that a frame shows its time when it is seen.
    fn frames_behind(&self) -> u32 {
        0
    }
}

/// The clock's time `lead` seconds from now: as it will read then, unless it is paused
/// (the time stays) or reaches the end (the end, or from the start when it loops).
pub fn time_ahead(clock: &dyn Clock, lead: f64) -> f64 {
    let now = clock.now();
    if clock.is_paused() || lead <= 0.0 {
        return now;
    }
    let (t, d) = (now + lead, clock.duration());
    if t <= d {
        t
    } else if clock.is_looping() && d > 0.0 {
        t.rem_euclid(d)
    } else {
        d
    }
}

/// What the scene learns of the window's surface once it is open.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceInfo {
    pub format: wgpu::TextureFormat,
    /// The adapter's kind (a CPU one is a software rasteriser).
    pub device_type: wgpu::DeviceType,
    /// Whether frames can be copied into the surface's textures.
    pub writable: bool,
}

/// Makes the scene once the device and the surface are known.
pub type SceneFactory =
    Box<dyn FnOnce(&wgpu::Device, &wgpu::Queue, SurfaceInfo) -> Result<Box<dyn Scene>, String>>;

/// What the window plays.
pub struct Show {
    pub clock: Box<dyn Clock>,
    /// The articulatory parameters at a time.
    pub params: Box<dyn Fn(f64) -> Params>,
    /// The non-articulatory channels at a time.
    pub pose: Box<dyn Fn(f64) -> Pose>,
    pub phones: Vec<TimedPhone>,
    /// Kept alive while the window is open (dropping it stops the sound).
    pub audio: Option<AudioOutput>,
}

/// How the window runs.
#[derive(Clone, Debug)]
pub struct WindowOptions {
    pub title: String,
    pub size: (u32, u32),
    /// Stop after this many presented frames.
    pub frames: Option<u64>,
    /// Save the last presented frame here.
    pub screenshot: Option<PathBuf>,
    /// Print the frame rate and frame times once a second while playing.
    pub stats: bool,
}

/// What happened in the window.
#[derive(Clone, Debug, Default)]
pub struct PlayReport {
    pub frames: u64,
    /// Mean time between presented frames, ms (after the first 3 frames).
    pub mean_interval_ms: f64,
    /// Median, 95th and 99th percentiles and maximum of the time between presented frames, ms
    /// (after the first 3 frames).
    pub interval_percentiles_ms: [f64; 4],
    /// Mean time to acquire, draw and present a frame, ms (after the first 3 frames).
    pub mean_render_ms: f64,
    /// Of which waiting for the surface texture (the display's pace under Fifo), ms.
    pub mean_acquire_ms: f64,
    pub present_mode: String,
    pub adapter: String,
    pub size: (u32, u32),
    /// The saved screenshot and the animation time it shows.
    pub screenshot: Option<(PathBuf, f64)>,
    /// How the screenshot was taken: the surface texture itself, or the same frame offscreen.
    pub screenshot_source: &'static str,
    /// The sound: callbacks, frames delivered, the last output latency the host reported (s)
    /// and the underruns it reported.
    pub audio: Option<(u64, u64, f64, u64)>,
}

/// What can go wrong in the window.
#[derive(Debug, thiserror::Error)]
pub enum WindowError {
    #[error("there is no display ({0}): use `talkinghead render SCRIPT -o OUT.mp4` for a video, or run the window under `xvfb-run -a talkinghead play ...`")]
    NoDisplay(String),
    #[error("cannot open the window: {0}")]
    Window(String),
    #[error("no GPU for the window: {0}")]
    Gpu(String),
    #[error("cannot make the scene: {0}")]
    Scene(String),
    #[error("cannot save the screenshot {path}: {message}")]
    Screenshot { path: PathBuf, message: String },
}

/// The help shown by `H` and `play --help`.
pub const CONTROLS: &str =
    "Controls: space pause/resume, Left/Right seek 1 s (Shift: 0.1 s), L loop on/off, R restart,
drag with the left button to orbit, wheel to zoom, 1/2/3 front/profile/three-quarter view,
H this help, Esc quit.";

/// Chooses the present mode: Fifo (paced by the display, never tears) when offered, else the
/// relaxed or mailbox variants, else whatever the surface offers. On lavapipe the default config
/// picks Immediate, hence the explicit choice.
pub fn choose_present_mode(offered: &[wgpu::PresentMode]) -> wgpu::PresentMode {
    use wgpu::PresentMode::*;
    for m in [Fifo, FifoRelaxed, Mailbox, Immediate] {
        if offered.contains(&m) {
            return m;
        }
    }
    offered.first().copied().unwrap_or(Fifo)
}

/// Fails with [`WindowError::NoDisplay`] when there is no X11 or Wayland display to open a window on.
pub fn check_display() -> Result<(), WindowError> {
    if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
        return Err(WindowError::NoDisplay(
            "neither DISPLAY nor WAYLAND_DISPLAY is set".into(),
        ));
    }
    Ok(())
}

/// Opens the window and plays until Esc, the window is closed, or `frames` frames are presented.
pub fn run(
    show: Show,
    scene: SceneFactory,
    opts: WindowOptions,
) -> Result<PlayReport, WindowError> {
    if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
        return Err(WindowError::NoDisplay(
            "neither DISPLAY nor WAYLAND_DISPLAY is set".into(),
        ));
    }
    let event_loop = EventLoop::new().map_err(|e| WindowError::NoDisplay(e.to_string()))?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = App {
        show,
        opts,
        scene_factory: Some(scene),
        gpu: None,
        error: None,
        camera: CameraControl::default(),
        dragging: false,
        last_cursor: None,
        shift: false,
        report: PlayReport::default(),
        last_present: None,
        intervals: Vec::new(),
        renders: Vec::new(),
        acquires: Vec::new(),
        last_title: String::new(),
        last_stats: None,
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| WindowError::Window(e.to_string()))?;
    if let Some(e) = app.error.take() {
        return Err(e);
    }
    app.report.mean_interval_ms = mean(settled(&app.intervals));
    app.report.interval_percentiles_ms = percentiles(settled(&app.intervals));
    app.report.mean_render_ms = mean(settled(&app.renders));
    if let Some(out) = app.show.audio.as_ref() {
        use std::sync::atomic::Ordering;
        app.report.audio = Some((
            out.shared.callbacks.load(Ordering::SeqCst),
            out.shared.frames_played.load(Ordering::SeqCst),
            out.shared.latency(),
            out.shared.underruns.load(Ordering::SeqCst),
        ));
    }
    app.report.mean_acquire_ms = mean(settled(&app.acquires));
    Ok(app.report)
}

struct Gpu {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    scene: Box<dyn Scene>,
    capture: Option<Capture>,
    /// Where a CPU scene's frames go straight to the window (X11 shared memory), bypassing the
    /// GPU's swapchain and its copies; None: through the surface.
    pixels: Option<Pixels>,
}

/// A window's pixels written by the CPU (softbuffer).
struct Pixels {
    surface: softbuffer::Surface<Arc<Window>, Arc<Window>>,
    size: (u32, u32),
    /// The state of the last frame shown, for `--screenshot` (which reads the window back).
    last: Option<FrameState>,
}

/// Where the last presented frame is kept for `--screenshot`.
struct Capture {
    /// Copy the surface texture itself (it was configured with COPY_SRC); else draw the frame
    /// again into `offscreen`.
    from_surface: bool,
    offscreen: Option<wgpu::Texture>,
    buffer: wgpu::Buffer,
    size: (u32, u32),
    padded_row: u32,
    time: f64,
    frame: Option<FrameState>,
}

impl Capture {
    fn new(device: &wgpu::Device, config: &wgpu::SurfaceConfiguration, from_surface: bool) -> Self {
        let padded_row = (config.width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("screenshot readback"),
            size: padded_row as u64 * config.height as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let offscreen = (!from_surface).then(|| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some("screenshot offscreen"),
                size: wgpu::Extent3d {
                    width: config.width,
                    height: config.height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: config.format,
                // Drawn by the GPU's passes or copied into by the CPU renderer.
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                    | wgpu::TextureUsages::COPY_SRC
                    | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            })
        });
        Capture {
            from_surface,
            offscreen,
            buffer,
            size: (config.width, config.height),
            padded_row,
            time: 0.0,
            frame: None,
        }
    }

    fn copy(&self, encoder: &mut wgpu::CommandEncoder, texture: &wgpu::Texture) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.size.1),
                },
            },
            wgpu::Extent3d {
                width: self.size.0,
                height: self.size.1,
                depth_or_array_layers: 1,
            },
        );
    }
}

struct App {
    show: Show,
    opts: WindowOptions,
    scene_factory: Option<SceneFactory>,
    gpu: Option<Gpu>,
    error: Option<WindowError>,
    camera: CameraControl,
    dragging: bool,
    last_cursor: Option<(f64, f64)>,
    shift: bool,
    report: PlayReport,
    last_present: Option<Instant>,
    intervals: Vec<f64>,
    renders: Vec<f64>,
    acquires: Vec<f64>,
    last_title: String,
    /// When the last `--stats` line was printed, and how many frames had been presented then.
    last_stats: Option<(Instant, usize)>,
}

impl App {
    fn fail(&mut self, event_loop: &ActiveEventLoop, e: WindowError) {
        self.error = Some(e);
        event_loop.exit();
    }

    fn init_gpu(&mut self, event_loop: &ActiveEventLoop) -> Result<(), WindowError> {
        let attrs = Window::default_attributes()
            .with_title(self.opts.title.clone())
            .with_inner_size(PhysicalSize::new(self.opts.size.0, self.opts.size.1));
        let window = Arc::new(
            event_loop
                .create_window(attrs)
                .map_err(|e| WindowError::Window(e.to_string()))?,
        );
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(
                Box::new(event_loop.owned_display_handle()),
            ));
        let surface = instance
            .create_surface(window.clone())
            .map_err(|e| WindowError::Gpu(e.to_string()))?;
        let ctx = GpuContext::from_instance(instance, AdapterChoice::from_env(), Some(&surface))
            .map_err(|e| WindowError::Gpu(e.to_string()))?;
        self.report.adapter = ctx.adapter_description();
        let GpuContext {
            adapter,
            device,
            queue,
            ..
        } = ctx;
        let size = window.inner_size();
        let (w, h) = (size.width.max(1), size.height.max(1));
        let caps = surface.get_capabilities(&adapter);
        let mut config = surface.get_default_config(&adapter, w, h).ok_or_else(|| {
            WindowError::Gpu("the surface is not supported by the adapter".into())
        })?;
        config.present_mode = choose_present_mode(&caps.present_modes);
        let writable = caps.usages.contains(wgpu::TextureUsages::COPY_DST);
        if writable {
            config.usage |= wgpu::TextureUsages::COPY_DST;
        }
        let device_type = adapter.get_info().device_type;
        let from_surface = caps.usages.contains(wgpu::TextureUsages::COPY_SRC);
        if self.opts.screenshot.is_some() && from_surface {
            config.usage |= wgpu::TextureUsages::COPY_SRC;
        }
        self.report.size = (config.width, config.height);
        let factory = self
            .scene_factory
            .take()
            .ok_or_else(|| WindowError::Scene("the scene was already made".into()))?;
        let info = SurfaceInfo {
            format: config.format,
            device_type,
            writable,
        };
        let scene = factory(&device, &queue, info).map_err(WindowError::Scene)?;
        let pixels = pixel_window(&window, &*scene);
        // The surface (and a screenshot's copy of it) only where frames go through it.
        let capture = if pixels.is_some() {
            self.report.present_mode = "pixels (the CPU's frames shown without the GPU)".into();
            self.report.screenshot_source = "window, read back from the window system";
            None
        } else {
            surface.configure(&device, &config);
            self.report.present_mode = format!("{:?}", config.present_mode);
            self.report.screenshot_source = if from_surface { "surface" } else { "offscreen" };
            self.opts
                .screenshot
                .is_some()
                .then(|| Capture::new(&device, &config, from_surface))
        };
        log::info!(
            "window: {} on {}, present mode {:?}, format {:?}",
            config.width,
            self.report.adapter,
            config.present_mode,
            config.format
        );
        self.gpu = Some(Gpu {
            window,
            surface,
            device,
            queue,
            config,
            scene,
            capture,
            pixels,
        });
        Ok(())
    }

    fn resize(&mut self, size: PhysicalSize<u32>) {
        let Some(gpu) = self.gpu.as_mut() else { return };
        if size.width == 0 || size.height == 0 {
            return;
        }
        gpu.config.width = size.width;
        gpu.config.height = size.height;
        if gpu.pixels.is_some() {
            // The pixels follow the window's size at each frame.
            self.report.size = (size.width, size.height);
            return;
        }
        gpu.surface.configure(&gpu.device, &gpu.config);
        if let Some(c) = gpu.capture.as_ref() {
            gpu.capture = Some(Capture::new(&gpu.device, &gpu.config, c.from_surface));
        }
        self.report.size = (size.width, size.height);
    }

    fn update_title(&mut self, t: f64) {
        let Some(gpu) = self.gpu.as_ref() else { return };
        let clock = &self.show.clock;
        let phone = phone_at(&self.show.phones, t).map_or("", |p| p.phone.as_str());
        let mut title = format!(
            "{} — {:5.2} / {:.2} s  [{}]",
            self.opts.title,
            t,
            clock.duration(),
            phone
        );
        if clock.is_paused() {
            title.push_str("  paused");
        }
        if clock.is_looping() {
            title.push_str("  loop");
        }
        if title != self.last_title {
            gpu.window.set_title(&title);
            self.last_title = title;
        }
    }

    fn redraw(&mut self, event_loop: &ActiveEventLoop) {
        let started = Instant::now();
        if self.gpu.as_ref().is_some_and(|g| g.pixels.is_some()) {
            return self.redraw_pixels(event_loop, started);
        }
        let Some(gpu) = self.gpu.as_mut() else { return };
        let texture = match gpu.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Timeout | wgpu::CurrentSurfaceTexture::Occluded => return,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                gpu.surface.configure(&gpu.device, &gpu.config);
                return;
            }
            #[allow(unreachable_patterns)]
            other => {
                log::warn!("surface texture: {other:?}");
                return;
            }
        };
        // The time is read once the texture is ours: acquiring may wait for the display (Fifo),
        // and the frame should show the time nearest to when it is presented.
        let acquired = Instant::now();
        let behind = gpu.scene.frames_behind();
        let frame = self.next_frame(behind);
        let Some(gpu) = self.gpu.as_mut() else { return };
        let view = texture
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        let size = (gpu.config.width, gpu.config.height);
        let target = DrawTarget {
            device: &gpu.device,
            queue: &gpu.queue,
            view: &view,
            size,
        };
        let frame = gpu.scene.render(&target, &frame);
        let time = frame.time;
        if let Some(cap) = gpu.capture.as_mut() {
            let mut enc = gpu
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("screenshot copy"),
                });
            if cap.from_surface {
                cap.copy(&mut enc, &texture.texture);
            }
            gpu.queue.submit([enc.finish()]);
            cap.time = time;
            cap.frame = Some(frame);
        }
        gpu.queue.present(texture);
        self.presented(event_loop, started, acquired, time);
    }

    /// What the next frame shows. A scene that draws `behind` frames late is asked for the
    /// time when its frame will be seen.
    fn next_frame(&self, behind: u32) -> FrameState {
        let lead = if behind == 0 {
            0.0
        } else {
            let recent = &self.intervals[self.intervals.len().saturating_sub(30)..];
            behind as f64 * mean(recent) / 1e3
        };
        let time = time_ahead(self.show.clock.as_ref(), lead);
        FrameState {
            time,
            params: (self.show.params)(time),
            pose: (self.show.pose)(time),
            camera: self.camera,
        }
    }

    /// A CPU scene's frame written into the window's pixels.
    fn redraw_pixels(&mut self, event_loop: &ActiveEventLoop, started: Instant) {
        let frame = match self.gpu.as_ref() {
            Some(gpu) => self.next_frame(gpu.scene.frames_behind()),
            None => return,
        };
        let Some(gpu) = self.gpu.as_mut() else { return };
        let Some(px) = gpu.pixels.as_mut() else {
            return;
        };
        let inner = gpu.window.inner_size();
        let size = (inner.width.max(1), inner.height.max(1));
        let Some((shown, img, bgra)) = gpu.scene.cpu_frame(size, &frame) else {
            return;
        };
        if let Err(e) = px.show(size, &img, bgra) {
            let e = WindowError::Window(format!("showing a frame: {e}"));
            return self.fail(event_loop, e);
        }
        px.last = Some(shown);
        gpu.scene.give_back(img);
        self.report.size = size;
        self.presented(event_loop, started, started, shown.time);
    }

    /// A frame showing `time` was presented: its times, the stats and the title.
    fn presented(
        &mut self,
        event_loop: &ActiveEventLoop,
        started: Instant,
        acquired: Instant,
        time: f64,
    ) {
        let now = Instant::now();
        self.renders
            .push(now.duration_since(started).as_secs_f64() * 1e3);
        self.acquires
            .push(acquired.duration_since(started).as_secs_f64() * 1e3);
        if let Some(prev) = self.last_present {
            self.intervals
                .push(now.duration_since(prev).as_secs_f64() * 1e3);
        }
        self.last_present = Some(now);
        self.report.frames += 1;
        if self.opts.stats {
            self.print_stats(now, time);
        }
        self.update_title(time);
        if self.opts.frames.is_some_and(|n| self.report.frames >= n) {
            event_loop.exit();
        }
    }

    /// One line a second: frames presented in the last second and their times.
    fn print_stats(&mut self, now: Instant, time: f64) {
        let (since, first) = *self.last_stats.get_or_insert((now, self.intervals.len()));
        let elapsed = now.duration_since(since).as_secs_f64();
        if elapsed < 1.0 {
            return;
        }
        let n = self.intervals.len() - first;
        let recent = |v: &[f64]| {
            let tail = &v[v.len().saturating_sub(n)..];
            tail.iter().sum::<f64>() / tail.len().max(1) as f64
        };
        let [p50, _, p99, max] = percentiles(&self.intervals[first..]);
        println!(
            "stats: t = {time:.2} s, {:.1} frames/s, frame interval median {p50:.2} ms, p99 {p99:.2} ms, max {max:.2} ms; acquire+draw+present {:.2} ms (acquire {:.2} ms)",
            n as f64 / elapsed,
            recent(&self.renders),
            recent(&self.acquires),
        );
        self.last_stats = Some((now, self.intervals.len()));
    }

    fn save_screenshot(&mut self) -> Result<(), WindowError> {
        let (Some(path), Some(gpu)) = (self.opts.screenshot.clone(), self.gpu.as_mut()) else {
            return Ok(());
        };
        if let Some(px) = gpu.pixels.as_mut() {
            let fail = |message: String| WindowError::Screenshot {
                path: path.clone(),
                message,
            };
            let frame = px
                .last
                .ok_or_else(|| fail("no frame was presented".into()))?;
            // What the window shows, read back from the window system.
            let words = px
                .surface
                .fetch()
                .map_err(|e| fail(format!("reading the window back: {e}")))?;
            let (w, h) = px.size;
            let bytes = words
                .iter()
                .flat_map(|&v| [(v >> 16) as u8, (v >> 8) as u8, v as u8, 255])
                .collect();
            let img = image::RgbaImage::from_raw(w, h, bytes).ok_or_else(|| {
                fail(format!(
                    "the window gave {} pixels for {w}x{h}",
                    words.len()
                ))
            })?;
            img.save(&path).map_err(|e| fail(e.to_string()))?;
            self.report.screenshot = Some((path, frame.time));
            return Ok(());
        }
        let Some(cap) = gpu.capture.as_mut() else {
            return Ok(());
        };
        let Some(frame) = cap.frame else {
            return Err(WindowError::Screenshot {
                path,
                message: "no frame was presented".into(),
            });
        };
        if let Some(tex) = cap.offscreen.as_ref() {
            // The surface cannot be copied: draw the same frame offscreen.
            let view = tex.create_view(&wgpu::TextureViewDescriptor::default());
            let target = DrawTarget {
                device: &gpu.device,
                queue: &gpu.queue,
                view: &view,
                size: cap.size,
            };
            gpu.scene.render_now(&target, &frame);
            let mut enc = gpu
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("screenshot copy"),
                });
            cap.copy(&mut enc, tex);
            gpu.queue.submit([enc.finish()]);
        }
        let img = read_back(&gpu.device, cap, gpu.config.format).map_err(|message| {
            WindowError::Screenshot {
                path: path.clone(),
                message,
            }
        })?;
        img.save(&path).map_err(|e| WindowError::Screenshot {
            path: path.clone(),
            message: e.to_string(),
        })?;
        self.report.screenshot = Some((path, cap.time));
        Ok(())
    }

    fn key(&mut self, event_loop: &ActiveEventLoop, key: &Key) {
        let clock = &mut self.show.clock;
        let step = if self.shift { 0.1 } else { 1.0 };
        match key {
            Key::Named(NamedKey::Escape) => event_loop.exit(),
            Key::Named(NamedKey::Space) => {
                let p = clock.is_paused();
                clock.set_paused(!p);
            }
            Key::Named(NamedKey::ArrowLeft) => {
                let t = clock.now();
                clock.seek((t - step).max(0.0));
            }
            Key::Named(NamedKey::ArrowRight) => {
                let t = clock.now();
                clock.seek(t + step);
            }
            Key::Character(c) => match c.to_lowercase().as_str() {
                "l" => {
                    let l = clock.is_looping();
                    clock.set_looping(!l);
                }
                "r" => clock.seek(0.0),
                "h" => println!("{CONTROLS}"),
                "1" => self.set_view(View::Front),
                "2" => self.set_view(View::Profile),
                "3" => self.set_view(View::ThreeQuarter),
                _ => {}
            },
            _ => {}
        }
    }

    fn set_view(&mut self, view: View) {
        self.camera = CameraControl {
            view,
            ..CameraControl::default()
        };
    }
}

/// A window that shows a CPU scene's frames without the GPU, when the scene draws on the CPU
/// and the window system takes pixels (softbuffer: X11, through shared memory where the server
/// offers it). None: frames go through the surface (also when `TALKINGHEAD_PRESENT=surface`).
/// Written straight into the window, a frame skips the copies into the surface's texture and the
/// driver's own to the window.
fn pixel_window(window: &Arc<Window>, scene: &dyn Scene) -> Option<Pixels> {
    if !scene.draws_on_cpu() || std::env::var("TALKINGHEAD_PRESENT").as_deref() == Ok("surface") {
        return None;
    }
    let surface = softbuffer::Context::new(window.clone())
        .and_then(|context| softbuffer::Surface::new(&context, window.clone()));
    match surface {
        Ok(surface) => Some(Pixels {
            surface,
            size: (0, 0),
            last: None,
        }),
        Err(e) => {
            log::info!("the window takes no pixels from the CPU ({e}): frames go through the GPU's surface");
            None
        }
    }
}

impl Pixels {
    /// Writes `img` (sRGB, blue first when `bgra`) into the window at `size` and shows it.
    fn show(
        &mut self,
        size: (u32, u32),
        img: &image::RgbaImage,
        bgra: bool,
    ) -> Result<(), softbuffer::SoftBufferError> {
        if self.size != size {
            let (Some(w), Some(h)) = (
                std::num::NonZeroU32::new(size.0),
                std::num::NonZeroU32::new(size.1),
            ) else {
                return Ok(());
            };
            self.surface.resize(w, h)?;
            self.size = size;
        }
        let mut buffer = self.surface.buffer_mut()?;
        // softbuffer's pixels are 0x00RRGGBB words.
        let (r, b) = if bgra { (2, 0) } else { (0, 2) };
        for (out, px) in buffer.iter_mut().zip(img.chunks_exact(4)) {
            *out = (px[r] as u32) << 16 | (px[1] as u32) << 8 | px[b] as u32;
        }
        buffer.present()
    }
}

/// A run's values after its first 3 frames (the start-up's), unless it has no more than that.
fn settled(v: &[f64]) -> &[f64] {
    if v.len() > 3 {
        &v[3..]
    } else {
        v
    }
}

/// The mean; 0 for no values.
fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Median, 95th and 99th percentiles and maximum (nearest rank); zeros for no values.
fn percentiles(v: &[f64]) -> [f64; 4] {
    if v.is_empty() {
        return [0.0; 4];
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let at = |q: f64| s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
    [at(0.5), at(0.95), at(0.99), s[s.len() - 1]]
}

/// Maps the readback buffer and returns it as RGBA (surfaces are often BGRA).
fn read_back(
    device: &wgpu::Device,
    cap: &Capture,
    format: wgpu::TextureFormat,
) -> Result<image::RgbaImage, String> {
    let slice = cap.buffer.slice(..);
    slice.map_async(wgpu::MapMode::Read, |_| {});
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| e.to_string())?;
    let (w, h) = cap.size;
    let bgra = matches!(
        format,
        wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
    );
    let mut pixels = Vec::with_capacity((w * h * 4) as usize);
    {
        let data = slice.get_mapped_range().map_err(|e| e.to_string())?;
        for row in 0..h as usize {
            let start = row * cap.padded_row as usize;
            let line = &data[start..start + (w * 4) as usize];
            for px in line.chunks_exact(4) {
                if bgra {
                    pixels.extend_from_slice(&[px[2], px[1], px[0], 255]);
                } else {
                    pixels.extend_from_slice(&[px[0], px[1], px[2], 255]);
                }
            }
        }
    }
    cap.buffer.unmap();
    image::RgbaImage::from_raw(w, h, pixels).ok_or_else(|| "readback size mismatch".to_string())
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gpu.is_some() {
            return;
        }
        if let Err(e) = self.init_gpu(event_loop) {
            self.fail(event_loop, e);
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => self.resize(size),
            WindowEvent::RedrawRequested => self.redraw(event_loop),
            WindowEvent::ModifiersChanged(m) => self.shift = m.state().shift_key(),
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                self.key(event_loop, &event.logical_key)
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => {
                self.dragging = state == ElementState::Pressed;
                if !self.dragging {
                    self.last_cursor = None;
                }
            }
            WindowEvent::CursorMoved { position, .. } if self.dragging => {
                if let Some((x, y)) = self.last_cursor {
                    let (dx, dy) = ((position.x - x) as f32, (position.y - y) as f32);
                    self.camera.yaw += dx * 0.01;
                    self.camera.pitch = (self.camera.pitch + dy * 0.01).clamp(-1.4, 1.4);
                }
                self.last_cursor = Some((position.x, position.y));
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                self.camera.zoom = (self.camera.zoom * 1.1f32.powf(lines)).clamp(0.25, 8.0);
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _event_loop: &ActiveEventLoop) {
        if let Some(gpu) = self.gpu.as_ref() {
            gpu.window.request_redraw();
        }
    }

    fn exiting(&mut self, _event_loop: &ActiveEventLoop) {
        if self.error.is_none() {
            if let Err(e) = self.save_screenshot() {
                self.error = Some(e);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clock that reads `t`.
    struct Stopped {
        t: f64,
        paused: bool,
        looping: bool,
    }

    impl Clock for Stopped {
        fn now(&self) -> f64 {
            self.t
        }
        fn set_paused(&mut self, paused: bool) {
            self.paused = paused;
        }
        fn is_paused(&self) -> bool {
            self.paused
        }
        fn seek(&mut self, t: f64) {
            self.t = t;
        }
        fn set_looping(&mut self, looping: bool) {
            self.looping = looping;
        }
        fn is_looping(&self) -> bool {
            self.looping
        }
        fn duration(&self) -> f64 {
            2.0
        }
        fn describe(&self) -> String {
            "stopped".into()
        }
    }

    #[test]
    fn the_time_ahead_stops_with_the_clock_and_wraps_when_it_loops() {
        let mut c = Stopped {
            t: 1.0,
            paused: false,
            looping: false,
        };
        assert_eq!(time_ahead(&c, 0.0), 1.0);
        assert!((time_ahead(&c, 0.25) - 1.25).abs() < 1e-12);
        c.t = 1.9;
        assert_eq!(time_ahead(&c, 0.25), 2.0, "the end holds");
        c.looping = true;
        assert!(
            (time_ahead(&c, 0.25) - 0.15).abs() < 1e-12,
            "from the start"
        );
        c.paused = true;
        assert_eq!(time_ahead(&c, 0.25), 1.9, "a paused clock stays");
    }

    #[test]
    fn percentiles_by_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentiles(&v), [50.0, 95.0, 99.0, 100.0]);
        assert_eq!(percentiles(&[3.0]), [3.0; 4]);
        assert_eq!(percentiles(&[]), [0.0; 4]);
    }

    #[test]
    fn present_mode_prefers_fifo_and_falls_back() {
        use wgpu::PresentMode::*;
        assert_eq!(choose_present_mode(&[Immediate, Fifo, Mailbox]), Fifo);
        assert_eq!(choose_present_mode(&[Immediate, Mailbox]), Mailbox);
        assert_eq!(choose_present_mode(&[Immediate]), Immediate);
        assert_eq!(choose_present_mode(&[]), Fifo);
    }
}
