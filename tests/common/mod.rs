//! What several test files share.
//!
//! A test that needs a tool or an asset asks [`require`] (or [`require_tool`]) first: when it is
//! missing and `CI` is set the test fails, since a green run must have run it; outside CI it
//! prints one line saying it skipped, and the caller returns.

// Each test binary compiles this module and uses only part of it.
#![allow(dead_code)]

/// Whether the tests run under CI (the `CI` environment variable is set).
pub fn in_ci() -> bool {
    std::env::var_os("CI").is_some()
}

/// `true` when `available`; otherwise fails the test under CI, or prints `skipped: {what}` and
/// returns `false`. `what` says what is missing and how to get it.
pub fn require(available: bool, what: &str) -> bool {
    if available {
        return true;
    }
    assert!(
        !in_ci(),
        "{what} (CI is set, so this test fails instead of skipping)"
    );
    println!("skipped: {what}");
    false
}

/// Whether `program` is on `PATH`.
pub fn on_path(program: &str) -> bool {
    std::process::Command::new("sh")
        .args(["-c", &format!("command -v {program} >/dev/null")])
        .status()
        .is_ok_and(|s| s.success())
}

/// Whether `program` is on `PATH`, through [`require`].
pub fn require_tool(program: &str) -> bool {
    require(
        on_path(program),
        &format!("{program} is not installed (scripts/setup installs it)"),
    )
}

/// Whether the bundled default speaker is there, through [`require`].
pub fn require_default_speaker() -> bool {
    let dir = talkinghead::model::default_speaker_dir();
    require(
        dir.join("speaker.ron").is_file(),
        &format!("there is no default speaker at {}", dir.display()),
    )
}

/// Pixels of the face (not the background) darker than a third of the face's median
/// luminance: the open mouth.
pub fn dark_pixels(img: &image::RgbaImage, background: [u8; 3]) -> usize {
    let lum =
        |p: &image::Rgba<u8>| 0.2126 * p[0] as f32 + 0.7152 * p[1] as f32 + 0.0722 * p[2] as f32;
    let face: Vec<f32> = img
        .pixels()
        .filter(|p| [p[0], p[1], p[2]] != background)
        .map(lum)
        .collect();
    let mut sorted = face.clone();
    sorted.sort_by(f32::total_cmp);
    let median = sorted[sorted.len() / 2];
    face.iter().filter(|&&l| l < median / 3.0).count()
}

/// The stock synthetic session `assets/synth/{spec}.ron` as `synth` makes it, made once per test
/// binary: the tests that compare with its truth share it, and leave it in place.
pub fn stock_session(spec: &str) -> std::path::PathBuf {
    use std::collections::BTreeMap;
    use std::sync::Mutex;
    static MADE: Mutex<BTreeMap<String, std::path::PathBuf>> = Mutex::new(BTreeMap::new());
    let mut made = MADE.lock().unwrap_or_else(|e| e.into_inner());
    made.entry(spec.into())
        .or_insert_with(|| synth_session(spec, "stock", |_| {}))
        .clone()
}

/// The stock synthetic session `assets/synth/{spec}.ron`, changed by `edit`, made by `synth`
/// into a temporary directory named after `tag`; the directory.
pub fn synth_session(
    spec: &str,
    tag: &str,
    edit: impl FnOnce(&mut talkinghead::synth::SynthSpec),
) -> std::path::PathBuf {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let spec_path = root.join(format!("assets/synth/{spec}.ron"));
    let mut s = talkinghead::synth::SynthSpec::load(&spec_path).expect("spec");
    edit(&mut s);
    let dir = std::env::temp_dir().join(format!("th-{tag}-{}-{spec}", std::process::id()));
    talkinghead::synth::generate(
        &s,
        &spec_path,
        &talkinghead::model::assets_dir().join("generic"),
        &dir,
        &mut |_, _, _| {},
    )
    .expect("synthetic session");
    dir
}

/// The six parameters at rest but parameter `k`, at `v`.
pub fn one(k: usize, v: f64) -> talkinghead::params::Params {
    let mut p = [0.0; 6];
    p[k] = v;
    p
}

/// The view that shows parameter `k` best: the front for openings, the profile for movements
/// along z and the throat.
pub fn view_for(k: usize) -> talkinghead::render::View {
    use talkinghead::render::View;
    match talkinghead::params::NAMES[k] {
        "jaw_advance" | "lip_protrusion" | "larynx" => View::Profile,
        _ => View::Front,
    }
}

/// The mean of each 2×2 block of pixels, in linear light (alpha opaque): a supersampled frame
/// brought down to its size.
pub fn downsample(img: &image::RgbaImage) -> image::RgbaImage {
    use talkinghead::render::offscreen::srgb_to_linear;
    let to_srgb = |c: f32| {
        let c = if c <= 0.0031308 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        (c * 255.0).round().clamp(0.0, 255.0) as u8
    };
    image::RgbaImage::from_fn(img.width() / 2, img.height() / 2, |x, y| {
        let mut acc = [0.0f32; 3];
        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let p = img.get_pixel(2 * x + dx, 2 * y + dy).0;
            let linear = srgb_to_linear([p[0], p[1], p[2]]);
            for c in 0..3 {
                acc[c] += linear[c] / 4.0;
            }
        }
        image::Rgba([to_srgb(acc[0]), to_srgb(acc[1]), to_srgb(acc[2]), 255])
    })
}
