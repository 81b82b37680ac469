//! Offscreen rendering: an sRGB texture to draw into and its readback (rows padded to 256 bytes
//! on the GPU, unpadded into an [`image::RgbaImage`]), and [`FrameRenderer`], which keeps every
//! GPU resource across frames so that a batch of frames costs one draw and one readback each.

use image::RgbaImage;

use super::camera::{Camera, View};
use super::context::{ContextError, GpuContext};
use super::scene::{Antialias, FrameParams, HeadRenderer};
use super::soft::{SoftRenderer, SoftTimes};
use super::units::FaceUnits;
use crate::channels::Pose;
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

/// How many frames [`FrameRenderer::push`] keeps in flight by default: while one is read back,
/// the next is drawn.
pub const PIPELINE_DEPTH: usize = 3;

/// Bytes reserved after the pixels in each readback buffer for the frame's four timestamps
/// (a whole resolve-alignment block).
const TIMESTAMP_BYTES: u64 = wgpu::QUERY_RESOLVE_BUFFER_ALIGNMENT;

/// One readback buffer of the ring, and where its frame stands.
struct Slot {
    buffer: wgpu::Buffer,
    /// Set by the map callback: 0 pending, 1 mapped, 2 failed.
    mapped: std::sync::Arc<std::sync::atomic::AtomicU8>,
    submission: Option<wgpu::SubmissionIndex>,
}

/// A texture to render into and a ring of buffers to read it back through, so that a frame can
/// be drawn while the previous ones are still being copied out.
pub struct Offscreen {
    pub width: u32,
    pub height: u32,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    slots: Vec<Slot>,
    padded_row: u32,
}

impl Offscreen {
    /// An offscreen target with [`PIPELINE_DEPTH`] readback buffers.
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Result<Offscreen, RenderError> {
        Self::with_depth(ctx, width, height, PIPELINE_DEPTH)
    }

    /// An offscreen target with `depth` (at least 1) readback buffers.
    pub fn with_depth(
        ctx: &GpuContext,
        width: u32,
        height: u32,
        depth: usize,
    ) -> Result<Offscreen, RenderError> {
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
        let slots = (0..depth.max(1))
            .map(|_| Slot {
                buffer: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("offscreen readback"),
                    size: padded_row as u64 * height as u64 + TIMESTAMP_BYTES,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                }),
                mapped: Default::default(),
                submission: None,
            })
            .collect();
        Ok(Offscreen {
            width,
            height,
            texture,
            view,
            slots,
            padded_row,
        })
    }

    /// The view to pass to [`HeadRenderer::render`].
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// How many readback buffers the ring has.
    pub fn depth(&self) -> usize {
        self.slots.len()
    }

    fn pixel_bytes(&self) -> u64 {
        self.padded_row as u64 * self.height as u64
    }

    /// Records the copy of the texture into readback buffer `slot`.
    fn encode_copy(&self, encoder: &mut wgpu::CommandEncoder, slot: usize) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.slots[slot].buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            self.texture.size(),
        );
    }

    /// Starts mapping buffer `slot` once `submission` is done.
    fn start_map(&mut self, slot: usize, submission: wgpu::SubmissionIndex) {
        use std::sync::atomic::Ordering;
        let s = &mut self.slots[slot];
        s.mapped.store(0, Ordering::SeqCst);
        let flag = s.mapped.clone();
        s.buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            flag.store(if r.is_ok() { 1 } else { 2 }, Ordering::SeqCst);
        });
        s.submission = Some(submission);
    }

    /// Waits for buffer `slot`, copies its pixels out (and its timestamps, when `ticks` asks)
    /// and unmaps it. Returns the image, the seconds spent waiting for the device and those spent
    /// copying.
    fn finish_map(
        &mut self,
        device: &wgpu::Device,
        slot: usize,
        ticks: Option<&mut [u64; 4]>,
    ) -> (RgbaImage, f64, f64) {
        use std::sync::atomic::Ordering;
        let t0 = std::time::Instant::now();
        let submission = self.slots[slot].submission.take();
        while self.slots[slot].mapped.load(Ordering::SeqCst) == 0 {
            device
                .poll(wgpu::PollType::Wait {
                    submission_index: submission.clone(),
                    timeout: None,
                })
                .expect("the GPU device was lost while waiting for a readback");
        }
        let waited = t0.elapsed().as_secs_f64();
        let s = &self.slots[slot];
        assert_eq!(
            s.mapped.load(Ordering::SeqCst),
            1,
            "the GPU could not map the readback buffer"
        );
        let row = 4 * self.width as usize;
        let padded = self.padded_row as usize;
        let pixel_bytes = self.pixel_bytes() as usize;
        let mut pixels = vec![0u8; row * self.height as usize];
        {
            let data = s
                .buffer
                .slice(..)
                .get_mapped_range()
                .expect("the mapped readback range");
            if padded == row {
                pixels.copy_from_slice(&data[..pixel_bytes]);
            } else {
                for (dst, src) in pixels
                    .chunks_exact_mut(row)
                    .zip(data[..pixel_bytes].chunks_exact(padded))
                {
                    dst.copy_from_slice(&src[..row]);
                }
            }
            if let Some(t) = ticks {
                let raw = &data[pixel_bytes..pixel_bytes + 32];
                for (k, v) in t.iter_mut().enumerate() {
                    *v = u64::from_le_bytes(raw[8 * k..8 * k + 8].try_into().expect("8 bytes"));
                }
            }
        }
        s.buffer.unmap();
        let img = RgbaImage::from_raw(self.width, self.height, pixels)
            .expect("the readback holds width × height pixels");
        (img, waited, t0.elapsed().as_secs_f64() - waited)
    }

    /// Copies the texture out (after the frame's work) as an image.
    pub fn read(&mut self, ctx: &GpuContext) -> RgbaImage {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        self.encode_copy(&mut encoder, 0);
        let submission = ctx.queue.submit([encoder.finish()]);
        self.start_map(0, submission);
        self.finish_map(&ctx.device, 0, None).0
    }
}

/// Where the time of the frames rendered so far went, summed over them (seconds).
///
/// On a software adapter (lavapipe) the device is the CPU, so `wait` is the part of the device's
/// work the calling thread did not overlap with anything else.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    pub frames: u64,
    /// Writing the uniforms, recording and submitting the frame's commands (calling thread).
    pub submit: f64,
    /// Waiting for the device to finish a frame (calling thread).
    pub wait: f64,
    /// Copying the mapped pixels into the image (calling thread).
    pub readback: f64,
    /// Device time of the deformation pass, from timestamp queries (None without them).
    pub deform: Option<f64>,
    /// Device time of the face pass: raster, shading and MSAA resolve (None without queries).
    pub draw: Option<f64>,
    /// With the CPU renderer ([`Raster::Cpu`]) its stages instead; the GPU's figures above
    /// are then zero or None.
    pub cpu: Option<SoftTimes>,
}

impl StageTimes {
    /// The time spent since `earlier` (an earlier reading of the same renderer).
    pub fn since(&self, earlier: &StageTimes) -> StageTimes {
        let d = |a: Option<f64>, b: Option<f64>| a.map(|a| a - b.unwrap_or(0.0));
        StageTimes {
            frames: self.frames - earlier.frames,
            submit: self.submit - earlier.submit,
            wait: self.wait - earlier.wait,
            readback: self.readback - earlier.readback,
            deform: d(self.deform, earlier.deform),
            draw: d(self.draw, earlier.draw),
            cpu: self.cpu.map(|c| c.since(&earlier.cpu.unwrap_or_default())),
        }
    }

    /// The figures in milliseconds per frame, for reports.
    pub fn per_frame_ms(&self) -> String {
        let n = self.frames.max(1) as f64;
        let ms = |s: f64| s * 1e3 / n;
        if let Some(c) = &self.cpu {
            return format!(
                "CPU renderer: deform {:.2} ms, visibility {:.2} ms, shading {:.2} ms, antialiasing {:.2} ms, per frame over {} frames",
                ms(c.deform),
                ms(c.visible),
                ms(c.shade),
                ms(c.antialias),
                self.frames
            );
        }
        let gpu = match (self.deform, self.draw) {
            (Some(d), Some(r)) => {
                format!("deform {:.2} ms, draw {:.2} ms (device), ", ms(d), ms(r))
            }
            _ => String::new(),
        };
        format!(
            "{gpu}submit {:.2} ms, wait {:.2} ms, readback {:.2} ms (calling thread), per frame over {} frames",
            ms(self.submit),
            ms(self.wait),
            ms(self.readback),
            self.frames
        )
    }
}

/// Timestamp queries for the passes of the frames in flight (four per readback buffer).
struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    /// Nanoseconds per tick.
    period: f64,
}

/// Which renderer draws the frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Raster {
    /// The CPU renderer where the GPU is a software one (lavapipe, llvmpipe), the GPU
    /// elsewhere.
    #[default]
    Auto,
    /// The wgpu passes, on whatever adapter was chosen.
    Gpu,
    /// The CPU renderer: the same image, drawn on the CPU's threads.
    Cpu,
}

impl Raster {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Raster::Auto => "auto",
            Raster::Gpu => "gpu",
            Raster::Cpu => "cpu",
        }
    }

    /// `Gpu` or `Cpu`: what `Auto` means on `ctx`'s adapter.
    pub fn resolve(self, ctx: &GpuContext) -> Raster {
        match self {
            Raster::Auto if ctx.adapter.get_info().device_type == wgpu::DeviceType::Cpu => {
                Raster::Cpu
            }
            Raster::Auto => Raster::Gpu,
            other => other,
        }
    }
}

/// The renderer the offscreen renderers of this process use unless told otherwise
/// (`--raster`; [`Raster::Auto`] at first).
static DEFAULT_RASTER: std::sync::Mutex<Raster> = std::sync::Mutex::new(Raster::Auto);

/// Sets the renderer that [`FrameRenderer`]s made from now on use.
pub fn set_default_raster(raster: Raster) {
    *DEFAULT_RASTER.lock().unwrap_or_else(|e| e.into_inner()) = raster;
}

/// The renderer that new [`FrameRenderer`]s use.
pub fn default_raster() -> Raster {
    *DEFAULT_RASTER.lock().unwrap_or_else(|e| e.into_inner())
}

/// Everything needed to render frames of one clone offscreen, created once.
pub struct FrameRenderer {
    pub ctx: GpuContext,
    /// The GPU's passes; built on first use when the CPU renderer draws (see
    /// [`FrameRenderer::gpu`]): on a software adapter building them takes a third of a
    /// frame command's start.
    renderer: Option<HeadRenderer>,
    /// What the GPU's passes are built from while they are not: the clone and the channel
    /// Face Units that poses move.
    deferred: Option<Box<(SpeakerClone, Option<FaceUnits>)>>,
    /// The texture-blend matrix set since, for passes built later.
    blend: Option<[[f64; 7]; 3]>,
    /// The CPU renderer, when it may draw the frames instead of `renderer`, and its frames
    /// not yet taken.
    soft: Option<SoftRenderer>,
    /// What was asked for, and the antialiasing: with [`Raster::Auto`] 4× MSAA goes to the
    /// GPU's passes, since the CPU renderer's four samples are each shaded (supersampling).
    requested: Raster,
    antialias: Antialias,
    soft_frames: std::collections::VecDeque<RgbaImage>,
    pub offscreen: Offscreen,
    pub camera: Camera,
    /// Linear RGBA.
    pub background: [f32; 4],
    /// Readback slots of the frames in flight, oldest first.
    in_flight: std::collections::VecDeque<usize>,
    next_slot: usize,
    timestamps: Option<Timestamps>,
    times: StageTimes,
}

/// `renderer`, built now from `deferred` if it waits (with the antialiasing and texture blend
/// set since).
fn gpu_passes<'r>(
    renderer: &'r mut Option<HeadRenderer>,
    deferred: &mut Option<Box<(SpeakerClone, Option<FaceUnits>)>>,
    ctx: &GpuContext,
    blend: Option<[[f64; 7]; 3]>,
    antialias: Antialias,
) -> &'r mut HeadRenderer {
    renderer.get_or_insert_with(|| {
        let (clone, units) = *deferred
            .take()
            .expect("a FrameRenderer keeps its clone while its GPU passes wait");
        build_passes(ctx, &clone, units.as_ref(), blend, antialias)
    })
}

/// The GPU's passes of `clone`, with that antialiasing and texture blend.
fn build_passes(
    ctx: &GpuContext,
    clone: &SpeakerClone,
    units: Option<&FaceUnits>,
    blend: Option<[[f64; 7]; 3]>,
    antialias: Antialias,
) -> HeadRenderer {
    let mut r = HeadRenderer::with_units(&ctx.device, &ctx.queue, clone, units, FORMAT, antialias);
    if let Some(b) = blend {
        r.set_texture_blend(b);
    }
    r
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
        size: (u32, u32),
        background: [f32; 4],
    ) -> Result<FrameRenderer, RenderError> {
        Self::with_units(ctx, clone, None, view, size, background)
    }

    /// As [`FrameRenderer::with_context`], with the channel Face Units that poses move, on
    /// the process's [`default_raster`].
    pub fn with_units(
        ctx: GpuContext,
        clone: &SpeakerClone,
        units: Option<&FaceUnits>,
        view: View,
        size: (u32, u32),
        background: [f32; 4],
    ) -> Result<FrameRenderer, RenderError> {
        Self::with_raster(ctx, clone, units, view, size, background, default_raster())
    }

    /// As [`FrameRenderer::with_units`], drawn by `raster`.
    pub fn with_raster(
        ctx: GpuContext,
        clone: &SpeakerClone,
        units: Option<&FaceUnits>,
        view: View,
        (width, height): (u32, u32),
        background: [f32; 4],
        raster: Raster,
    ) -> Result<FrameRenderer, RenderError> {
        let soft = (raster.resolve(&ctx) == Raster::Cpu)
            .then(|| SoftRenderer::new(clone, units, Antialias::default()));
        let offscreen = Offscreen::new(&ctx, width, height)?;
        // The GPU's passes wait while the CPU renderer draws: only 4x MSAA asked of `auto`
        // (which the GPU draws) or a caller of `gpu` needs them.
        let (renderer, deferred) = if soft.is_some() {
            (None, Some(Box::new((clone.clone(), units.cloned()))))
        } else {
            let r = build_passes(&ctx, clone, units, None, Antialias::default());
            (Some(r), None)
        };
        let bounds = clone.framing_bounds();
        let timestamps = ctx
            .device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY)
            .then(|| {
                let count = 4 * offscreen.depth() as u32;
                Timestamps {
                    set: ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
                        label: Some("pass timestamps"),
                        ty: wgpu::QueryType::Timestamp,
                        count,
                    }),
                    resolve: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("timestamp resolve"),
                        size: TIMESTAMP_BYTES * offscreen.depth() as u64,
                        usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                        mapped_at_creation: false,
                    }),
                    period: ctx.queue.get_timestamp_period() as f64,
                }
            });
        Ok(FrameRenderer {
            ctx,
            renderer,
            deferred,
            blend: None,
            soft,
            soft_frames: Default::default(),
            requested: raster,
            antialias: Antialias::default(),
            offscreen,
            camera: Camera::framing(view, bounds),
            background,
            in_flight: Default::default(),
            next_slot: 0,
            timestamps,
            times: StageTimes::default(),
        })
    }

    /// Switches the antialiasing of the next frames (default [`Antialias::Fxaa`]).
    pub fn set_antialias(&mut self, antialias: Antialias) {
        assert!(
            self.in_flight() == 0,
            "FrameRenderer::set_antialias with frames in flight: pop them first"
        );
        if let Some(r) = &mut self.renderer {
            r.set_antialias(&self.ctx.device, antialias);
        }
        if let Some(soft) = &mut self.soft {
            soft.set_antialias(antialias);
        }
        self.antialias = antialias;
    }

    /// The GPU's passes, built now if the CPU renderer has drawn so far (with the
    /// antialiasing and texture blend set since).
    pub fn gpu(&mut self) -> &mut HeadRenderer {
        gpu_passes(
            &mut self.renderer,
            &mut self.deferred,
            &self.ctx,
            self.blend,
            self.antialias,
        )
    }

    /// Replaces the GPU's passes (a camera's photos draw with their own antialiasing).
    pub fn set_gpu(&mut self, renderer: HeadRenderer) {
        self.renderer = Some(renderer);
        self.deferred = None;
    }

    /// The channel Face Units that poses move, if the clone has them.
    pub fn units(&self) -> Option<&FaceUnits> {
        match (&self.renderer, &self.deferred) {
            (Some(r), _) => r.deform().units(),
            (None, Some(d)) => d.1.as_ref(),
            (None, None) => None,
        }
    }

    /// Which renderer draws the frames: [`Raster::Gpu`] or [`Raster::Cpu`].
    pub fn raster(&self) -> Raster {
        if self.cpu().is_some() {
            Raster::Cpu
        } else {
            Raster::Gpu
        }
    }

    /// The CPU renderer when it draws the next frames.
    fn cpu(&self) -> Option<&SoftRenderer> {
        let msaa_to_gpu = self.requested == Raster::Auto && self.antialias == Antialias::Msaa4;
        self.soft.as_ref().filter(|_| !msaa_to_gpu)
    }

    /// Replaces the texture-blend matrix B of `speaker.ron` for the next frames.
    pub fn set_texture_blend(&mut self, blend: [[f64; 7]; 3]) {
        if let Some(r) = &mut self.renderer {
            r.set_texture_blend(blend);
        }
        self.blend = Some(blend);
        if let Some(soft) = &mut self.soft {
            soft.set_texture_blend(blend);
        }
    }

    /// Renders the clone for `params` and reads the frame back.
    pub fn frame(&mut self, params: &Params) -> RgbaImage {
        self.frame_posed(params, &Pose::REST)
    }

    /// Renders the clone for `params` with the channels' `pose` and reads the frame back.
    pub fn frame_posed(&mut self, params: &Params, pose: &Pose) -> RgbaImage {
        assert!(
            self.in_flight() == 0,
            "FrameRenderer::frame called with pipelined frames in flight: pop them first"
        );
        self.submit(params, pose);
        self.pop().expect("the frame just submitted")
    }

    /// Queues the frame for `params` without waiting for it. When the ring of readback buffers
    /// is full, first waits for the oldest frame in flight and returns it; frames come out in
    /// the order they were pushed. [`FrameRenderer::pop`] takes the rest.
    pub fn push(&mut self, params: &Params) -> Option<RgbaImage> {
        self.push_posed(params, &Pose::REST)
    }

    /// As [`FrameRenderer::push`], with the channels' `pose`.
    pub fn push_posed(&mut self, params: &Params, pose: &Pose) -> Option<RgbaImage> {
        let out = (self.in_flight() >= self.offscreen.depth())
            .then(|| self.pop())
            .flatten();
        self.submit(params, pose);
        out
    }

    /// Waits for the oldest frame in flight and returns it; `None` when none is in flight.
    pub fn pop(&mut self) -> Option<RgbaImage> {
        if let Some(img) = self.soft_frames.pop_front() {
            return Some(img);
        }
        let slot = self.in_flight.pop_front()?;
        let mut ticks = [0u64; 4];
        let want_ticks = self.timestamps.is_some();
        let (img, waited, copied) =
            self.offscreen
                .finish_map(&self.ctx.device, slot, want_ticks.then_some(&mut ticks));
        let t = &mut self.times;
        t.wait += waited;
        if let Some(ts) = &self.timestamps {
            let secs = |a: u64, b: u64| b.saturating_sub(a) as f64 * ts.period * 1e-9;
            *t.deform.get_or_insert(0.0) += secs(ticks[0], ticks[1]);
            *t.draw.get_or_insert(0.0) += secs(ticks[2], ticks[3]);
        }
        t.readback += copied;
        t.frames += 1;
        Some(img)
    }

    /// Frames in flight (pushed, not yet popped).
    pub fn in_flight(&self) -> usize {
        self.in_flight.len() + self.soft_frames.len()
    }

    /// Where the time of the frames so far went.
    pub fn stage_times(&self) -> StageTimes {
        match self.cpu() {
            Some(soft) => StageTimes {
                frames: soft.times().frames,
                cpu: Some(soft.times()),
                ..Default::default()
            },
            None => self.times,
        }
    }

    /// Records, submits and starts reading back one frame into the next free buffer (or has
    /// the CPU renderer draw it).
    fn submit(&mut self, params: &Params, pose: &Pose) {
        if self.cpu().is_some() {
            let soft = self.soft.as_mut().expect("the CPU renderer");
            let frame = FrameParams {
                params: *params,
                pose: *pose,
                camera: self.camera,
                background: self.background,
            };
            let size = (self.offscreen.width, self.offscreen.height);
            self.soft_frames.push_back(soft.render(&frame, size));
            return;
        }
        let t0 = std::time::Instant::now();
        let slot = self.next_slot;
        self.next_slot = (slot + 1) % self.offscreen.depth();
        let frame = FrameParams {
            params: *params,
            pose: *pose,
            camera: self.camera,
            background: self.background,
        };
        let mut encoder = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("offscreen frame"),
            });
        let first_query = 4 * slot as u32;
        let renderer = gpu_passes(
            &mut self.renderer,
            &mut self.deferred,
            &self.ctx,
            self.blend,
            self.antialias,
        );
        renderer.encode(
            &mut encoder,
            self.offscreen.view(),
            &self.ctx.queue,
            &self.ctx.device,
            &frame,
            self.timestamps.as_ref().map(|t| (&t.set, first_query)),
        );
        self.offscreen.encode_copy(&mut encoder, slot);
        if let Some(t) = &self.timestamps {
            let at = TIMESTAMP_BYTES * slot as u64;
            encoder.resolve_query_set(&t.set, first_query..first_query + 4, &t.resolve, at);
            encoder.copy_buffer_to_buffer(
                &t.resolve,
                at,
                &self.offscreen.slots[slot].buffer,
                self.offscreen.pixel_bytes(),
                32,
            );
        }
        let submission = self.ctx.queue.submit([encoder.finish()]);
        self.offscreen.start_map(slot, submission);
        self.in_flight.push_back(slot);
        self.times.submit += t0.elapsed().as_secs_f64();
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

/// The sRGB transfer function: linear light in [0, 1] to the encoded value in [0, 1].
pub fn linear_to_srgb(c: f64) -> f64 {
    if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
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
