//! `talkinghead frame` end to end, on the synthetic test clone: deterministic output, the jaw
//! moves the lower face and not the forehead, protrusion changes the frame, the profile is another
//! view, and bad input gets one sentence and exit code 1.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use talkinghead::model::test_clone::write_test_clone;

fn workdir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("th-frame-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    write_test_clone(&dir.join("clone")).unwrap();
    dir
}

/// Runs `talkinghead frame` on the test clone in `dir`, or on the default speaker when `dir`
/// holds a file `use-default`.
fn frame(dir: &Path, out: &str, extra: &[&str]) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_talkinghead"));
    cmd.arg("frame");
    if !dir.join("use-default").exists() {
        cmd.arg("--speaker").arg(dir.join("clone"));
    }
    cmd.args(["--size", "128x128", "-o"])
        .arg(dir.join(out))
        .args(extra)
        .env("TALKINGHEAD_ADAPTER", "cpu")
        .output()
        .unwrap()
}

fn ok(o: &std::process::Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Mean absolute difference of the RGB bytes in rows `rows` of two images.
fn diff_rows(a: &Path, b: &Path, rows: std::ops::Range<u32>) -> f64 {
    let (a, b) = (
        image::open(a).unwrap().into_rgb8(),
        image::open(b).unwrap().into_rgb8(),
    );
    let mut sum = 0.0;
    let mut n = 0.0;
    for y in rows {
        for x in 0..a.width() {
            for c in 0..3 {
                sum += (a.get_pixel(x, y)[c] as f64 - b.get_pixel(x, y)[c] as f64).abs();
                n += 1.0;
            }
        }
    }
    sum / n
}

#[test]
fn frames_are_deterministic_and_respond_to_the_parameters() {
    responds(&workdir("ok"));
}

#[test]
fn default_speaker_frames_respond_to_the_parameters() {
    if !common::require_default_speaker() {
        return;
    }
    let dir = workdir("default");
    std::fs::write(dir.join("use-default"), "").unwrap();
    responds(&dir);
}

fn responds(dir: &Path) {
    let dir = dir.to_path_buf();
    ok(&frame(&dir, "a.png", &[]));
    ok(&frame(&dir, "b.png", &[]));
    assert_eq!(
        std::fs::read(dir.join("a.png")).unwrap(),
        std::fs::read(dir.join("b.png")).unwrap(),
        "two renders of the neutral frame differ"
    );
    ok(&frame(&dir, "open.png", &["--params", "jaw_open=1.5"]));
    let (n, open) = (dir.join("a.png"), dir.join("open.png"));
    // Rows 0..38 of 128 are the forehead, 62..100 the mouth and chin in the front view.
    let forehead = diff_rows(&n, &open, 0..38);
    let lower = diff_rows(&n, &open, 62..100);
    println!(
        "jaw_open=1.5: forehead differs by {forehead:.3}, lower face by {lower:.3} (mean |ΔRGB|)"
    );
    // The forehead's geometry stays; its colour moves by a hair, since the textures the jaw
    // blends in come from photos of the moving head, lit a little otherwise (0.062 levels of
    // mean |ΔRGB| measured on the default speaker).
    assert!(forehead < 0.1, "the forehead moved: {forehead}");
    assert!(lower > 1.0, "the lower face did not change: {lower}");

    ok(&frame(
        &dir,
        "round.png",
        &["--params", "lip_protrusion=1.5"],
    ));
    assert!(diff_rows(&n, &dir.join("round.png"), 0..128) > 0.05);
    ok(&frame(&dir, "u.png", &["--phoneme", "u"]));
    assert!(diff_rows(&n, &dir.join("u.png"), 0..128) > 0.05);
    ok(&frame(&dir, "profile.png", &["--view", "profile"]));
    assert!(diff_rows(&n, &dir.join("profile.png"), 0..128) > 5.0);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_input_gets_one_sentence() {
    let dir = workdir("bad");
    for (args, expect) in [
        (vec!["--params", "jaw=1"], "unknown parameter `jaw`"),
        (vec!["--phoneme", "zz"], "no target for the phoneme `zz`"),
        (
            vec!["--params", "jaw_open=9", "--check-range"],
            "outside the range",
        ),
    ] {
        let o = frame(&dir, "x.png", &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(expect), "{args:?}: {err}");
        assert_eq!(
            err.trim()
                .lines()
                .filter(|l| l.starts_with("error"))
                .count(),
            1,
            "{err}"
        );
    }
    std::fs::remove_file(dir.join("clone/textures/a.png")).unwrap();
    let o = frame(&dir, "x.png", &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(err.contains("a.png"), "{err}");
    let _ = std::fs::remove_dir_all(dir);
}
