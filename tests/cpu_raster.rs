//! The CPU renderer against the GPU's passes on lavapipe: the same frames of every shipped
//! speaker (neutral from three sides, each parameter at ±1.5 from the side that shows it, each
//! viseme texture fully on, a turned head with a blink, and no antialiasing), compared with
//! FLIP after one level of rounding is taken out (as the golden tests do), and the share of
//! pixels more than [`FAR_LEVELS`] apart.
//!
//! The criteria sit over what the two renderers differ by (measured on the five speakers: FLIP
//! means up to 0.00014, 99.5th percentiles up to 0.0064, at most 0.003 % of the pixels over 16
//! levels, along silhouettes, where the two rasterisers' rounding of an edge differs) and well
//! under what a change the eye can see gives: each speaker's negative control, jaw_open 0.2
//! more on the CPU's side only, measured means of 0.0027 to 0.0096, 99.5th percentiles of 0.116
//! to 0.33 and 0.11 to 0.9 % of the pixels over 16 levels, and must fail them.
//!
//! Against a 16-sample reference (the GPU's 4× MSAA at twice the size, averaged down), the
//! CPU's FXAA frame stays within a tenth of the GPU's FLIP. The CPU renderer's `msaa4` shades
//! each of its four samples (supersampling) where the GPU shades once per pixel, so the two
//! differ inside textures; it is held instead to be at least as close as the GPU's MSAA to the
//! reference.

mod common;

use common::{one, view_for};

use std::path::{Path, PathBuf};

use image::RgbaImage;
use talkinghead::channels::Pose;
use talkinghead::model::clone::SpeakerClone;
use talkinghead::params::{Params, NAMES};
use talkinghead::render::{
    AdapterChoice, Antialias, Camera, FrameRenderer, GpuContext, Raster, View,
};

const SIZE: (u32, u32) = (256, 256);
const BACKGROUND: [f32; 4] = [0.03, 0.035, 0.045, 1.0];

/// Pass criteria of a CPU frame against the GPU's.
const MEAN: f32 = 0.0005;
const P995: f32 = 0.02;
/// At most this share of the pixels may differ by more than [`FAR_LEVELS`] in a channel.
const FAR_SHARE: f64 = 0.0002;
const FAR_LEVELS: u8 = 16;

fn speakers() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/speakers");
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("assets/speakers")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("speaker.ron").is_file())
        .collect();
    out.sort();
    out
}

struct Pair {
    gpu: FrameRenderer,
    cpu: FrameRenderer,
    clone: SpeakerClone,
}

impl Pair {
    fn of(dir: &Path) -> Pair {
        let clone = SpeakerClone::load(dir).expect("the speaker loads");
        let units = talkinghead::utterance::face_units(&clone).ok();
        let make = |raster| {
            let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("lavapipe");
            FrameRenderer::with_raster(
                ctx,
                &clone,
                units.as_ref(),
                View::Front,
                SIZE,
                BACKGROUND,
                raster,
            )
            .unwrap()
        };
        let (gpu, cpu) = (make(Raster::Gpu), make(Raster::Cpu));
        assert_eq!(gpu.raster(), Raster::Gpu);
        assert_eq!(cpu.raster(), Raster::Cpu);
        // On lavapipe the default is the CPU renderer, except for 4× MSAA.
        let mut auto = make(Raster::Auto);
        assert_eq!(auto.raster(), Raster::Cpu);
        auto.set_antialias(Antialias::Msaa4);
        assert_eq!(auto.raster(), Raster::Gpu);
        auto.set_antialias(Antialias::Fxaa);
        assert_eq!(auto.raster(), Raster::Cpu);
        Pair { gpu, cpu, clone }
    }

    fn set(&mut self, view: View, antialias: Antialias, blend: Option<[[f64; 7]; 3]>) {
        let camera = Camera::framing(view, self.clone.framing_bounds());
        let blend = blend.unwrap_or(self.clone.file.texture_blend);
        for r in [&mut self.gpu, &mut self.cpu] {
            r.camera = camera;
            r.set_antialias(antialias);
            r.set_texture_blend(blend);
        }
    }
}

struct Difference {
    mean: f32,
    p995: f32,
    far: f64,
}

impl Difference {
    fn of(gpu: &RgbaImage, cpu: &RgbaImage) -> Difference {
        // Pixels one level apart are rounding (as in the golden tests), not a difference.
        let mut cpu_rounded = cpu.clone();
        for (c, g) in cpu_rounded.pixels_mut().zip(gpu.pixels()) {
            if c.0.iter().zip(g.0).all(|(&a, b)| a.abs_diff(b) <= 1) {
                *c = *g;
            }
        }
        let cpu = &cpu_rounded;
        let rgb = |img: &RgbaImage| {
            let data = image::DynamicImage::ImageRgba8(img.clone()).into_rgb8();
            nv_flip::FlipImageRgb8::with_data(img.width(), img.height(), &data)
        };
        let error = nv_flip::flip(rgb(gpu), rgb(cpu), nv_flip::DEFAULT_PIXELS_PER_DEGREE);
        let mut pool = nv_flip::FlipPool::from_image(&error);
        let far = gpu
            .pixels()
            .zip(cpu.pixels())
            .filter(|(a, b)| {
                a.0.iter()
                    .zip(b.0)
                    .any(|(&x, y)| x.abs_diff(y) > FAR_LEVELS)
            })
            .count() as f64
            / gpu.pixels().len() as f64;
        Difference {
            mean: pool.mean(),
            p995: pool.get_percentile(0.995, false),
            far,
        }
    }

    fn passes(&self) -> bool {
        self.mean <= MEAN && self.p995 <= P995 && self.far <= FAR_SHARE
    }
}

/// The GPU's 4× MSAA frame at twice the size, each 2×2 block averaged in linear light: 16
/// samples a pixel.
fn reference(clone: &SpeakerClone, params: &Params) -> RgbaImage {
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("lavapipe");
    let big = (2 * SIZE.0, 2 * SIZE.1);
    let mut r =
        FrameRenderer::with_raster(ctx, clone, None, View::Front, big, BACKGROUND, Raster::Gpu)
            .unwrap();
    r.set_antialias(Antialias::Msaa4);
    common::downsample(&r.frame(params))
}

/// Compares one case; returns its name and figures when it fails.
fn case(pair: &mut Pair, name: &str, params: Params, pose: Pose, out: &Path) -> Option<String> {
    let gpu = pair.gpu.frame_posed(&params, &pose);
    let cpu = pair.cpu.frame_posed(&params, &pose);
    let d = Difference::of(&gpu, &cpu);
    println!(
        "  {name}: FLIP mean {:.5}, p99.5 {:.4}; {:.3} % of pixels over {FAR_LEVELS} levels",
        d.mean,
        d.p995,
        100.0 * d.far
    );
    if d.passes() {
        return None;
    }
    std::fs::create_dir_all(out).unwrap();
    gpu.save(out.join(format!("{name}-gpu.png"))).unwrap();
    cpu.save(out.join(format!("{name}-cpu.png"))).unwrap();
    Some(format!(
        "{name} (mean {:.5}, p99.5 {:.4}, far {:.4})",
        d.mean, d.p995, d.far
    ))
}

#[test]
fn cpu_frames_match_the_gpu_frames_of_every_speaker() {
    assert!(common::require_default_speaker() || !common::in_ci());
    let speakers = speakers();
    assert!(!speakers.is_empty(), "no speakers under assets/speakers");
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target"));
    let mut failures = Vec::new();
    for dir in &speakers {
        let speaker = dir.file_name().unwrap().to_string_lossy().to_string();
        println!("{speaker}:");
        let out = target.join("cpu-raster-out").join(&speaker);
        let mut pair = Pair::of(dir);
        let mut run = |pair: &mut Pair, name: String, params: Params, pose: Pose| {
            if let Some(f) = case(pair, &name, params, pose, &out) {
                failures.push(format!("{speaker} {f}"));
            }
        };
        for view in [View::Front, View::Profile, View::ThreeQuarter] {
            pair.set(view, Antialias::Fxaa, None);
            run(
                &mut pair,
                format!("neutral-{}", view.name()),
                [0.0; 6],
                Pose::REST,
            );
        }
        for (k, param) in NAMES.iter().enumerate() {
            pair.set(view_for(k), Antialias::Fxaa, None);
            for (v, tag) in [(1.5, "plus"), (-1.5, "minus")] {
                run(&mut pair, format!("{param}-{tag}"), one(k, v), Pose::REST);
            }
        }
        for (row, tex) in ["u", "a", "i"].iter().enumerate() {
            let mut blend = [[0.0; 7]; 3];
            blend[row][0] = 1.0;
            pair.set(View::Front, Antialias::Fxaa, Some(blend));
            run(&mut pair, format!("texture-{tex}"), [0.0; 6], Pose::REST);
        }
        pair.set(View::ThreeQuarter, Antialias::Fxaa, None);
        let turned = Pose {
            blink: [0.7, 0.7],
            gaze_deg: [8.0, -4.0],
            head_deg: [6.0, 12.0, -4.0],
        };
        let open = [1.0, 0.2, -0.5, 0.8, 0.3, 0.0];
        run(&mut pair, "turned-blinking".into(), open, turned);
        pair.set(View::Front, Antialias::Off, None);
        run(&mut pair, "open-off".into(), open, Pose::REST);
        // Against a 16-sample reference: the CPU's FXAA within a tenth of the GPU's, the
        // CPU's supersampling at least as close as the GPU's MSAA.
        let reference = reference(&pair.clone, &open);
        for (aa, slack) in [(Antialias::Fxaa, 1.1), (Antialias::Msaa4, 1.0)] {
            pair.set(View::Front, aa, None);
            let to_gpu = Difference::of(&reference, &pair.gpu.frame(&open));
            let to_cpu = Difference::of(&reference, &pair.cpu.frame(&open));
            println!(
                "  {} against a 16-sample reference: FLIP mean {:.5} (GPU), {:.5} (CPU)",
                aa.name(),
                to_gpu.mean,
                to_cpu.mean
            );
            if to_cpu.mean > slack * to_gpu.mean {
                failures.push(format!(
                    "{speaker} {}: FLIP mean {:.5} from the reference, the GPU's {:.5}",
                    aa.name(),
                    to_cpu.mean,
                    to_gpu.mean
                ));
            }
        }
        // The negative control: a small change on the CPU's side only must fail.
        pair.set(View::Front, Antialias::Fxaa, None);
        let gpu = pair.gpu.frame(&open);
        let mut moved = open;
        moved[0] += 0.2;
        let cpu = pair.cpu.frame(&moved);
        let d = Difference::of(&gpu, &cpu);
        println!(
            "  negative control (jaw_open +0.2 on the CPU): FLIP mean {:.5}, p99.5 {:.4}, far {:.3} %",
            d.mean,
            d.p995,
            100.0 * d.far
        );
        assert!(
            !d.passes(),
            "{speaker}: jaw_open 0.2 higher passes the criteria; they cannot see a change"
        );
    }
    assert!(
        failures.is_empty(),
        "CPU frames differ from the GPU's (both written under target/cpu-raster-out):\n{}",
        failures.join("\n")
    );
}

#[test]
fn bgra_frames_are_the_rgba_frames_with_red_and_blue_swapped() {
    // The window's surface is often BGRA; the CPU renderer writes that order itself.
    use talkinghead::render::{FrameParams, SoftRenderer};
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/speakers/default");
    let clone = SpeakerClone::load(&dir).expect("the default speaker");
    let units = talkinghead::utterance::face_units(&clone).ok();
    let mut params = [0.0; 6];
    params[0] = 1.0;
    let frame = FrameParams {
        params,
        pose: Pose::default(),
        camera: Camera::framing(View::ThreeQuarter, clone.framing_bounds()),
        background: [0.2, 0.05, 0.01, 1.0],
    };
    for antialias in [Antialias::Fxaa, Antialias::Off, Antialias::Msaa4] {
        let mut r = SoftRenderer::new(&clone, units.as_ref(), antialias);
        let rgba = r.render(&frame, (96, 80));
        r.set_bgra(true);
        let bgra = r.render(&frame, (96, 80));
        let mut swapped = rgba.clone();
        for px in swapped.chunks_exact_mut(4) {
            px.swap(0, 2);
        }
        assert!(swapped.as_raw() == bgra.as_raw(), "{antialias:?}");
        assert!(
            rgba.as_raw() != bgra.as_raw(),
            "{antialias:?}: red and blue differ somewhere"
        );
    }
}
