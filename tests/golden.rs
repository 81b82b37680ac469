//! Golden images, drawn by the GPU's passes (`tests/cpu_raster.rs` holds the CPU renderer to
//! the GPU's frames): frames of the default speaker (`tests/golden/*.png`) and of the synthetic test
//! clone (`tests/golden/test-clone/*.png`), 256×256, compared with FLIP after the pixels that
//! differ from their golden by one level at most (rounding, which differs between machines) are
//! taken as equal.
//!
//! Each case's pass criteria (FLIP mean, and the FLIP value 99.5 % of the pixels stay under) and
//! the FLIP last measured against its golden sit in `tests/golden/flip.json`, so that a reviewer
//! sees how close each case runs. Every comparison prints FLIP's mean and percentiles. A failure
//! writes `<name>-actual.png` and `<name>-difference.png` into `target/golden-out/`.
//!
//! Negative controls: each of the six parameters' cases (`<name>-plus` at +1.5, `<name>-minus`
//! at −1.5) rendered with that parameter 0.2 higher must fail its own golden; the table records
//! that FLIP too.
//!
//! `UPDATE_GOLDENS=1` rewrites the measured figures of the table (thresholds stay as committed);
//! `UPDATE_GOLDENS=images` rewrites the golden PNGs as well. A missing golden or table row fails
//! when `CI` is set (and is written otherwise).

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use image::RgbaImage;
use serde::{Deserialize, Serialize};
use talkinghead::model::test_clone::write_test_clone;
use talkinghead::model::{default_speaker_dir, SpeakerClone};
use talkinghead::params::{Params, NAMES};
use talkinghead::render::{AdapterChoice, Camera, FrameRenderer, GpuContext, Raster, View};

const SIZE: (u32, u32) = (256, 256);
const BACKGROUND: [f32; 4] = [0.03, 0.035, 0.045, 1.0];

/// Pass criteria: FLIP mean, and a FLIP value that a given share of the pixels stays under.
#[derive(Clone, Copy, Debug)]
struct Threshold {
    mean: f32,
    percentile: f32,
    at_most: f32,
}

/// The criteria a new case starts with, on renders with the last level's rounding taken out
/// ([`without_rounding`]): tight enough that a 0.2 change of a parameter fails (the negative
/// controls check this case by case; the smallest such change measured a mean of 0.00031 and a
/// 99.5th percentile of 0.0125), with room over what two machines' renders of one golden differ
/// by (at most 0.000009 and 0.0002).
const STRICT: Threshold = Threshold {
    mean: 0.0001,
    percentile: 0.995,
    at_most: 0.005,
};

/// One case's row of `tests/golden/flip.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Row {
    /// Pass criteria: FLIP mean, and FLIP at the 99.5th percentile.
    threshold_mean: f64,
    threshold_p995: f64,
    /// FLIP of the render against its golden, as last measured.
    measured_mean: f64,
    measured_p995: f64,
    /// For a parameter's case, FLIP of the render with that parameter 0.2 higher.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    perturbed_mean: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    perturbed_p995: Option<f64>,
}

impl Row {
    fn threshold(&self) -> Threshold {
        Threshold {
            mean: self.threshold_mean as f32,
            percentile: 0.995,
            at_most: self.threshold_p995 as f32,
        }
    }
}

fn table_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/flip.json")
}

/// Serialises the table's readers and writers: tests run on several threads.
fn table_lock() -> &'static Mutex<()> {
    static LOCK: Mutex<()> = Mutex::new(());
    &LOCK
}

fn read_table() -> BTreeMap<String, Row> {
    match std::fs::read_to_string(table_path()) {
        Ok(text) => serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("{}: {e}", table_path().display())),
        Err(_) => BTreeMap::new(),
    }
}

/// A figure as the table keeps it: six decimals.
fn figure(x: f32) -> f64 {
    (x as f64 * 1e6).round() / 1e6
}

/// The table's key of a case.
fn key(who: Who, name: &str) -> String {
    match who {
        Who::Default => format!("default/{name}"),
        Who::TestClone => format!("test-clone/{name}"),
    }
}

/// The criteria a case without a row starts with.
fn new_row() -> Row {
    Row {
        threshold_mean: figure(STRICT.mean),
        threshold_p995: figure(STRICT.at_most),
        ..Row::default()
    }
}

/// The row of a case. A missing row fails under CI; otherwise it starts as [`new_row`].
fn row_of(who: Who, name: &str) -> Row {
    let _guard = table_lock().lock().unwrap_or_else(|e| e.into_inner());
    let k = key(who, name);
    if let Some(r) = read_table().get(&k) {
        return r.clone();
    }
    assert!(
        update().is_some() || !common::in_ci(),
        "{} has no row `{k}` (CI is set: run UPDATE_GOLDENS=1 cargo test --test golden)",
        table_path().display()
    );
    new_row()
}

/// Writes a case's row with `edit` applied, read and written under the lock so that tests on
/// other threads keep what they wrote.
fn write_row(who: Who, name: &str, edit: impl FnOnce(&mut Row)) {
    let _guard = table_lock().lock().unwrap_or_else(|e| e.into_inner());
    let mut table = read_table();
    let row = table.entry(key(who, name)).or_insert_with(new_row);
    edit(row);
    let mut text = serde_json::to_string_pretty(&table).unwrap();
    text.push('\n');
    std::fs::write(table_path(), text).unwrap();
}

/// What `UPDATE_GOLDENS` asks for.
#[derive(Clone, Copy, PartialEq)]
enum Update {
    /// `1`: the measured figures of the table.
    Figures,
    /// `images`: the golden PNGs and the figures.
    Images,
}

fn update() -> Option<Update> {
    match std::env::var("UPDATE_GOLDENS").as_deref() {
        Ok("1") => Some(Update::Figures),
        Ok("images") => Some(Update::Images),
        _ => None,
    }
}

struct Stats {
    mean: f32,
    p50: f32,
    p95: f32,
    p99: f32,
    p995: f32,
    max: f32,
    at_percentile: f32,
}

/// How far (in 8-bit levels, on every channel) a pixel may round away from its golden and still
/// count as equal. Lavapipe on two x86 machines with the same packages rounds the shading of
/// scattered skin pixels one level apart (2.4 % of the test clone's pixels at ±1, none further),
/// which FLIP's spatial filter spreads into a mean of 0.0011-0.0017: more than the finest
/// parameter cases' criteria, and only rounding.
const ROUNDING: u8 = 1;

/// `actual` with every pixel within [`ROUNDING`] of `reference` replaced by the reference's.
fn without_rounding(reference: &RgbaImage, actual: &RgbaImage) -> RgbaImage {
    let mut out = actual.clone();
    for (o, r) in out.pixels_mut().zip(reference.pixels()) {
        if o.0.iter().zip(r.0).all(|(&a, b)| a.abs_diff(b) <= ROUNDING) {
            *o = *r;
        }
    }
    out
}

fn flip(reference: &RgbaImage, actual: &RgbaImage, t: &Threshold) -> (Stats, RgbaImage) {
    let actual = &without_rounding(reference, actual);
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
        // The GPU's passes on lavapipe.
        let make = |clone: &SpeakerClone| {
            let ctx =
                GpuContext::with_choice(AdapterChoice::Cpu).expect("a GPU adapter (lavapipe)");
            FrameRenderer::with_raster(ctx, clone, None, View::Front, SIZE, BACKGROUND, Raster::Gpu)
                .unwrap()
        };
        let test_clone = make(&test_clone_data);
        let default_dir = default_speaker_dir();
        let default = if default_dir.join("speaker.ron").is_file() {
            let clone = SpeakerClone::load(&default_dir).expect("the default speaker loads");
            Some((make(&clone), clone))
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

/// Compares a render with its golden at `t`; the figures, and whether it passed (printed).
fn compare(
    who: Who,
    name: &str,
    actual: &RgbaImage,
    t: &Threshold,
    write_on_fail: bool,
) -> (Stats, bool) {
    let path = golden_path(who, name);
    let reference = image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .into_rgba8();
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
    (s, ok)
}

/// Renders a case and checks it against its golden at the case's own criteria (or writes the
/// golden, and records the figures, as `UPDATE_GOLDENS` asks).
fn golden(who: Who, name: &str, params: Params, view: View, blend: Option<[[f64; 7]; 3]>) {
    let actual = render(who, &params, view, blend).expect("the speaker was required");
    let path = golden_path(who, name);
    let mode = update();
    if mode == Some(Update::Images) || !path.exists() {
        assert!(
            mode.is_some() || !common::in_ci(),
            "{} is missing (CI is set, so it is not created: run UPDATE_GOLDENS=images cargo test --test golden)",
            path.display()
        );
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        actual.save(&path).unwrap();
        println!("{name}: wrote {}", path.display());
    }
    let t = row_of(who, name).threshold();
    let (s, ok) = compare(who, name, &actual, &t, true);
    if mode.is_some() {
        write_row(who, name, |r| {
            r.measured_mean = figure(s.mean);
            r.measured_p995 = figure(s.p995);
        });
    }
    assert!(ok, "{name} differs from {}", path.display());
}

use common::{one, view_for};

/// The two cases of each parameter: its name with the tag, and its value.
const EXTREMES: [(f64, &str); 2] = [(1.5, "plus"), (-1.5, "minus")];

/// Whether the cases of `who` can run (the default speaker may be absent outside CI).
fn available(who: Who) -> bool {
    who == Who::TestClone || common::require_default_speaker()
}

fn all_cases(who: Who) {
    if !available(who) {
        return;
    }
    golden(who, "neutral-front", [0.0; 6], View::Front, None);
    golden(who, "neutral-profile", [0.0; 6], View::Profile, None);
    golden(
        who,
        "neutral-three-quarter",
        [0.0; 6],
        View::ThreeQuarter,
        None,
    );
    for (k, name) in NAMES.iter().enumerate() {
        for (v, tag) in EXTREMES {
            golden(who, &format!("{name}-{tag}"), one(k, v), view_for(k), None);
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

/// Each parameter's cases with that parameter 0.2 higher must fail at the case's own criteria,
/// or the criteria are too loose to protect what the parameter moves.
fn negative_controls(who: Who, k: usize) {
    if !available(who) {
        return;
    }
    let name = NAMES[k];
    for (v, tag) in EXTREMES {
        let case = format!("{name}-{tag}");
        let actual = render(who, &one(k, v + 0.2), view_for(k), None).unwrap();
        let t = row_of(who, &case).threshold();
        let (s, ok) = compare(who, &case, &actual, &t, false);
        if update().is_some() {
            write_row(who, &case, |r| {
                r.perturbed_mean = Some(figure(s.mean));
                r.perturbed_p995 = Some(figure(s.p995));
            });
        }
        assert!(
            !ok,
            "{name} {:+.1} passes the golden {case}: its criteria are too loose",
            v + 0.2
        );
        println!(
            "negative control: {name} at {:+.1} fails {case}, as it must",
            v + 0.2
        );
    }
}

#[test]
fn negative_controls_default_speaker() {
    for k in 0..NAMES.len() {
        negative_controls(Who::Default, k);
    }
}

#[test]
fn negative_controls_test_clone() {
    for k in 0..NAMES.len() {
        negative_controls(Who::TestClone, k);
    }
}

#[test]
fn renders_are_deterministic() {
    for who in [Who::TestClone, Who::Default] {
        if !available(who) {
            continue;
        }
        let p = [0.7, 0.3, -0.4, 0.5, 0.2, 0.1];
        let a = render(who, &p, View::ThreeQuarter, None).unwrap();
        let b = render(who, &p, View::ThreeQuarter, None).unwrap();
        assert!(a.as_raw() == b.as_raw(), "two renders of one frame differ");
    }
}
