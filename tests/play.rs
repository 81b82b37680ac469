//! The player end to end: the window under `xvfb-run` (its screenshot against the offscreen frame
//! of the same time, with FLIP), the message without a display, and `say -o` giving a video whose
//! sound lasts as long as the speech.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use talkinghead::model::test_clone::write_test_clone;
use talkinghead::model::SpeakerClone;
use talkinghead::params::NAMES;
use talkinghead::player::scene::BACKGROUND;
use talkinghead::render::{AdapterChoice, FrameRenderer, GpuContext, View};
use talkinghead::sound::Sound;

const BIN: &str = env!("CARGO_BIN_EXE_talkinghead");

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("th-play-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A triangle wave of period 2 s in 0..1, whose corners fall on CSV rows: linear interpolation
/// between rows is exact, so the parameters at any time are known here.
fn tri(t: f64) -> f64 {
    1.0 - ((t.rem_euclid(2.0)) - 1.0).abs()
}

fn params_of(x: f64) -> [f64; 6] {
    [2.0 * x - 1.0, 0.0, 1.0 - x, 0.5 * x, 0.0, 0.0]
}

fn ramp(t: f64) -> [f64; 6] {
    params_of(tri(t))
}

fn write_ramp(dir: &Path, seconds: f64) -> (PathBuf, PathBuf) {
    let csv = dir.join("ramp.csv");
    let mut s = format!("time,{}\n", NAMES.join(","));
    let n = (seconds * 100.0) as usize;
    for k in 0..n {
        let t = k as f64 / 100.0;
        let p = ramp(t);
        s.push_str(&format!(
            "{t},{},{},{},{},{},{}\n",
            p[0], p[1], p[2], p[3], p[4], p[5]
        ));
    }
    std::fs::write(&csv, s).unwrap();
    let wav = dir.join("ramp.wav");
    Sound {
        rate: 22050,
        channels: 1,
        samples: vec![0.0; (22050.0 * seconds) as usize],
        bits: 16,
        float: false,
    }
    .write_wav(&wav)
    .unwrap();
    (csv, wav)
}

fn flip_mean(a: &image::RgbaImage, b: &image::RgbaImage) -> f32 {
    let rgb = |i: &image::RgbaImage| {
        let d: Vec<u8> = i.pixels().flat_map(|p| [p[0], p[1], p[2]]).collect();
        nv_flip::FlipImageRgb8::with_data(i.width(), i.height(), &d)
    };
    let err = nv_flip::flip(rgb(a), rgb(b), nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    nv_flip::FlipPool::from_image(&err).mean()
}

/// The test clone, written once per test into `dir/clone`.
fn clone_in(dir: &Path) -> PathBuf {
    let d = dir.join("clone");
    write_test_clone(&d).unwrap();
    d
}

fn offscreen_of(clone_dir: &Path, params: [f64; 6], size: (u32, u32)) -> image::RgbaImage {
    let clone = SpeakerClone::load(clone_dir).unwrap();
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("a software adapter");
    // The renderer the window picks too (on lavapipe the CPU one).
    let mut r = FrameRenderer::with_context(ctx, &clone, View::Front, size, BACKGROUND).unwrap();
    r.set_texture_blend(clone.file.texture_blend);
    r.frame(&params)
}

/// `talkinghead [GLOBAL…] play CSV --speaker CLONE` in a virtual X display (`xvfb-run -a`, with
/// that screen, WxHxDEPTH, where one is given); the caller adds the play options.
fn play_in_xvfb(screen: Option<&str>, global: &[&str], csv: &Path, clone: &Path) -> Command {
    let mut c = Command::new("xvfb-run");
    c.arg("-a");
    if let Some(screen) = screen {
        c.args(["-s", &format!("-screen 0 {screen}")]);
    }
    c.arg(BIN)
        .args(global)
        .arg("play")
        .arg(csv)
        .arg("--speaker")
        .arg(clone);
    c
}

#[test]
fn window_screenshot_matches_the_offscreen_frame_of_its_time() {
    if !common::require_tool("xvfb-run") {
        return;
    }
    let dir = temp_dir("window");
    // ALSA's null device has no clock and takes samples as fast as they come; the player holds
    // it to the wall clock, so 20 frames (about a second) show a time of a few seconds at most.
    // Without that the whole sound went by at once.
    let seconds = 120.0;
    let (csv, wav) = write_ramp(&dir, seconds);
    let clone = clone_in(&dir);
    let shot = dir.join("s.png");
    let out = play_in_xvfb(Some("1024x768x24"), &[], &csv, &clone)
        .arg("--audio")
        .arg(&wav)
        // The offscreen frame it is compared with has no blinks, gaze or head motion.
        .args(["--still", "--frames", "20", "--screenshot"])
        .arg(&shot)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "play failed\n{stdout}\n{stderr}");
    assert!(stdout.contains("presented 20 frames"), "{stdout}");
    // On lavapipe the CPU renderer draws, and its frames go straight into the window's pixels.
    assert!(stdout.contains("present mode pixels"), "{stdout}");
    let t: f64 = stdout
        .lines()
        .find_map(|l| l.split("shows t = ").nth(1))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no time printed: {stdout}"));
    assert!(
        (0.0..5.0).contains(&t),
        "after 20 frames the clock shows t = {t} s"
    );
    let got = image::open(&shot).unwrap().to_rgba8();
    assert_eq!(got.dimensions(), (640, 480));
    // Past the last row (t = seconds − 0.01) the trajectory holds that row.
    let t_row = t.min(seconds - 0.01);
    let want = offscreen_of(&clone, ramp(t_row), got.dimensions());
    let mean = flip_mean(&want, &got);
    eprintln!("screenshot at t = {t:.4} s: FLIP mean {mean:.5}");
    assert!(mean < 0.001, "FLIP mean {mean} at t = {t}");
    // Negative control: the jaw opened 0.2 more (0.1 s away on the wave) must not pass.
    let x = tri(t_row);
    let x_other = if x > 0.5 { x - 0.1 } else { x + 0.1 };
    let other = offscreen_of(&clone, params_of(x_other), got.dimensions());
    let wrong = flip_mean(&other, &got);
    eprintln!("negative control (0.1 s away): FLIP mean {wrong:.5}");
    assert!(wrong > 0.001, "a frame 0.1 s away passes too ({wrong})");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_window_holds_its_memory_flat_over_frames() {
    // Each frame the window is given (the CPU renderer's frames copied into the surface, or the
    // GPU's passes) must be freed: a frame of 640×480 left behind is 1.2 MB, so 240 frames more
    // than a short run would show as ~280 MB more at the peak.
    if !common::require_tool("xvfb-run") {
        return;
    }
    let dir = temp_dir("memory");
    let (csv, _) = write_ramp(&dir, 0.5);
    let clone = clone_in(&dir);
    let peak = |frames: u32, raster: &str, present: &str| -> f64 {
        let out = play_in_xvfb(Some("800x600x24"), &["--raster", raster], &csv, &clone)
            .env("TALKINGHEAD_PRESENT", present)
            .args(["--loop", "--stats", "--size", "640x480", "--frames"])
            .arg(frames.to_string())
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{stdout}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        stdout
            .lines()
            .find_map(|l| l.strip_prefix("memory: peak resident "))
            .and_then(|v| v.trim_end_matches(" MB").parse().ok())
            .unwrap_or_else(|| panic!("no peak memory in {stdout}"))
    };
    // The CPU's frames written into the window's pixels, or copied into the GPU's surface; the
    // GPU's passes.
    for (raster, present) in [("cpu", "pixels"), ("cpu", "surface"), ("gpu", "surface")] {
        let (short, long) = (peak(20, raster, present), peak(260, raster, present));
        let what = format!("{raster} through the {present}");
        eprintln!("{what}: peak {short:.1} MB after 20 frames, {long:.1} MB after 260");
        assert!(
            long - short < 40.0,
            "{what}: peak {short:.1} MB after 20 frames, {long:.1} MB after 260"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn without_audio_the_clock_is_monotonic_and_says_so() {
    if !common::require_tool("xvfb-run") {
        return;
    }
    let dir = temp_dir("mono");
    let (csv, _) = write_ramp(&dir, 0.5);
    let clone = clone_in(&dir);
    let out = play_in_xvfb(None, &[], &csv, &clone)
        .args(["--frames", "3"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("monotonic"), "{stdout}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn without_a_display_play_says_so_and_points_to_render() {
    let dir = temp_dir("nodisplay");
    let (csv, _) = write_ramp(&dir, 0.2);
    let clone = clone_in(&dir);
    let out = Command::new(BIN)
        .arg("play")
        .arg(&csv)
        .arg("--speaker")
        .arg(&clone)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no display"), "{stderr}");
    assert!(stderr.contains("talkinghead render"), "{stderr}");
    assert!(stderr.contains("xvfb-run -a"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_bad_trajectory_is_one_clear_error() {
    let dir = temp_dir("bad");
    let csv = dir.join("bad.csv");
    std::fs::write(&csv, format!("time,{}\n0,1,2,3\n", NAMES.join(","))).unwrap();
    let clone = clone_in(&dir);
    let out = Command::new(BIN)
        .arg("play")
        .arg(&csv)
        .arg("--speaker")
        .arg(&clone)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("bad.csv:2"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[cfg(feature = "espeak")]
#[test]
fn say_to_mp4_has_sound_as_long_as_the_speech() {
    if !common::require_tool("ffmpeg") || !common::require_tool("ffprobe") {
        return;
    }
    let dir = temp_dir("say");
    let mp4 = dir.join("x.mp4");
    let clone = clone_in(&dir);
    let out = Command::new(BIN)
        .args(["say", "bonjour", "--size", "160x120", "--speaker"])
        .arg(&clone)
        .arg("-o")
        .arg(&mp4)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let speech = talkinghead::player::espeak::synthesize("bonjour", "fr")
        .unwrap()
        .pcm
        .duration();
    let probe = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "a:0"])
        .args(["-show_entries", "stream=duration", "-of", "csv=p=0"])
        .arg(&mp4)
        .output()
        .unwrap();
    let audio: f64 = String::from_utf8_lossy(&probe.stdout)
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("no audio stream in {}", mp4.display()));
    eprintln!("speech {speech:.4} s, audio stream {audio:.4} s");
    // AAC frames are 1024 samples: allow one (23 ms at 44.1 kHz, 46 ms at 22 kHz).
    assert!(
        (audio - speech).abs() < 0.05,
        "audio {audio} s vs speech {speech} s"
    );
    std::fs::remove_dir_all(&dir).ok();
}
