//! Golden images: frames of the default speaker (`tests/golden/*.png`) and of the synthetic test
//! clone (`tests/golden/test-clone/*.png`), 256×256, compared with FLIP.
//!
//! Every comparison prints FLIP's mean and percentiles. A failure writes `<name>-actual.png` and
//! `<name>-difference.png` into `target/golden-out/`. A missing reference fails when `CI` is set
//! (and is written otherwise); `UPDATE_GOLDENS=1` rewrites the references. The negative control
//! renders jaw_open 0.2 above a golden and must fail at that golden's own thresholds.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use image::RgbaImage;
use talkinghead::model::test_clone::write_test_clone;
use talkinghead::model::{default_speaker_dir, SpeakerClone};
use talkinghead::params::{Params, NAMES};
use talkinghead::render::{AdapterChoice, Camera, FrameRenderer, GpuContext, View};

const SIZE: (u32, u32) = (256, 256);
const BACKGROUND: [f32; 4] = [0.03, 0.035, 0.045, 1.0];

/// Pass criteria: FLIP mean, and a FLIP value that a given share of the pixels stays under.
#[derive(Clone, Copy, Debug)]
struct Threshold {
    mean: f32,
    percentile: f32,
    at_most: f32,
}

/// Tight enough that a 0.2 change of jaw_open fails (the negative control checks this), loose
/// enough to absorb rasteriser rounding on another driver.
const STRICT: Threshold = Threshold {
    mean: 0.002,
    percentile: 0.995,
    at_most: 0.12,
};

struct Stats {
    mean: f32,
    p50: f32,
    p95: f32,
    p99: f32,
    p995: f32,
    max: f32,
    at_percentile: f32,
}

fn flip(reference: &RgbaImage, actual: &RgbaImage, t: &Threshold) -> (Stats, RgbaImage) {
    let rgb = |img: &RgbaImage| {
        let data = image::DynamicImage::ImageRgba8(img.clone()).into_rgb8();
        nv_flip::FlipImageRgb8::with_data(img.width(), img.height(), &data)
    };
    let error = nv_flip::flip(
        rgb(reference),
        rgb(actual),
        nv_flip::DEFAULT_PIXELS_PER_DEGREE,
    );
    let vis = error.apply_color_lut(&nv_flip::magma_lut());
    let diff = image::DynamicImage::ImageRgb8(
        image::RgbImage::from_raw(vis.width(), vis.height(), vis.to_vec()).unwrap(),
    )
    .into_rgba8();
    let mut pool = nv_flip::FlipPool::from_image(&error);
    let stats = Stats {
        mean: pool.mean(),
        p50: pool.get_percentile(0.5, false),
        p95: pool.get_percentile(0.95, false),
        p99: pool.get_percentile(0.99, false),
        p995: pool.get_percentile(0.995, false),
        max: pool.max_value(),
        at_percentile: pool.get_percentile(t.percentile, false),
    };
    (stats, diff)
}

fn passes(s: &Stats, t: &Threshold) -> bool {
    s.mean <= t.mean && s.at_percentile <= t.at_most
}

/// The renderers, made once per test binary; tests take turns.
struct Speakers {
    test_clone: FrameRenderer,
    test_clone_data: SpeakerClone,
    default: Option<(FrameRenderer, SpeakerClone)>,
}

fn speakers() -> &'static Mutex<Speakers> {
    static CELL: OnceLock<Mutex<Speakers>> = OnceLock::new();
    CELL.get_or_init(|| {
        let dir = out_dir().join("test-clone");
        write_test_clone(&dir).expect("write the test clone");
        let test_clone_data = SpeakerClone::load(&dir).expect("the test clone loads");
        let ctx = || GpuContext::with_choice(AdapterChoice::Cpu).expect("a GPU adapter (lavapipe)");
        let test_clone =
            FrameRenderer::with_context(ctx(), &test_clone_data, View::Front, SIZE, BACKGROUND)
                .unwrap();
        let default_dir = default_speaker_dir();
        let default = if default_dir.join("speaker.ron").is_file() {
            let clone = SpeakerClone::load(&default_dir).expect("the default speaker loads");
            let r =
                FrameRenderer::with_context(ctx(), &clone, View::Front, SIZE, BACKGROUND).unwrap();
            Some((r, clone))
        } else {
            None
        };
        Mutex::new(Speakers {
            test_clone,
            test_clone_data,
            default,
        })
    })
}

#[derive(Clone, Copy, PartialEq)]
enum Who {
    Default,
    TestClone,
}

/// Renders `params` from `view` with the texture-blend matrix `blend` (None: the clone's own).
fn render(
    who: Who,
    params: &Params,
    view: View,
    blend: Option<[[f64; 7]; 3]>,
) -> Option<RgbaImage> {
    let mut guard = speakers().lock().unwrap_or_else(|e| e.into_inner());
    let s = &mut *guard;
    let (renderer, clone) = match who {
        Who::TestClone => (&mut s.test_clone, &s.test_clone_data),
        Who::Default => match &mut s.default {
            Some((r, c)) => (r, &*c),
            None => return None,
        },
    };
    let bounds = clone.framing_bounds();
    renderer.camera = Camera::framing(view, bounds);
    renderer.set_texture_blend(blend.unwrap_or(clone.file.texture_blend));
    Some(renderer.frame(params))
}

fn golden_path(who: Who, name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    match who {
        Who::Default => dir.join(format!("{name}.png")),
        Who::TestClone => dir.join("test-clone").join(format!("{name}.png")),
    }
}

fn out_dir() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target"));
    target.join("golden-out")
}

/// Compares a render with its golden; returns whether it passed (and prints the figures).
fn compare(who: Who, name: &str, actual: &RgbaImage, t: &Threshold, write_on_fail: bool) -> bool {
    let path = golden_path(who, name);
    let reference = image::open(&path).unwrap().into_rgba8();
    assert_eq!(
        reference.dimensions(),
        actual.dimensions(),
        "{} has another size",
        path.display()
    );
    let (s, diff) = flip(&reference, actual, t);
    let ok = passes(&s, t);
    println!(
        "{name}: FLIP mean {:.5} (max {}), p50 {:.4} p95 {:.4} p99 {:.4} p99.5 {:.4} max {:.4}; p{} {:.4} (max {}) -> {}",
        s.mean, t.mean, s.p50, s.p95, s.p99, s.p995, s.max, t.percentile * 100.0, s.at_percentile, t.at_most,
        if ok { "pass" } else { "FAIL" }
    );
    if !ok && write_on_fail {
        let out = out_dir();
        std::fs::create_dir_all(&out).unwrap();
        let tag = if who == Who::TestClone {
            "test-clone-"
        } else {
            ""
        };
        actual
            .save(out.join(format!("{tag}{name}-actual.png")))
            .unwrap();
        diff.save(out.join(format!("{tag}{name}-difference.png")))
            .unwrap();
        println!(
            "  wrote {tag}{name}-actual.png and -difference.png in {}",
            out.display()
        );
    }
    ok
}

/// Renders a case and checks it against (or writes) its golden.
fn golden(
    who: Who,
    name: &str,
    params: Params,
    view: View,
    blend: Option<[[f64; 7]; 3]>,
    t: Threshold,
) {
    let Some(actual) = render(who, &params, view, blend) else {
        println!(
            "{name}: skipped, there is no default speaker at {}",
            default_speaker_dir().display()
        );
        return;
    };
    let path = golden_path(who, name);
    let update = std::env::var_os("UPDATE_GOLDENS").is_some_and(|v| v == "1");
    if update || !path.exists() {
        assert!(
            update || std::env::var_os("CI").is_none(),
            "{} is missing (CI is set, so it is not created: run UPDATE_GOLDENS=1 cargo test --test golden)",
            path.display()
        );
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        actual.save(&path).unwrap();
        println!("{name}: wrote {}", path.display());
        return;
    }
    assert!(
        compare(who, name, &actual, &t, true),
        "{name} differs from {}",
        path.display()
    );
}

fn one(k: usize, v: f64) -> Params {
    let mut p = [0.0; 6];
    p[k] = v;
    p
}

/// The view that shows a parameter best: the front for openings, the profile for movements
/// along z and the throat.
fn view_for(k: usize) -> View {
    match NAMES[k] {
        "jaw_advance" | "lip_protrusion" | "larynx" => View::Profile,
        _ => View::Front,
    }
}

fn all_cases(who: Who) {
    golden(who, "neutral-front", [0.0; 6], View::Front, None, STRICT);
    golden(
        who,
        "neutral-profile",
        [0.0; 6],
        View::Profile,
        None,
        STRICT,
    );
    golden(
        who,
        "neutral-three-quarter",
        [0.0; 6],
        View::ThreeQuarter,
        None,
        STRICT,
    );
    for (k, name) in NAMES.iter().enumerate() {
        for (sign, tag) in [(1.5, "plus"), (-1.5, "minus")] {
            golden(
                who,
                &format!("{name}-{tag}"),
                one(k, sign),
                view_for(k),
                None,
                STRICT,
            );
        }
    }
    // The neutral shape with the [u], then the [a], then the [i] texture fully on.
    for (row, tex) in ["u", "a", "i"].iter().enumerate() {
        let mut blend = [[0.0; 7]; 3];
        blend[row][0] = 1.0;
        golden(
            who,
            &format!("texture-{tex}"),
            [0.0; 6],
            View::Front,
            Some(blend),
            STRICT,
        );
    }
}

#[test]
fn default_speaker_goldens() {
    all_cases(Who::Default);
}

#[test]
fn test_clone_goldens() {
    all_cases(Who::TestClone);
}

/// jaw_open 0.2 above a golden must fail at that golden's threshold, or the thresholds are too
/// loose to protect the mouth, a small part of the frame.
fn negative_control(who: Who) {
    for (name, params) in [
        ("neutral-front", one(0, 0.2)),
        ("jaw_open-plus", one(0, 1.7)),
    ] {
        if !golden_path(who, name).exists() {
            println!("negative control: no golden {name} yet");
            continue;
        }
        let Some(actual) = render(who, &params, View::Front, None) else {
            return;
        };
        let ok = compare(who, name, &actual, &STRICT, false);
        assert!(
            !ok,
            "jaw_open 0.2 above {name} passes its threshold: the threshold is too loose"
        );
        println!("negative control for {name}: fails as it must");
    }
}

#[test]
fn negative_control_default_speaker() {
    negative_control(Who::Default);
}

#[test]
fn negative_control_test_clone() {
    negative_control(Who::TestClone);
}

#[test]
fn renders_are_deterministic() {
    for who in [Who::TestClone, Who::Default] {
        let p = [0.7, 0.3, -0.4, 0.5, 0.2, 0.1];
        let Some(a) = render(who, &p, View::ThreeQuarter, None) else {
            continue;
        };
        let b = render(who, &p, View::ThreeQuarter, None).unwrap();
        assert!(a.as_raw() == b.as_raw(), "two renders of one frame differ");
    }
}
