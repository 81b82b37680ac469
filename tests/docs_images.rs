//! The README's pictures (`docs/images/`) are what `scripts/docs-images` makes from the committed
//! speakers: the script runs into a temporary directory with this build's binary, and every
//! committed PNG is compared with the one it made, with FLIP (as `tests/golden.rs` does); the
//! articulation reports beside them must be the same text. A failure writes `<name>-actual.png`
//! and `<name>-difference.png` into `target/docs-images-out/`. The negative control compares two
//! speakers' contact sheets, which must fail the same thresholds.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_talkinghead");

/// FLIP mean, and the FLIP value that 99.5 % of the pixels stay under: the thresholds of the
/// golden frames, which a 0.2 change of jaw_open fails.
const MEAN: f32 = 0.002;
const AT_995: f32 = 0.12;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// FLIP's mean and 99.5th percentile, and the error image (magma).
fn flip(reference: &image::RgbImage, actual: &image::RgbImage) -> (f32, f32, image::RgbImage) {
    let f = |img: &image::RgbImage| {
        nv_flip::FlipImageRgb8::with_data(img.width(), img.height(), img.as_raw())
    };
    let error = nv_flip::flip(f(reference), f(actual), nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let vis = error.apply_color_lut(&nv_flip::magma_lut());
    let diff = image::RgbImage::from_raw(vis.width(), vis.height(), vis.to_vec())
        .expect("FLIP's error image has its own size");
    let mut pool = nv_flip::FlipPool::from_image(&error);
    (pool.mean(), pool.get_percentile(0.995, false), diff)
}

fn rgb(path: &Path) -> image::RgbImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
        .into_rgb8()
}

fn files(dir: &Path, ext: &str) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(ext))
        .collect();
    v.sort();
    v
}

#[test]
fn the_committed_readme_images_are_what_the_script_makes() {
    if !common::require(
        cfg!(feature = "espeak"),
        "built without the espeak feature, which `say` needs",
    ) || !common::require_tool("bash")
    {
        return;
    }
    let committed = root().join("docs/images");
    let made = std::env::temp_dir().join(format!("th-docs-images-{}", std::process::id()));
    std::fs::remove_dir_all(&made).ok();
    let out = Command::new(root().join("scripts/docs-images"))
        .arg(&made)
        .env("TALKINGHEAD", BIN)
        .output()
        .expect("run scripts/docs-images");
    assert!(
        out.status.success(),
        "scripts/docs-images failed\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let pngs = files(&committed, ".png");
    assert_eq!(
        pngs,
        files(&made, ".png"),
        "docs/images/ and what scripts/docs-images makes hold different pictures"
    );
    for name in ["say-strip.png", "trajectory.png", "visemes-default.png"] {
        assert!(
            pngs.iter().any(|p| p == name),
            "docs/images/{name} is missing"
        );
    }
    let report = root().join("target/docs-images-out");
    let mut failures = Vec::new();
    for name in &pngs {
        let (want, got) = (rgb(&committed.join(name)), rgb(&made.join(name)));
        if want.dimensions() != got.dimensions() {
            failures.push(format!(
                "{name}: {:?} committed, {:?} made",
                want.dimensions(),
                got.dimensions()
            ));
            continue;
        }
        let (mean, p995, diff) = flip(&want, &got);
        eprintln!("{name}: FLIP mean {mean:.5}, 99.5 % of the pixels under {p995:.4}");
        if mean > MEAN || p995 > AT_995 {
            std::fs::create_dir_all(&report).unwrap();
            let stem = name.trim_end_matches(".png");
            got.save(report.join(format!("{stem}-actual.png"))).unwrap();
            diff.save(report.join(format!("{stem}-difference.png")))
                .unwrap();
            failures.push(format!(
                "{name}: FLIP mean {mean:.5} (at most {MEAN}), 99.5th percentile {p995:.4} (at most {AT_995}); see {}",
                report.display()
            ));
        }
    }
    let texts = files(&committed, ".txt");
    assert_eq!(
        texts,
        files(&made, ".txt"),
        "the articulation reports differ in number"
    );
    for name in &texts {
        let want = std::fs::read_to_string(committed.join(name)).unwrap();
        let got = std::fs::read_to_string(made.join(name)).unwrap();
        if want != got {
            failures.push(format!(
                "{name} differs from what `inspect --articulation` prints now:\n{got}"
            ));
        }
    }
    // Negative control: another speaker's sheet is not within the thresholds.
    let (mean, p995, _) = flip(
        &rgb(&committed.join("visemes-default.png")),
        &rgb(&made.join("visemes-m1.png")),
    );
    eprintln!("negative control (default against m1): FLIP mean {mean:.5}, 99.5 % under {p995:.4}");
    assert!(
        mean > MEAN || p995 > AT_995,
        "two different speakers pass the thresholds (mean {mean}, 99.5 % {p995})"
    );
    std::fs::remove_dir_all(&made).ok();
    assert!(
        failures.is_empty(),
        "the README's images drifted (regenerate them with scripts/docs-images):\n{}",
        failures.join("\n")
    );
}
