//! The non-articulatory channels (blinks, gaze, head motion): deterministic for a seed, drawn
//! on the GPU with the speaker's Face Units, at a human blink rate that never covers a bilabial
//! closure's centre, and never touching the six parameters; their flags and list columns.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use image::RgbaImage;
use talkinghead::channels::{
    ChannelOptions, Channels, Envelope, Pose, CONVERSATION_BLINKS_PER_MIN, REST_BLINKS_PER_MIN,
};
use talkinghead::experiment::backend::GpuSource;
use talkinghead::experiment::stimuli::{parse_row, Defaults};
use talkinghead::experiment::stimulus::{render_stimulus, Conditions, Output};
use talkinghead::experiment::{ExperimentError, Fps, FrameSource, ParamSource};
use talkinghead::model::{default_speaker_dir, SpeakerClone};
use talkinghead::params::{Params, NEUTRAL};
use talkinghead::phonetics::{load_script, LoadOptions, SpeakerModel};
use talkinghead::render::View;
use talkinghead::utterance::{self, Speaker, Utterance};

const BG: [u8; 3] = [0x30, 0x33, 0x38];

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("th-channels-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A `.pho` script of `seconds` of [a b a l a m a l a p …]: a bilabial every 0.6 s.
fn bilabial_script(dir: &Path, seconds: f64) -> PathBuf {
    let mut text = String::from("_ 100\n");
    let mut t = 0.1;
    let cons = ["b", "m", "p"];
    let mut k = 0;
    while t < seconds - 0.4 {
        text.push_str(&format!("a 200\n{} 100\na 200\nl 100\n", cons[k % 3]));
        t += 0.6;
        k += 1;
    }
    text.push_str("a 200\n_ 200\n");
    let p = dir.join("bilabials.pho");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn sixty_seconds_blink_at_a_human_rate_and_never_on_a_bilabial_centre() {
    let d = tmp("rate");
    let script = load_script(&bilabial_script(&d, 60.0), &LoadOptions::default()).unwrap();
    let traj = SpeakerModel::default_table()
        .trajectory(&script, false)
        .unwrap();
    let closures = traj.lip_closures();
    assert!(
        closures.len() > 90,
        "{} bilabial closures in 60 s",
        closures.len()
    );
    // Between half the resting rate and one and a half times the conversation rate
    // (Bentivoglio et al. 1997: 17/min at rest, 26/min in conversation).
    let (lo, hi) = (0.5 * REST_BLINKS_PER_MIN, 1.5 * CONVERSATION_BLINKS_PER_MIN);
    let mut rates = Vec::new();
    for seed in 0..20 {
        let c = Channels::generate(&ChannelOptions::all(seed), 60.0, &closures, None);
        let blinks: Vec<_> = c.blinks().iter().filter(|b| b.start < 60.0).collect();
        let rate = blinks.len() as f64;
        assert!(
            (lo..=hi).contains(&rate),
            "seed {seed}: {rate} blinks in 60 s, outside {lo}..{hi}"
        );
        rates.push(rate);
        for b in &blinks {
            assert!(
                (0.1..=0.4).contains(&b.duration),
                "a blink of {} s",
                b.duration
            );
            for &(a, z) in &closures {
                let centre = 0.5 * (a + z);
                assert!(
                    !b.covers(centre),
                    "seed {seed}: the blink {:.3}..{:.3} s covers the bilabial centre {centre:.3} s",
                    b.start,
                    b.end()
                );
                assert_eq!(c.at(centre).blink, [0.0, 0.0]);
            }
        }
    }
    let mean = rates.iter().sum::<f64>() / rates.len() as f64;
    println!("blinks per minute over 20 seeds: mean {mean:.1}, {rates:?}");
    assert!(
        (0.75 * CONVERSATION_BLINKS_PER_MIN..=1.25 * CONVERSATION_BLINKS_PER_MIN).contains(&mean)
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn head_motion_stays_in_its_limits_and_follows_the_envelope() {
    // A sound that is loud for 0.5 s, quiet for 0.5 s, 20 times.
    let rate = 16_000;
    let samples: Vec<f32> = (0..rate * 20)
        .map(|i| {
            let t = i as f64 / rate as f64;
            let loud = (t % 1.0) < 0.5;
            let a = if loud { 0.5 } else { 0.005 };
            (a * (std::f64::consts::TAU * 180.0 * t).sin()) as f32
        })
        .collect();
    let env = Envelope::from_samples(&samples, 1, rate as u32);
    let c = Channels::generate(
        &ChannelOptions {
            head_motion: true,
            seed: 5,
            ..ChannelOptions::OFF
        },
        20.0,
        &[],
        Some(&env),
    );
    let (mut loud, mut quiet) = (Vec::new(), Vec::new());
    for k in 0..2000 {
        let t = k as f64 * 0.01;
        let p = c.at(t);
        for (v, lim) in p
            .head_deg
            .iter()
            .zip(talkinghead::channels::HEAD_LIMITS_DEG)
        {
            assert!(v.abs() as f64 <= lim, "{v}° beyond {lim}° at {t} s");
        }
        assert_eq!(p.blink, [0.0, 0.0]);
        assert_eq!(p.gaze_deg, [0.0, 0.0]);
        // Away from the edges of the 200 ms smoothing.
        let phase = t % 1.0;
        if (0.15..0.35).contains(&phase) {
            loud.push(p.head_deg[0] as f64);
        } else if (0.65..0.85).contains(&phase) {
            quiet.push(p.head_deg[0] as f64);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "pitch: {:.2}° while loud, {:.2}° while quiet",
        mean(&loud),
        mean(&quiet)
    );
    assert!(mean(&loud) - mean(&quiet) > 1.0);
}

/// Records the parameters and poses it is asked to draw.
struct Recorder {
    params: Vec<Params>,
    poses: Vec<Pose>,
}

impl FrameSource for Recorder {
    fn size(&self) -> (u32, u32) {
        (8, 8)
    }
    fn frame(&mut self, p: &Params) -> Result<RgbaImage, ExperimentError> {
        self.frame_posed(p, &Pose::REST)
    }
    fn check_channels(&self, _: &ChannelOptions) -> Result<(), ExperimentError> {
        Ok(())
    }
    fn frame_posed(&mut self, p: &Params, pose: &Pose) -> Result<RgbaImage, ExperimentError> {
        self.params.push(*p);
        self.poses.push(*pose);
        Ok(RgbaImage::new(8, 8))
    }
}

fn record(track: &dyn ParamSource, channels: ChannelOptions, out: &Path) -> Recorder {
    let mut rec = Recorder {
        params: Vec::new(),
        poses: Vec::new(),
    };
    let cond = Conditions {
        channels,
        ..Conditions::default()
    };
    render_stimulus(
        &mut rec,
        track,
        None,
        Fps::new(50),
        &cond,
        &Output::Dir(out.to_path_buf()),
        &mut |_| {},
    )
    .unwrap();
    rec
}

#[test]
fn the_six_parameters_are_the_same_with_the_channels_on_and_off() {
    let d = tmp("six");
    let script = load_script(&bilabial_script(&d, 6.0), &LoadOptions::default()).unwrap();
    let traj = SpeakerModel::default_table()
        .trajectory(&script, false)
        .unwrap();
    let off = record(&traj, ChannelOptions::OFF, &d.join("off"));
    let on = record(&traj, ChannelOptions::all(9), &d.join("on"));
    assert!(off.params.len() >= 300, "{} frames", off.params.len());
    assert_eq!(off.params, on.params);
    assert!(off.poses.iter().all(Pose::is_rest));
    assert!(on.poses.iter().any(|p| p.blink[0] > 0.9));
    assert!(on.poses.iter().any(|p| p.gaze_deg != [0.0, 0.0]));
    assert!(on.poses.iter().any(|p| p.head_deg != [0.0, 0.0, 0.0]));
    // The same seed again: the same poses.
    let again = record(&traj, ChannelOptions::all(9), &d.join("again"));
    assert_eq!(on.poses, again.poses);
    std::fs::remove_dir_all(&d).ok();
}

fn default_clone() -> SpeakerClone {
    SpeakerClone::load(&default_speaker_dir()).expect("the default speaker")
}

fn gpu_source(clone: SpeakerClone, size: (u32, u32)) -> GpuSource {
    GpuSource::new(clone, View::Front, size, BG).expect("a GPU adapter (lavapipe)")
}

/// The box around the eyes' feature points (MPEG-4 group 3), padded, in pixels.
fn eye_box(src: &mut GpuSource) -> (u32, u32, u32, u32) {
    let pts = src.feature_points(&NEUTRAL).unwrap();
    let eyes: Vec<[f32; 2]> = pts
        .iter()
        .filter(|(n, _)| n.starts_with("3."))
        .map(|(_, p)| *p)
        .collect();
    assert!(eyes.len() >= 4, "eye feature points: {eyes:?}");
    let (w, h) = src.size();
    let x0 = eyes.iter().map(|p| p[0]).fold(f32::MAX, f32::min) - 6.0;
    let x1 = eyes.iter().map(|p| p[0]).fold(f32::MIN, f32::max) + 6.0;
    let y0 = eyes.iter().map(|p| p[1]).fold(f32::MAX, f32::min) - 6.0;
    let y1 = eyes.iter().map(|p| p[1]).fold(f32::MIN, f32::max) + 6.0;
    (
        x0.max(0.0) as u32,
        y0.max(0.0) as u32,
        (x1 as u32).min(w - 1),
        (y1 as u32).min(h - 1),
    )
}

fn region(img: &RgbaImage, (x0, y0, x1, y1): (u32, u32, u32, u32)) -> Vec<u8> {
    let mut out = Vec::new();
    for y in y0..=y1 {
        for x in x0..=x1 {
            out.extend_from_slice(&img.get_pixel(x, y).0);
        }
    }
    out
}

#[test]
fn blinks_close_the_eyes_on_the_gpu_and_without_them_the_eyes_are_the_neutrals() {
    use talkinghead::render::{
        offscreen::srgb_to_linear, AdapterChoice, FrameRenderer, GpuContext,
    };
    let clone = default_clone();
    let utt = Utterance::load(
        &repo().join("assets/demo/aba.ron"),
        Speaker::Clone(&clone),
        false,
    )
    .unwrap();
    let size = (160, 160);
    // The same clone drawn without any Face Units: what the face is with no channels at all.
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("a GPU adapter (lavapipe)");
    let mut plain =
        FrameRenderer::with_context(ctx, &clone, View::Front, size, srgb_to_linear(BG)).unwrap();
    let mut src = gpu_source(clone, size);
    let eyes = eye_box(&mut src);
    let neutral = plain.frame(&NEUTRAL);
    let eye_neutral = region(&neutral, eyes);
    // Blinks off: at rest the eyes are the neutral's, and while the mouth moves every frame is
    // the frame without channels (the articulation's own targets are all that moves).
    assert_eq!(
        region(&src.frame_posed(&NEUTRAL, &Pose::REST).unwrap(), eyes),
        eye_neutral
    );
    let mut mouth_moved = false;
    for k in 0..16 {
        let p = utt.track.at(k as f64 * 0.02);
        let img = src.frame_posed(&p, &Pose::REST).unwrap();
        assert!(
            img == plain.frame(&p),
            "frame {k} differs from the frame without channels"
        );
        mouth_moved |= img != neutral;
    }
    assert!(mouth_moved, "the mouth did not move");
    // Closed lids change the eye region.
    let closed = Pose {
        blink: [1.0, 1.0],
        ..Pose::REST
    };
    let img = src.frame_posed(&NEUTRAL, &closed).unwrap();
    let changed = region(&img, eyes)
        .chunks(4)
        .zip(eye_neutral.chunks(4))
        .filter(|(a, b)| a != b)
        .count();
    println!("closed lids: {changed} pixels of the eye region changed");
    assert!(
        changed > 50,
        "{changed} pixels changed with the lids closed"
    );
    // The same pose again gives the same bytes.
    assert!(src.frame_posed(&NEUTRAL, &closed).unwrap() == img);
}

#[test]
fn gpu_deformation_with_the_channels_matches_the_cpu_reference() {
    use talkinghead::render::{
        deform_cpu_posed, head_pivot, AdapterChoice, DeformData, GpuContext, GpuDeform,
    };
    let clone = default_clone();
    let units = utterance::face_units(&clone).unwrap();
    assert!(units.has_gaze());
    let data = DeformData::with_units(&clone.mesh, Some(&units));
    let pivot = head_pivot(&clone);
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("a GPU adapter (lavapipe)");
    let gpu = GpuDeform::with_pivot(&ctx.device, &data, pivot);
    let params = [0.8, -0.3, 0.2, 0.5, -0.4, 0.1];
    let pose = Pose {
        blink: [0.6, 0.4],
        gaze_deg: [5.0, -3.0],
        head_deg: [2.0, -3.0, 1.0],
    };
    let got = gpu.run_and_read_posed(&ctx.device, &ctx.queue, &params, &pose);
    let want = deform_cpu_posed(&data, &params, &pose, pivot);
    let rest = deform_cpu_posed(&data, &params, &Pose::REST, pivot);
    assert_eq!(got.len(), want.len());
    let mut worst = 0.0f32;
    for (g, w) in got.iter().zip(&want) {
        for c in 0..3 {
            worst = worst.max((g.position[c] - w.position[c]).abs());
        }
    }
    assert!(worst < 1e-3, "GPU and CPU differ by {worst} mm");
    let moved = want
        .iter()
        .zip(&rest)
        .filter(|(a, b)| a.position != b.position)
        .count();
    assert!(moved > 1000, "{moved} vertices moved with the pose");
    // At rest the units add nothing: the same as the deformation without units.
    let plain = DeformData::from_mesh(&clone.mesh);
    let a = deform_cpu_posed(&plain, &params, &Pose::REST, pivot);
    let b = deform_cpu_posed(&data, &params, &Pose::REST, pivot);
    assert_eq!(a, b);
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_talkinghead"))
}

fn frames_of(dir: &Path) -> Vec<Vec<u8>> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    names.sort();
    names
        .iter()
        .map(|p| image::open(p).unwrap().to_rgba8().into_raw())
        .collect()
}

fn render(script: &Path, out: &Path, flags: &[&str]) {
    let o = bin()
        .arg("render")
        .arg(script)
        .arg("-o")
        .arg(out)
        .args(["--size", "96x96", "--fps", "25"])
        .args(flags)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "render {flags:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn render_flags_seeded_blinks_give_the_same_bytes_and_off_is_the_default() {
    let d = tmp("cli");
    // 3 s of speech: blinks at 26/min all but surely fall in it; checked below.
    let script = bilabial_script(&d, 3.0);
    let flags = ["--blink", "--seed", "4"];
    render(&script, &d.join("a"), &flags);
    render(&script, &d.join("b"), &flags);
    render(&script, &d.join("off"), &[]);
    render(&script, &d.join("still"), &["--still"]);
    let (a, b, off, still) = (
        frames_of(&d.join("a")),
        frames_of(&d.join("b")),
        frames_of(&d.join("off")),
        frames_of(&d.join("still")),
    );
    assert_eq!(a.len(), off.len());
    assert!(a == b, "two runs with blinks and seed 4 differ");
    assert!(off == still, "render's default is not all channels off");
    let differing = a.iter().zip(&off).filter(|(x, y)| x != y).count();
    let blinks = {
        let s = load_script(&script, &LoadOptions::default()).unwrap();
        let m = SpeakerModel::load(&default_speaker_dir()).unwrap();
        let t = m.trajectory(&s, false).unwrap();
        let c = Channels::generate(
            &ChannelOptions {
                blink: true,
                seed: 4,
                ..ChannelOptions::OFF
            },
            t.duration(),
            &t.lip_closures(),
            None,
        );
        c.blinks().iter().filter(|b| b.start < t.duration()).count()
    };
    assert!(blinks > 0, "seed 4 has no blink in 3 s");
    assert!(differing > 0, "{blinks} blinks but no frame changed");
    println!("{blinks} blinks, {differing} of {} frames differ", a.len());

    // --still conflicts with a channel turned on.
    let o = bin()
        .args(["render", "x.pho", "-o", "y", "--still", "--blink"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--still"));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn help_documents_the_channel_flags() {
    for cmd in ["render", "play", "experiment"] {
        let o = bin().args([cmd, "--help"]).output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        for flag in [
            "--blink",
            "--no-blink",
            "--gaze",
            "--head-motion",
            "--seed",
            "--still",
        ] {
            assert!(text.contains(flag), "`{cmd} --help` lacks {flag}");
        }
    }
}

#[test]
fn list_columns_switch_the_channels() {
    let d = tmp("columns");
    std::fs::write(d.join("s.pho"), "_ 100\na 100\n").unwrap();
    let row = |cells: &[(&'static str, &'static str)], defaults: &Defaults| {
        let mut m: BTreeMap<&str, &str> = BTreeMap::new();
        m.insert("id", "x1");
        m.insert("script", "s.pho");
        for (k, v) in cells {
            m.insert(k, v);
        }
        parse_row(0, 2, &m, &d, defaults)
    };
    let plain = row(&[], &Defaults::default()).unwrap();
    assert_eq!(
        (
            plain.channels.blink,
            plain.channels.gaze,
            plain.channels.head_motion
        ),
        (false, false, false)
    );
    let on = row(
        &[
            ("blink", "on"),
            ("gaze", "1"),
            ("head_motion", "yes"),
            ("seed", "42"),
        ],
        &Defaults::default(),
    )
    .unwrap();
    assert_eq!(
        on.channels,
        ChannelOptions {
            blink: true,
            gaze: true,
            head_motion: true,
            seed: 42
        }
    );
    let cells: BTreeMap<_, _> = on.condition_cells().into_iter().collect();
    assert_eq!(cells["blink"], "on");
    assert_eq!(cells["head_motion"], "on");
    assert_eq!(cells["seed"], "42");
    // The default seed comes from the id, the same every run.
    assert_eq!(
        plain.channels.seed,
        row(&[], &Defaults::default()).unwrap().channels.seed
    );
    // Defaults from the command line, overridden by a cell.
    let defaults = Defaults {
        channels: ChannelOptions::all(0),
        seed: Some(7),
        ..Defaults::default()
    };
    let r = row(&[("gaze", "off")], &defaults).unwrap();
    assert_eq!(
        r.channels,
        ChannelOptions {
            blink: true,
            gaze: false,
            head_motion: true,
            seed: 7
        }
    );
    let bad = row(&[("blink", "sometimes")], &Defaults::default()).unwrap_err();
    assert!(bad.contains("blink") && bad.contains("sometimes"), "{bad}");
    let bad = row(&[("seed", "-3")], &Defaults::default()).unwrap_err();
    assert!(bad.contains("seed"), "{bad}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn experiment_records_the_channels_in_the_manifest_and_repeats_its_bytes() {
    if !common::require_tool("ffmpeg") {
        return;
    }
    let d = tmp("experiment");
    let script = bilabial_script(&d, 1.5);
    std::fs::write(
        d.join("list.csv"),
        format!(
            "id,script,size,fps,blink,gaze,head_motion,seed\nwith,{},64x64,25,on,on,on,3\nwithout,{},64x64,25,,,,\n",
            script.file_name().unwrap().to_string_lossy(),
            script.file_name().unwrap().to_string_lossy()
        ),
    )
    .unwrap();
    let run = |out: &str| {
        let o = bin()
            .arg("experiment")
            .arg(d.join("list.csv"))
            .arg("-o")
            .arg(d.join(out))
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "experiment: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join(out).join("manifest.json")).unwrap())
                .unwrap();
        m
    };
    let a = run("a");
    let b = run("b");
    let entries = a["entries"].as_array().unwrap();
    let with = &entries[0];
    assert_eq!(with["blink"], "on");
    assert_eq!(with["gaze"], "on");
    assert_eq!(with["head_motion"], "on");
    assert_eq!(with["seed"], "3");
    let without = &entries[1];
    assert_eq!(without["blink"], "off");
    assert_eq!(without["head_motion"], "off");
    let csv = std::fs::read_to_string(d.join("a/manifest.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for c in ["blink", "gaze", "head_motion", "seed"] {
        assert!(header.split(',').any(|h| h == c), "manifest.csv lacks {c}");
    }
    for (x, y) in entries.iter().zip(b["entries"].as_array().unwrap()) {
        assert_eq!(x["file_sha256"], y["file_sha256"], "{}", x["id"]);
        assert_eq!(x["frames_sha256"], y["frames_sha256"], "{}", x["id"]);
    }
    assert_ne!(entries[0]["frames_sha256"], entries[1]["frames_sha256"]);
    std::fs::remove_dir_all(&d).ok();
}
