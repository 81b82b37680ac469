//! `talkinghead render` and `talkinghead experiment` end to end on the synthetic test clone with
//! the real renderer (lavapipe): what ffprobe sees, the PNG-directory output, bad rows, and the
//! same frames for any --jobs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use talkinghead::experiment::manifest::Manifest;
use talkinghead::model::test_clone::write_test_clone;

fn workdir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("th-expcli-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    write_test_clone(&dir.join("clone")).unwrap();
    // 0.4 s of jaw movement at 25 rows/s, and 0.4 s of a 440 Hz tone.
    let mut csv =
        String::from("time,jaw_open,jaw_advance,lip_protrusion,lip_opening,lip_raise,larynx\n");
    for k in 0..10 {
        let t = k as f64 / 25.0;
        csv.push_str(&format!("{t},{},0,0,0,0,0\n", (t * 10.0).sin()));
    }
    std::fs::write(dir.join("traj.csv"), csv).unwrap();
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: 16000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(dir.join("tone.wav"), spec).unwrap();
    for i in 0..6400 {
        let v = (2.0 * std::f64::consts::PI * 440.0 * i as f64 / 16000.0).sin();
        w.write_sample((v * 8000.0) as i16).unwrap();
    }
    w.finalize().unwrap();
    std::fs::write(
        dir.join("pa.ron"),
        r#"PhonemeScript(language: "fr", alphabet: Sampa, audio: Some("tone.wav"), phones: [
            (phone: "_", start: 0.0, end: 0.1), (phone: "p", start: 0.1, end: 0.18),
            (phone: "a", start: 0.18, end: 0.34), (phone: "_", start: 0.34, end: 0.4)])"#,
    )
    .unwrap();
    dir
}

fn talkinghead(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .current_dir(dir)
        .args(args)
        .env("TALKINGHEAD_ADAPTER", "cpu")
        .output()
        .unwrap()
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn probe(path: &Path, stream: &str, entries: &str) -> String {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", stream])
        .args(["-show_entries", entries, "-of", "default=nw=1:nk=1"])
        .arg(path)
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

#[test]
fn render_writes_an_mp4_and_a_frame_directory() {
    let d = workdir("render");
    let o = talkinghead(
        &d,
        &[
            "render",
            "traj.csv",
            "--audio",
            "tone.wav",
            "--speaker",
            "clone",
            "--size",
            "64x48",
            "--fps",
            "25",
            "-o",
            "out.mp4",
        ],
    );
    ok(&o);
    let v = d.join("out.mp4");
    assert_eq!(probe(&v, "v:0", "stream=r_frame_rate"), "25/1");
    assert_eq!(probe(&v, "v:0", "stream=nb_read_frames"), "10");
    assert_eq!(probe(&v, "v:0", "stream=width,height"), "64\n48");
    assert_eq!(probe(&v, "a:0", "stream=codec_name"), "aac");
    let first = std::fs::read(&v).unwrap();
    ok(&talkinghead(
        &d,
        &[
            "render",
            "traj.csv",
            "--audio",
            "tone.wav",
            "--speaker",
            "clone",
            "--size",
            "64x48",
            "--fps",
            "25",
            "-o",
            "out.mp4",
        ],
    ));
    assert_eq!(
        std::fs::read(&v).unwrap(),
        first,
        "the same input gives the same file"
    );

    ok(&talkinghead(
        &d,
        &[
            "render",
            "traj.csv",
            "--speaker",
            "clone",
            "--size",
            "32x32",
            "--fps",
            "50",
            "-o",
            "frames",
        ],
    ));
    let n = std::fs::read_dir(d.join("frames")).unwrap().count();
    assert_eq!(
        n,
        20 + 1,
        "20 PNGs at 50 fps for 0.4 s, and audio.wav (silence)"
    );
    // The jaw moves: frames differ.
    let a = std::fs::read(d.join("frames/frame_00000.png")).unwrap();
    let b = std::fs::read(d.join("frames/frame_00007.png")).unwrap();
    assert_ne!(a, b);

    let bad = talkinghead(
        &d,
        &["render", "nothere.csv", "--speaker", "clone", "-o", "x.mp4"],
    );
    assert_eq!(bad.status.code(), Some(1));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("nothere.csv"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn experiment_reports_bad_rows_and_jobs_agree() {
    let d = workdir("list");
    std::fs::write(
        d.join("list.csv"),
        "id,script,audio,speaker,size,fps,mask,av_offset_ms\n\
         plain,traj.csv,tone.wav,clone,64x48,25,,\n\
         script,pa.ron,,clone,64x48,25,,\n\
         masked,traj.csv,tone.wav,clone,64x48,25,mouth,40\n\
         upper,traj.csv,,clone,64x48,25,upper-face,\n\
         nobody,traj.csv,tone.wav,no-such-speaker,64x48,25,,\n\
         negfps,traj.csv,tone.wav,clone,64x48,-25,,\n\
         oddsize,traj.csv,tone.wav,clone,63x48,25,,\n",
    )
    .unwrap();
    let one = talkinghead(&d, &["experiment", "list.csv", "-o", "j1", "--jobs", "1"]);
    assert_eq!(one.status.code(), Some(1));
    let err = String::from_utf8_lossy(&one.stderr);
    assert!(err.contains("row 5 (line 6), id nobody"), "{err}");
    assert!(err.contains("row 6 (line 7), id negfps"), "{err}");
    assert!(
        err.contains("row 7 (line 8), id oddsize") && err.contains("even"),
        "{err}"
    );
    assert!(err.contains("3 of 7 stimuli failed"), "{err}");
    let out = String::from_utf8_lossy(&one.stdout);
    assert!(out.contains("4 rendered"), "{out}");
    let two = talkinghead(&d, &["experiment", "list.csv", "-o", "j2", "--jobs", "2"]);
    assert_eq!(two.status.code(), Some(1));
    let m1 = Manifest::read(&d.join("j1")).unwrap().unwrap();
    let m2 = Manifest::read(&d.join("j2")).unwrap().unwrap();
    assert_eq!(m1.entries.len(), 4);
    // A phoneme script brings its own sound; its 0.4 s are 10 frames at 25 fps.
    let sc = m1.entries.iter().find(|e| e.id == "script").unwrap();
    assert_eq!(
        (sc.audio_source.as_str(), sc.audio.as_str(), sc.frames),
        ("script", "tone.wav", 10)
    );
    let v = d.join("j1/script.mp4");
    assert_eq!(probe(&v, "v:0", "stream=nb_read_frames"), "10");
    assert_eq!(probe(&v, "a:0", "stream=codec_name"), "aac");
    assert_eq!(m2.entries.len(), 4, "{:?}", m2.failed);
    for (a, b) in m1.entries.iter().zip(&m2.entries) {
        assert_eq!(a.id, b.id);
        assert_eq!(a.frames_sha256, b.frames_sha256, "{}", a.id);
        assert_eq!(a.file_sha256, b.file_sha256, "{}", a.id);
    }
    let frames = |id: &str| {
        m1.entries
            .iter()
            .find(|e| e.id == id)
            .unwrap()
            .frames_sha256
            .clone()
    };
    assert_ne!(frames("plain"), frames("masked"));
    assert_ne!(frames("masked"), frames("upper"));

    // An unknown column stops everything before rendering.
    std::fs::write(d.join("bad.csv"), "id,script,colour\na,traj.csv,red\n").unwrap();
    let o = talkinghead(&d, &["experiment", "bad.csv", "-o", "jb"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown column `colour`"));
    assert!(!d.join("jb").exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_killed_experiment_resumes_without_redoing_what_it_finished() {
    use talkinghead::experiment::manifest::{Entry, JOURNAL_NAME};
    let d = workdir("kill");
    let mut csv =
        String::from("time,jaw_open,jaw_advance,lip_protrusion,lip_opening,lip_raise,larynx\n");
    for k in 0..=60 {
        let t = k as f64 / 25.0;
        csv.push_str(&format!("{t},{},0,0,0,0,0\n", (t * 7.0).sin()));
    }
    std::fs::write(d.join("long.csv"), csv).unwrap();
    let mut list = String::from("id,script,audio,speaker,size,fps,av_offset_ms\n");
    for (k, off) in [0, 120, -80, 40].iter().enumerate() {
        list.push_str(&format!("s{k},long.csv,tone.wav,clone,64x48,25,{off}\n"));
    }
    std::fs::write(d.join("list.csv"), list).unwrap();
    let journal = d.join("out").join(JOURNAL_NAME);
    let finished = |text: &str| -> Vec<Entry> {
        text.lines()
            .filter(|l| !l.is_empty())
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect()
    };

    let mut child = Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .current_dir(&d)
        .args(["experiment", "list.csv", "-o", "out"])
        .env("TALKINGHEAD_ADAPTER", "cpu")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    loop {
        let text = std::fs::read_to_string(&journal).unwrap_or_default();
        if !finished(&text).is_empty() {
            break;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before a stimulus was in its journal");
        }
        assert!(
            start.elapsed().as_secs() < 600,
            "no stimulus finished in 600 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run finished before it could be killed: make the stimuli longer"
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let out = d.join("out");
    assert!(!out.join("manifest.json").exists(), "killed before the end");
    let done = finished(&std::fs::read_to_string(&journal).unwrap());
    assert!(
        !done.is_empty() && done.len() < 4,
        "{} finished",
        done.len()
    );
    for e in &done {
        let f = out.join(&e.output);
        assert_eq!(
            talkinghead::experiment::sha256_file(&f).unwrap(),
            e.file_sha256,
            "{} is whole",
            e.id
        );
    }

    let again = talkinghead(&d, &["experiment", "list.csv", "-o", "out"]);
    ok(&again);
    let said = String::from_utf8_lossy(&again.stdout);
    let n = done.len();
    assert!(
        said.contains(&format!("{} rendered", 4 - n))
            && said.contains(&format!("{n} already up to date")),
        "{said}"
    );
    assert!(!journal.exists());
    let m = Manifest::read(&out).unwrap().unwrap();
    assert_eq!(m.entries.len(), 4);
    for e in &done {
        let now = m.entries.iter().find(|x| x.id == e.id).unwrap();
        assert_eq!(now, e, "{} was kept as it was", e.id);
    }
    // The same as a run that was never killed.
    ok(&talkinghead(&d, &["experiment", "list.csv", "-o", "clean"]));
    let clean = Manifest::read(&d.join("clean")).unwrap().unwrap();
    for (a, b) in m.entries.iter().zip(&clean.entries) {
        assert_eq!(a.file_sha256, b.file_sha256, "{}", a.id);
        assert_eq!(a.measured_av_offset_ms, b.measured_av_offset_ms, "{}", a.id);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_lost_gpu_device_is_an_error_of_the_stimulus_not_a_panic() {
    use talkinghead::experiment::backend::GpuSource;
    use talkinghead::experiment::guard::Guarded;
    use talkinghead::experiment::{ExperimentError, FrameSource};
    let d = workdir("lost");
    let clone = talkinghead::model::clone::SpeakerClone::load(&d.join("clone")).unwrap();
    // The software adapter, as the CLI tests ask for it, drawn by the GPU's passes (the CPU
    // renderer, the default there, has no device to lose). No other test of this binary
    // renders in its own process.
    std::env::set_var("TALKINGHEAD_ADAPTER", "cpu");
    talkinghead::render::set_default_raster(talkinghead::render::Raster::Gpu);
    let source = GpuSource::new(clone, talkinghead::render::View::Front, (32, 32), [0, 0, 0]);
    let mut g = Guarded::new(source.unwrap());
    let neutral = talkinghead::params::NEUTRAL;
    assert!(g.frame(&neutral).is_ok());
    g.inner().renderer.ctx.device.destroy();
    let e = g.frame(&neutral).unwrap_err();
    assert!(matches!(e, ExperimentError::Render(_)), "{e}");
    eprintln!("after device.destroy(): {e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// The antialiasing is part of what makes a stimulus up to date: a second run with another
/// `--antialias` renders again and records it, the same one keeps the file.
#[test]
fn another_antialiasing_renders_the_stimulus_again() {
    let d = workdir("antialias");
    std::fs::write(
        d.join("list.csv"),
        "id,script,speaker,size,fps\ns0,traj.csv,clone,64x48,25\n",
    )
    .unwrap();
    let run = |aa: &str| {
        let o = talkinghead(
            &d,
            &["experiment", "list.csv", "-o", "out", "--antialias", aa],
        );
        ok(&o);
        let m = Manifest::read(&d.join("out")).unwrap().unwrap();
        (String::from_utf8_lossy(&o.stdout).into_owned(), m)
    };
    let (said, first) = run("fxaa");
    assert!(said.contains("1 rendered"), "{said}");
    assert_eq!(first.entries[0].antialias, "fxaa");
    let (said, same) = run("fxaa");
    assert!(said.contains("1 already up to date"), "{said}");
    assert_eq!(same.entries[0], first.entries[0]);
    let (said, msaa) = run("msaa4");
    assert!(said.contains("1 rendered"), "{said}");
    assert_eq!(msaa.entries[0].antialias, "msaa4");
    assert_ne!(
        msaa.entries[0].frames_sha256,
        first.entries[0].frames_sha256
    );
    let _ = std::fs::remove_dir_all(&d);
}
