//! Experiment batches end to end with ffmpeg/ffprobe: frame rate, frame count, duration and audio
//! stream of the videos; dubbed rows carry the other WAV; offsets move the sound by the asked
//! amount; bad rows are reported and the others render; manifests hash what is on disk; any
//! `--jobs` gives the same frames; shards merge; the offsets measured in the files are the asked
//! ones; a run that crashed resumes from its journal; a renderer that dies fails its stimulus
//! only; the PsychoPy and jsPsych exports carry every column, Latin-square lists balance, and the
//! jsPsych page plays in headless Chromium. The face here is a fake (a rectangle whose mouth
//! opens with jaw_open) so that these checks do not depend on the renderer.
//!
//! *Length.* About 1,000 lines: one file per command under test, as for the other commands;
//! the fake face, the fake renderer and the local web server are shared by its tests.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use image::{Rgba, RgbaImage};
use talkinghead::experiment::batch::{run_batch, Backend, BatchOptions, Loaded, Speaker};
use talkinghead::experiment::guard::Guarded;
use talkinghead::experiment::manifest::Manifest;
use talkinghead::experiment::merge::merge;
use talkinghead::experiment::stimuli::{read_list, Defaults};
use talkinghead::experiment::video::decode_audio;
use talkinghead::experiment::{sha256_file, ExperimentError, FrameSource, ParamSource};
use talkinghead::Params;

/// A head-shaped rectangle whose mouth (a dark bar) opens with jaw_open.
struct FakeFace {
    size: (u32, u32),
    background: [u8; 3],
}

impl FrameSource for FakeFace {
    fn size(&self) -> (u32, u32) {
        self.size
    }
    fn frame(&mut self, p: &Params) -> Result<RgbaImage, ExperimentError> {
        let (w, h) = self.size;
        let [r, g, b] = self.background;
        let mut img = RgbaImage::from_pixel(w, h, Rgba([r, g, b, 255]));
        for y in h / 8..h * 7 / 8 {
            for x in w / 4..w * 3 / 4 {
                img.put_pixel(x, y, Rgba([210, 160, 130, 255]));
            }
        }
        let open = (p[0].clamp(-1.0, 3.0) + 1.0) * h as f64 / 16.0;
        let y0 = h * 5 / 8;
        for y in y0..(y0 + open as u32).min(h * 7 / 8) {
            for x in w * 3 / 8..w * 5 / 8 {
                img.put_pixel(x, y, Rgba([60, 10, 20, 255]));
            }
        }
        Ok(img)
    }
}

/// jaw_open = sin(2π·2t) for `duration` seconds.
struct Wave(f64);

impl ParamSource for Wave {
    fn at(&self, t: f64) -> Params {
        [
            (2.0 * std::f64::consts::PI * 2.0 * t).sin(),
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ]
    }
    fn duration(&self) -> f64 {
        self.0
    }
}

/// jaw_open from −1 to 3 over `duration` seconds: the mouth opens steadily, so each moment
/// of the clip looks different.
struct Ramp(f64);

impl ParamSource for Ramp {
    fn at(&self, t: f64) -> Params {
        [-1.0 + 4.0 * t / self.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    }
    fn duration(&self) -> f64 {
        self.0
    }
}

/// Scripts are text files: the first line a duration in seconds, the second (optional) a WAV
/// relative to the script, the third (optional) `ramp` for [`Ramp`] motion instead of [`Wave`].
/// Speakers: `fake` or an existing directory. A background of #000001 makes a face that dies
/// (panics, as wgpu does on a lost device) on its third frame, once per test process.
struct FakeBackend {
    speaker_dir: PathBuf,
}

impl Backend for FakeBackend {
    fn speaker(&self, name: Option<&str>) -> Result<Speaker, String> {
        match name {
            None | Some("fake") => Ok(Speaker {
                dir: self.speaker_dir.clone(),
            }),
            Some(d) if Path::new(d).is_dir() => Ok(Speaker { dir: d.into() }),
            Some(o) => Err(format!("no speaker `{o}`")),
        }
    }
    fn check_view(&self, view: &str) -> Result<(), String> {
        match view {
            "front" | "profile" => Ok(()),
            o => Err(format!("view `{o}` is not front or profile")),
        }
    }
    fn load(&self, script: &Path, _: &Speaker) -> Result<Loaded, String> {
        let text = std::fs::read_to_string(script).map_err(|e| e.to_string())?;
        let mut lines = text.lines();
        let d: f64 = lines
            .next()
            .and_then(|l| l.trim().parse().ok())
            .ok_or("the first line is not a duration")?;
        let audio = lines
            .next()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .map(|l| script.parent().unwrap().join(l));
        let track: Box<dyn ParamSource> = match lines.next().map(str::trim) {
            Some("ramp") => Box::new(Ramp(d)),
            _ => Box::new(Wave(d)),
        };
        Ok(Loaded { track, audio })
    }
    fn renderer(
        &self,
        _: &Speaker,
        _: &str,
        size: (u32, u32),
        background: [u8; 3],
    ) -> Result<Box<dyn FrameSource>, String> {
        if background == [0, 0, 1] {
            return Ok(Box::new(Guarded::new(Dying {
                face: FakeFace { size, background },
                frames: 0,
            })));
        }
        Ok(Box::new(FakeFace { size, background }))
    }
}

/// Set once a [`Dying`] face has died: the renderer made after it works.
static DIED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// A face that panics on its third frame the first time, like a renderer whose GPU is lost.
struct Dying {
    face: FakeFace,
    frames: usize,
}

impl FrameSource for Dying {
    fn size(&self) -> (u32, u32) {
        self.face.size
    }
    fn frame(&mut self, p: &Params) -> Result<RgbaImage, ExperimentError> {
        self.frames += 1;
        if self.frames == 3 && !DIED.swap(true, std::sync::atomic::Ordering::SeqCst) {
            panic!("the GPU device was lost while waiting for a readback");
        }
        self.face.frame(p)
    }
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("th-exp-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_wav(path: &Path, rate: u32, samples: &[f32]) {
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: rate,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(path, spec).unwrap();
    for &s in samples {
        w.write_sample((s * 32767.0) as i16).unwrap();
    }
    w.finalize().unwrap();
}

fn tone(rate: u32, secs: f64, hz: f64) -> Vec<f32> {
    (0..(rate as f64 * secs) as usize)
        .map(|i| 0.5 * (2.0 * std::f64::consts::PI * hz * i as f64 / rate as f64).sin() as f32)
        .collect()
}

/// A click: one loud sample at `at` seconds in silence.
fn click(rate: u32, secs: f64, at: f64) -> Vec<f32> {
    let mut v = vec![0.0; (rate as f64 * secs) as usize];
    v[(at * rate as f64) as usize] = 0.9;
    v
}

/// Speech-like sound: seeded noise in syllable-long bursts (not periodic, so that there is
/// one best alignment), `secs` long.
fn babble(rate: u32, secs: f64, seed: u64) -> Vec<f32> {
    let mut x = seed;
    let n = (rate as f64 * secs) as usize;
    (0..n)
        .map(|i| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let t = i as f64 / rate as f64;
            // Bursts of 120 ms every 250 ms, from 0.1 s on, each a little louder.
            let k = ((t - 0.1) / 0.25).floor();
            let on = t >= 0.1 && (t - 0.1) - k * 0.25 < 0.12;
            if on {
                (0.3 + 0.05 * k) as f32 * u as f32
            } else {
                0.0
            }
        })
        .collect()
}

/// The experiment folder: scripts, sounds, a speaker directory and the list.
fn fixture(name: &str, list: &str) -> PathBuf {
    let d = tmp(name);
    std::fs::create_dir_all(d.join("spk")).unwrap();
    std::fs::write(d.join("spk/speaker.ron"), "fake").unwrap();
    write_wav(&d.join("ga.wav"), 16000, &tone(16000, 0.4, 300.0));
    write_wav(&d.join("ba.wav"), 16000, &tone(16000, 0.4, 700.0));
    write_wav(&d.join("click.wav"), 16000, &click(16000, 0.4, 0.1));
    std::fs::write(d.join("ga.txt"), "0.4\nga.wav\n").unwrap();
    std::fs::write(d.join("click.txt"), "0.4\nclick.wav\n").unwrap();
    write_wav(&d.join("babble.wav"), 16000, &babble(16000, 1.0, 5));
    std::fs::write(d.join("babble.txt"), "1.0\nbabble.wav\n").unwrap();
    std::fs::write(d.join("mute.txt"), "1.0\n").unwrap();
    std::fs::write(d.join("ramp.txt"), "2.0\nbabble.wav\nramp\n").unwrap();
    std::fs::write(d.join("list.csv"), list).unwrap();
    d
}

fn backend(d: &Path) -> FakeBackend {
    FakeBackend {
        speaker_dir: d.join("spk"),
    }
}

fn run(
    d: &Path,
    out: &str,
    jobs: usize,
    shard: Option<(usize, usize)>,
) -> talkinghead::experiment::batch::Summary {
    let list = read_list(&d.join("list.csv"), &Defaults::default()).unwrap();
    run_batch(
        &list,
        &backend(d),
        &BatchOptions {
            out_dir: d.join(out),
            jobs,
            shard,
            progress: false,
        },
    )
    .unwrap()
}

fn ffprobe(path: &Path, stream: &str, entries: &str) -> String {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", stream])
        .args(["-show_entries", entries, "-of", "default=nw=1:nk=1"])
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// Normalised correlation of two signals over their common length.
fn correlation(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len().min(b.len());
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        ab += a[i] as f64 * b[i] as f64;
        aa += (a[i] as f64).powi(2);
        bb += (b[i] as f64).powi(2);
    }
    ab / (aa * bb).sqrt().max(1e-12)
}

fn peak(x: &[f32]) -> usize {
    (0..x.len())
        .max_by(|&i, &j| x[i].abs().total_cmp(&x[j].abs()))
        .unwrap()
}

const LIST: &str = "id,script,audio,speaker,size,fps,av_offset_ms,mask,blur,modality,audio_snr_db,articulation_gain\n\
    congruent,ga.txt,,,64x48,25,,,,,,\n\
    dubbed,ga.txt,ba.wav,spk,64x48,25,,mouth,,,,\n\
    click0,click.txt,,,64x48,25,,,,,,\n\
    late,click.txt,,,64x48,25,100,,,,,\n\
    early,click.txt,,,64x48,25,-50,lower-face,1.5,,,0.5\n\
    silentvideo,ga.txt,,,64x48,25,,,,video-only,,\n\
    noisy,ga.txt,,,64x48,25,,,,,0,\n\
    missing,nothere.txt,,,64x48,25,,,,,,\n\
    nospeaker,ga.txt,,nobody,64x48,25,,,,,,\n\
    negfps,ga.txt,,,64x48,-25,,,,,,\n\
    badsize,ga.txt,,,64by48,25,,,,,,\n";

#[test]
fn a_list_renders_checks_and_reports() {
    let d = fixture("list", LIST);
    let s = run(&d, "out", 2, None);
    assert_eq!((s.assigned, s.rendered, s.skipped), (11, 7, 0), "{s}");
    let failed: Vec<(usize, &str)> = s.failed.iter().map(|e| (e.row(), e.id.as_str())).collect();
    assert_eq!(
        failed,
        [
            (8, "missing"),
            (9, "nospeaker"),
            (10, "negfps"),
            (11, "badsize")
        ]
    );
    assert!(
        s.failed[1].reason.contains("nobody"),
        "{}",
        s.failed[1].reason
    );
    assert!(s.failed[2].reason.contains("-25"), "{}", s.failed[2].reason);
    let out = d.join("out");

    // Stream properties.
    let v = out.join("congruent.mp4");
    assert_eq!(ffprobe(&v, "v:0", "stream=r_frame_rate"), "25/1");
    assert_eq!(ffprobe(&v, "v:0", "stream=nb_read_frames"), "10");
    assert_eq!(ffprobe(&v, "v:0", "stream=pix_fmt"), "yuv420p");
    assert_eq!(ffprobe(&v, "v:0", "stream=codec_name"), "h264");
    assert_eq!(ffprobe(&v, "a:0", "stream=codec_name"), "aac");
    let dur: f64 = ffprobe(&v, "v:0", "format=duration").parse().unwrap();
    assert!((dur - 0.4).abs() < 0.03, "duration {dur}");
    assert_eq!(
        ffprobe(&out.join("silentvideo.mp4"), "a", "stream=index"),
        ""
    );

    // The dubbed row carries ba.wav (700 Hz), not the script's ga.wav (300 Hz).
    let dub = decode_audio(&out.join("dubbed.mp4")).unwrap();
    let cong = decode_audio(&v).unwrap();
    let ba = tone(16000, 0.4, 700.0);
    let ga = tone(16000, 0.4, 300.0);
    assert!(correlation(&dub, &ba) > 0.95, "{}", correlation(&dub, &ba));
    assert!(correlation(&dub, &ga).abs() < 0.1);
    assert!(correlation(&cong, &ga) > 0.95);
    // The audio stream lasts the frames' duration (the decoder may run on into AAC's padding
    // after it; the clicks below show that the first sample is at t = 0).
    let adur: f64 = ffprobe(&v, "a:0", "stream=duration").parse().unwrap();
    assert!((adur - 0.4).abs() < 1e-6, "audio duration {adur}");
    assert!(cong.len() >= 6400);

    // The click is at 0.1 s, 0.2 s with +100 ms, 0.05 s with −50 ms (±1 ms).
    for (id, at) in [("click0", 0.1), ("late", 0.2), ("early", 0.05)] {
        let a = decode_audio(&out.join(format!("{id}.mp4"))).unwrap();
        let p = peak(&a) as f64 / 16000.0;
        assert!(
            (p - at).abs() <= 0.001,
            "{id}: click at {p} s, expected {at} s"
        );
    }
    // Noise at 0 dB: the signal is still there, but far from clean.
    let noisy = decode_audio(&out.join("noisy.mp4")).unwrap();
    let c = correlation(&noisy, &ga);
    assert!(c > 0.5 && c < 0.85, "{c}");

    // The manifest hashes what is on disk, and lists the failures.
    let m = Manifest::read(&out).unwrap().unwrap();
    assert_eq!(m.entries.len(), 7);
    assert_eq!(m.failed.len(), 4);
    assert_eq!(m.rows, (1..=11).collect::<Vec<_>>());
    for e in &m.entries {
        let p = out.join(&e.output);
        assert_eq!(sha256_file(&p).unwrap(), e.file_sha256, "{}", e.id);
        let (dv, da) = talkinghead::experiment::video::decoded_hashes(&p).unwrap();
        assert_eq!(dv.unwrap(), e.decoded_frames_sha256);
        assert_eq!(da.unwrap_or_default(), e.decoded_audio_sha256);
        assert_eq!(e.frames, 10);
    }
    let dubbed = m.entries.iter().find(|e| e.id == "dubbed").unwrap();
    assert_eq!(
        (dubbed.audio_source.as_str(), dubbed.audio.as_str()),
        ("list", "ba.wav")
    );
    assert_eq!(dubbed.audio_sha256, sha256_file(&d.join("ba.wav")).unwrap());
    let csv = std::fs::read_to_string(out.join("manifest.csv")).unwrap();
    assert_eq!(csv.lines().count(), 8);
    assert!(csv.starts_with("row,line,id,output,script"));

    // A second run skips everything that is up to date, and redoes a stimulus whose file changed.
    std::fs::write(out.join("late.mp4"), b"damaged").unwrap();
    let again = run(&d, "out", 1, None);
    assert_eq!(
        (again.rendered, again.skipped, again.failed.len()),
        (1, 6, 4),
        "{again}"
    );
    let m2 = Manifest::read(&out).unwrap().unwrap();
    assert_eq!(m2.entries, m.entries);

    // Masking and blur change the frames; gain changes the motion.
    let hash = |id: &str| {
        m.entries
            .iter()
            .find(|e| e.id == id)
            .unwrap()
            .frames_sha256
            .clone()
    };
    assert_ne!(hash("congruent"), hash("dubbed"));
    assert_eq!(hash("congruent"), hash("noisy")); // noise touches only the sound
    assert_eq!(hash("click0"), hash("late")); // the offset touches only the sound
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn jobs_do_not_change_the_frames_and_shards_merge() {
    let list = "id,script,size,fps,mask,blur\n\
        a,ga.txt,32x32,25,,\n\
        b,ga.txt,32x32,10,mouth,\n\
        c,click.txt,32x32,25,,2\n\
        d,ga.txt,48x32,25,upper-face,\n\
        e,ga.txt,32x32,30000/1001,,\n";
    let d = fixture("jobs", list);
    let one = run(&d, "j1", 1, None);
    let three = run(&d, "j3", 3, None);
    assert_eq!((one.rendered, three.rendered), (5, 5));
    let m1 = Manifest::read(&d.join("j1")).unwrap().unwrap();
    let m3 = Manifest::read(&d.join("j3")).unwrap().unwrap();
    assert_eq!(m1.entries, m3.entries);
    assert_eq!(m1.entries[1].frames, 4);
    assert_eq!(m1.entries[4].fps, "30000/1001");
    assert_eq!(m1.entries[4].frames, 12);

    // Two shards, on "two machines", merged.
    let s1 = run(&d, "s1", 1, Some((1, 2)));
    let s2 = run(&d, "s2", 2, Some((2, 2)));
    assert_eq!((s1.assigned, s2.assigned), (3, 2));
    let only_one = merge(&d.join("merged"), &[d.join("s1")]).unwrap();
    assert_eq!(only_one.missing, vec![2, 4]);
    let twice = merge(
        &d.join("merged"),
        &[d.join("s1"), d.join("s2"), d.join("s1")],
    )
    .unwrap();
    assert_eq!(twice.twice.len(), 3);
    assert!(!d.join("merged").join("manifest.json").exists());
    let r = merge(&d.join("merged"), &[d.join("s1"), d.join("s2")]).unwrap();
    assert!(r.is_complete(), "{r:?}");
    let mm = Manifest::read(&d.join("merged")).unwrap().unwrap();
    assert_eq!(mm.entries, m1.entries);
    for e in &mm.entries {
        assert_eq!(
            sha256_file(&d.join("merged").join(&e.output)).unwrap(),
            e.file_sha256
        );
    }
    // The merged directory is a finished experiment: running the list into it renders nothing.
    let rerun = run(&d, "merged", 2, None);
    assert_eq!((rerun.rendered, rerun.skipped), (0, 5));
    let _ = std::fs::remove_dir_all(&d);
}

/// Records the jaw_open values it was asked to draw.
struct Recorder {
    seen: Vec<f64>,
}

impl FrameSource for Recorder {
    fn size(&self) -> (u32, u32) {
        (16, 16)
    }
    fn frame(&mut self, p: &Params) -> Result<RgbaImage, ExperimentError> {
        self.seen.push(p[0]);
        Ok(RgbaImage::from_pixel(
            16,
            16,
            Rgba([(p[0] * 100.0) as u8, 0, 0, 255]),
        ))
    }
}

/// jaw_open = t: the frame shows its own time.
struct Clock(f64);

impl ParamSource for Clock {
    fn at(&self, t: f64) -> Params {
        [t, 0.0, 0.0, 0.0, 0.0, 0.0]
    }
    fn duration(&self) -> f64 {
        self.0
    }
}

#[test]
fn frame_k_shows_k_over_fps_and_directories_get_pngs_and_a_wav() {
    use talkinghead::experiment::stimulus::{render_stimulus, Conditions, Output};
    use talkinghead::experiment::{Fps, Sound};
    let d = tmp("dir");
    let mut rec = Recorder { seen: vec![] };
    let sound = Sound::read_wav(&{
        let p = d.join("s.wav");
        write_wav(&p, 8000, &click(8000, 1.0, 0.5));
        p
    })
    .unwrap();
    let mut done = 0;
    let cond = Conditions {
        articulation_gain: 2.0,
        av_offset_ms: 250.0,
        ..Conditions::default()
    };
    let fps: Fps = "30000/1001".parse().unwrap();
    let r = render_stimulus(
        &mut rec,
        &Clock(0.5),
        Some(sound),
        fps,
        &cond,
        &Output::Dir(d.join("frames")),
        &mut |k| done = k,
    )
    .unwrap();
    assert_eq!((r.frames, done), (15, 15));
    for (k, v) in rec.seen.iter().enumerate() {
        assert_eq!(*v, 2.0 * (k as f64 * 1001.0 / 30000.0), "frame {k}");
    }
    let pngs: Vec<_> = (0..15)
        .map(|k| d.join("frames").join(format!("frame_{k:05}.png")))
        .collect();
    assert!(pngs.iter().all(|p| p.is_file()));
    assert!(!d.join("frames/frame_00015.png").exists());
    let img = image::open(&pngs[3]).unwrap().to_rgba8();
    assert_eq!(
        img.get_pixel(0, 0)[0],
        (2.0 * 3.0 * 1001.0 / 30000.0 * 100.0) as u8
    );
    // The WAV spans exactly the 15 frames (15·1001/30000 s at 8 kHz = 4004 samples) and the
    // click moved from 0.5 s to 0.75 s, past the end: it is cut.
    let a = Sound::read_wav(&d.join("frames/audio.wav")).unwrap();
    assert_eq!(a.frames(), 4004);
    assert!(a.samples.iter().all(|&s| s == 0.0));
    assert_eq!(r.files.len(), 16);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn offsets_measured_in_the_files_are_the_asked_ones() {
    let list = "id,script,size,fps,av_offset_ms,modality\n\
        sync0,babble.txt,64x48,25,0,\n\
        late200,babble.txt,64x48,25,200,\n\
        early100,babble.txt,64x48,25,-100,\n\
        ntsc,babble.txt,64x48,30000/1001,40,\n\
        mute,mute.txt,64x48,25,,\n\
        novideo,babble.txt,64x48,25,,video-only\n";
    let d = fixture("sync", list);
    let s = run(&d, "out", 2, None);
    assert_eq!((s.rendered, s.failed.len()), (6, 0), "{:?}", s.failed);
    let m = Manifest::read(&d.join("out")).unwrap().unwrap();
    assert!(
        m.ffmpeg_version
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphanumeric())
            && m.ffmpeg_version.contains("libavcodec"),
        "{}",
        m.ffmpeg_version
    );
    let entry = |id: &str| m.entries.iter().find(|e| e.id == id).unwrap().clone();
    let reference = talkinghead::experiment::Sound::read_wav(&d.join("babble.wav")).unwrap();
    for (id, asked) in [
        ("sync0", 0.0),
        ("late200", 200.0),
        ("early100", -100.0),
        ("ntsc", 40.0),
    ] {
        let e = entry(id);
        let got = e.measured_av_offset_ms.unwrap();
        // The batch decodes its files together in one ffmpeg run; ffprobe and ffmpeg run on this
        // file alone give the same figures.
        let alone = talkinghead::experiment::sync::measure(
            &d.join("out").join(&e.output),
            Some(&reference),
        )
        .unwrap();
        assert_eq!(alone.video_first_pts, e.first_frame_pts_s, "{id}");
        assert_eq!(alone.audio_first_pts, e.audio_first_pts_s, "{id}");
        let alone_ms = alone.av_offset_ms.unwrap();
        assert!(
            (alone_ms - got).abs() < 0.001,
            "{id}: {alone_ms} ms alone, {got} ms in the batch"
        );
        eprintln!(
            "{id}: asked {asked} ms, measured {got} ms, first frame PTS {} s",
            e.first_frame_pts_s
        );
        assert!(
            (got - asked).abs() <= 1.0,
            "{id}: measured {got} ms, asked {asked}"
        );
        assert_eq!(e.first_frame_pts_s, 0.0, "{id}");
        assert_eq!(e.audio_first_pts_s, Some(0.0), "{id}");
        assert_eq!(e.ffmpeg_version, m.ffmpeg_version);
    }
    // No sound was given: silence, nothing to find. No audio stream: no audio PTS either.
    assert_eq!(entry("mute").measured_av_offset_ms, None);
    assert_eq!(entry("mute").audio_first_pts_s, Some(0.0));
    assert_eq!(entry("novideo").audio_first_pts_s, None);
    assert_eq!(entry("novideo").measured_av_offset_ms, None);
    let csv = std::fs::read_to_string(d.join("out/manifest.csv")).unwrap();
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .ends_with("ffmpeg_version,first_frame_pts_s,audio_first_pts_s,measured_av_offset_ms"));

    // The measure reads the file: the same streams remuxed with the audio 30 ms later in the
    // container (its samples untouched) measure 30 ms later.
    let late = d.join("out/late200.mp4");
    let shifted = d.join("shifted.mp4");
    let o = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-i"])
        .arg(&late)
        .args(["-itsoffset", "0.03", "-i"])
        .arg(&late)
        .args(["-map", "0:v", "-map", "1:a", "-c", "copy"])
        .arg(&shifted)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = talkinghead::experiment::sync::measure(&shifted, Some(&reference)).unwrap();
    let got = r.av_offset_ms.unwrap();
    assert!((got - 230.0).abs() <= 1.0, "remuxed: {got} ms ({r:?})");
    // The batch's single decoding keeps the container's timestamps too.
    let decoded = talkinghead::experiment::video::decode_once(&shifted, true).unwrap();
    let fast = talkinghead::experiment::sync::measure_decoded(&shifted, &decoded, Some(&reference))
        .unwrap();
    assert_eq!(fast, r, "remuxed, decoded once");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_crashed_run_resumes_from_its_journal() {
    use talkinghead::experiment::manifest::JOURNAL_NAME;
    let list = "id,script,size,fps\n\
        a,ga.txt,32x32,25\n\
        b,click.txt,32x32,25\n\
        c,ga.txt,32x32,10\n\
        d,babble.txt,32x32,25\n";
    let d = fixture("resume", list);
    let out = d.join("out");
    let whole = run(&d, "out", 1, None);
    assert_eq!(whole.rendered, 4);
    assert!(
        !out.join(JOURNAL_NAME).exists(),
        "a finished run folds its journal in"
    );
    let m = Manifest::read(&out).unwrap().unwrap();

    // As a run killed while making `c` leaves it: no manifest (the first run of the directory),
    // the journal with a and b, a line cut short, and c's and d's files from nowhere.
    std::fs::remove_file(out.join("manifest.json")).unwrap();
    std::fs::remove_file(out.join("manifest.csv")).unwrap();
    let mut journal = String::new();
    for e in &m.entries[..2] {
        journal.push_str(&serde_json::to_string(e).unwrap());
        journal.push('\n');
    }
    journal.push_str(&serde_json::to_string(&m.entries[2]).unwrap()[..40]);
    std::fs::write(out.join(JOURNAL_NAME), journal).unwrap();
    let resumed = run(&d, "out", 2, None);
    assert_eq!(
        (resumed.skipped, resumed.rendered, resumed.failed.len()),
        (2, 2, 0),
        "{resumed}"
    );
    let again = Manifest::read(&out).unwrap().unwrap();
    assert_eq!(
        again.entries, m.entries,
        "the resumed directory is the same as a whole run"
    );
    assert!(!out.join(JOURNAL_NAME).exists());

    // A journal whose entry no longer matches its file is not trusted: that stimulus is redone.
    std::fs::remove_file(out.join("manifest.json")).unwrap();
    std::fs::write(
        out.join(JOURNAL_NAME),
        format!("{}\n", serde_json::to_string(&m.entries[0]).unwrap()),
    )
    .unwrap();
    std::fs::write(out.join("a.mp4"), b"cut short").unwrap();
    let redo = run(&d, "out", 1, None);
    assert_eq!((redo.skipped, redo.rendered), (0, 4), "{redo}");
    assert_eq!(Manifest::read(&out).unwrap().unwrap().entries, m.entries);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_renderer_that_dies_fails_its_stimulus_and_the_rest_go_on() {
    let list = "id,script,size,fps,background\n\
        first,ga.txt,32x32,25,\n\
        dies,ga.txt,32x32,25,#000001\n\
        after,ga.txt,32x32,25,#000001\n\
        last,click.txt,32x32,25,\n";
    let d = fixture("dies", list);
    let s = run(&d, "out", 1, None);
    assert_eq!(s.rendered, 3, "{s}");
    assert_eq!(s.failed.len(), 1);
    assert_eq!(s.failed[0].id, "dies");
    let why = &s.failed[0].reason;
    assert!(
        why.contains("renderer failed") && why.contains("device was lost"),
        "{why}"
    );
    let m = Manifest::read(&d.join("out")).unwrap().unwrap();
    let ids: Vec<&str> = m.entries.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["first", "after", "last"]);
    assert_eq!(m.failed.len(), 1);
    assert!(!d.join("out/dies.mp4").exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn exports_carry_every_column_and_latin_square_lists_balance() {
    use talkinghead::experiment::export::{conditions_table, write_exports, Export};
    use talkinghead::experiment::latin::write_lists;
    let list = "id,script,audio,item,condition,size,fps,audio_snr_db\n\
        ga_av,ga.txt,,ga,congruent,32x32,25,\n\
        ga_mcgurk,ga.txt,ba.wav,ga,mcgurk,32x32,25,\n\
        ga_noise,ga.txt,,ga,noise,32x32,25,0\n\
        cl_av,click.txt,,click,congruent,32x32,25,\n\
        cl_mcgurk,click.txt,ga.wav,click,mcgurk,32x32,25,\n\
        cl_noise,click.txt,,click,noise,32x32,25,0\n\
        bb_av,babble.txt,,babble,congruent,32x32,25,\n\
        bb_mcgurk,babble.txt,ga.wav,babble,mcgurk,32x32,25,\n\
        bb_noise,babble.txt,,babble,noise,32x32,25,0\n";
    let d = fixture("export", list);
    let s = run(&d, "out", 2, None);
    assert_eq!(s.rendered, 9, "{:?}", s.failed);
    let out = d.join("out");
    let l = read_list(&d.join("list.csv"), &Defaults::default()).unwrap();
    let m = Manifest::read(&out).unwrap().unwrap();
    let table = conditions_table(&l, &m).unwrap();
    let (lists, files) = write_lists(&out, &table, 3).unwrap();
    assert_eq!(files.len(), 3);
    let w = write_exports(
        &out,
        &table,
        &lists,
        &[Export::PsychoPy, Export::JsPsych],
        None,
    )
    .unwrap();
    assert!(!w.jspsych_copied);

    // PsychoPy's conditions file: one row per stimulus, `stimulus` first, every column of the list.
    let text = std::fs::read_to_string(out.join("conditions.csv")).unwrap();
    let rows = talkinghead::csv::parse(&text).unwrap();
    assert_eq!(rows.len(), 10);
    let header = &rows[0].cells;
    assert_eq!(&header[..2], ["stimulus", "id"]);
    for c in list.lines().next().unwrap().split(',') {
        assert!(header.iter().any(|h| h == c), "column {c} in {header:?}");
    }
    for c in ["view", "modality", "av_offset_ms", "mask", "noise_seed"] {
        assert!(
            header.iter().any(|h| h == c),
            "the default of {c} is stated"
        );
    }
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    for (r, e) in rows[1..].iter().zip(&m.entries) {
        assert_eq!(r.cells[0], e.output);
        assert!(out.join(&r.cells[0]).is_file());
        assert_eq!(r.cells[col("id")], e.id);
        assert_eq!(r.cells[col("size")], "32x32");
    }
    assert_eq!(rows[2].cells[col("audio")], "ba.wav");
    assert_eq!(rows[3].cells[col("audio_snr_db")], "0");
    assert_eq!(rows[1].cells[col("modality")], "av");

    // The lists: each item once per list, each condition once per list (3 items, 3 conditions),
    // and every (item, condition) once over the three lists.
    let mut seen = std::collections::HashSet::new();
    for (k, (name, t)) in lists.iter().enumerate() {
        assert_eq!(name, &format!("list_{}", k + 1));
        let on_disk = std::fs::read_to_string(out.join(format!("{name}.csv"))).unwrap();
        assert_eq!(on_disk, t.to_csv());
        assert_eq!(t.rows.len(), 3);
        let items: std::collections::HashSet<&str> = (0..3).map(|r| t.cell(r, "item")).collect();
        let conds: std::collections::HashSet<&str> =
            (0..3).map(|r| t.cell(r, "condition")).collect();
        assert_eq!((items.len(), conds.len()), (3, 3), "{name}");
        for r in 0..3 {
            assert!(seen.insert((
                t.cell(r, "item").to_string(),
                t.cell(r, "condition").to_string()
            )));
            assert_eq!(t.cell(r, "list"), (k + 1).to_string());
            let id = t.cell(r, "id");
            assert_eq!(t.cell(r, "stimulus"), format!("{id}.mp4"));
        }
    }
    assert_eq!(seen.len(), 9);
    // Without `condition` labels the rows' own conditions are used: the same split.
    let unlabeled = talkinghead::experiment::export::Table {
        columns: table
            .columns
            .iter()
            .filter(|c| *c != "condition")
            .cloned()
            .collect(),
        rows: table
            .rows
            .iter()
            .map(|r| {
                r.iter()
                    .zip(&table.columns)
                    .filter(|(_, c)| *c != "condition")
                    .map(|(v, _)| v.clone())
                    .collect()
            })
            .collect(),
    };
    std::fs::create_dir_all(d.join("unlabeled")).unwrap();
    let (again, _) = write_lists(&d.join("unlabeled"), &unlabeled, 3).unwrap();
    for (a, b) in again.iter().zip(&lists) {
        let ids = |t: &talkinghead::experiment::export::Table| -> Vec<String> {
            (0..t.rows.len())
                .map(|r| t.cell(r, "id").to_string())
                .collect()
        };
        assert_eq!(ids(&a.1), ids(&b.1));
    }
    assert!(write_lists(&out, &table, 2)
        .unwrap_err()
        .to_string()
        .contains("needs 2 conditions"));

    // jsPsych: the timeline has every row with its columns; the page names what it loads.
    let tl: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("timeline.json")).unwrap()).unwrap();
    let tl = tl.as_array().unwrap();
    assert_eq!(tl.len(), 9);
    assert_eq!(tl[1]["stimulus"], "ga_mcgurk.mp4");
    assert_eq!(tl[1]["data"]["condition"], "mcgurk");
    assert_eq!(tl[1]["data"]["audio"], "ba.wav");
    assert!(out.join("timeline_list_2.json").is_file());
    let page = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(page.contains("jspsych/plugin-video-keyboard-response.js"));
    assert!(
        page.contains("scripts/setup-jspsych"),
        "it says how to get jsPsych"
    );

    // The PsychoPy script is Python that compiles (PsychoPy itself is not needed for that).
    if common::require_tool("python3") {
        let o = Command::new("python3")
            .args(["-m", "py_compile"])
            .arg(out.join("play_psychopy.py"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// `python3 -m http.server` serving `root` on 127.0.0.1 (the server the page's notes name),
/// once it answers; the child and its port.
fn serve_dir(root: &Path) -> (std::process::Child, u16) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut child = Command::new("python3")
        .args([
            "-m",
            "http.server",
            &port.to_string(),
            "--bind",
            "127.0.0.1",
        ])
        .current_dir(root)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    for _ in 0..200 {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return (child, port);
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    panic!("the web server did not start on port {port}");
}

/// Rows of the open mouth (the fake's dark bar) in the middle column of an image.
fn mouth_rows(img: &RgbaImage) -> u32 {
    let x = img.width() / 2;
    (0..img.height())
        .filter(|&y| {
            let p = img.get_pixel(x, y);
            (p[0] as i32 - 60).abs() < 25 && p[1] < 45 && (p[2] as i32 - 20).abs() < 25
        })
        .count() as u32
}

#[test]
fn the_jspsych_page_plays_the_first_video_and_saves_the_responses() {
    use talkinghead::experiment::export::{conditions_table, find_jspsych, write_exports, Export};
    if !(common::require_tool("node")
        && common::require_tool("chromium")
        && common::require_tool("python3"))
    {
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for script in ["scripts/setup-web", "scripts/setup-jspsych"] {
        let o = Command::new(root.join(script)).output().unwrap();
        assert!(
            o.status.success(),
            "{script}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .map(|p| if p.is_absolute() { p } else { root.join(p) })
        .unwrap_or_else(|| root.join("target"));
    let jspsych = find_jspsych().expect("scripts/setup-jspsych staged jsPsych");

    // Two stimuli told apart by their background; the first one's mouth opens as it plays.
    let list = "id,script,size,fps,background,condition\n\
        blue,ramp.txt,160x120,25,#2050d0,first\n\
        orange,ramp.txt,160x120,25,#d06020,second\n";
    let d = fixture("jspsych", list);
    let s = run(&d, "out", 1, None);
    assert_eq!(s.rendered, 2, "{:?}", s.failed);
    let out = d.join("out");
    let l = read_list(&d.join("list.csv"), &Defaults::default()).unwrap();
    let m = Manifest::read(&out).unwrap().unwrap();
    let table = conditions_table(&l, &m).unwrap();
    let w = write_exports(&out, &table, &[], &[Export::JsPsych], Some(&jspsych)).unwrap();
    assert!(w.jspsych_copied);
    assert!(out.join("jspsych/LICENSES.txt").is_file());

    let (mut server, port) = serve_dir(&out);
    let shots = d.join("shots");
    std::fs::create_dir_all(&shots).unwrap();
    let chromium = Command::new("sh")
        .args(["-c", "command -v chromium"])
        .output()
        .unwrap();
    let o = Command::new("node")
        .arg(root.join("tests/web/jspsych.mjs"))
        .arg(target.join("web/node_modules"))
        .arg(String::from_utf8_lossy(&chromium.stdout).trim())
        .arg(format!("http://127.0.0.1:{port}/index.html?participant=t1"))
        .arg(&shots)
        .arg(d.join("profile"))
        .arg("j,f")
        // Chromium's media clock stalls on the ALSA null device that scripts/env.sh pins for
        // the player's tests; without it Chromium finds its own (a silent one without a card).
        .env_remove("ALSA_CONFIG_PATH")
        .output()
        .unwrap();
    let _ = server.kill();
    let _ = server.wait();
    assert!(
        o.status.success(),
        "jspsych.mjs: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().last().unwrap()).unwrap();
    eprintln!("{report}");

    // The pixels: the first video (blue background), its mouth more open in the later shot.
    let a = image::open(shots.join("shot_a.png")).unwrap().to_rgba8();
    let b = image::open(shots.join("shot_b.png")).unwrap().to_rgba8();
    // The shot is the video's box on the page (a fraction of a pixel either way).
    assert!((a.width() as i32 - 160).abs() <= 1 && (a.height() as i32 - 120).abs() <= 1);
    let corner = a.get_pixel(4, 4);
    let near = |p: &Rgba<u8>, c: [i32; 3]| (0..3).all(|k| (p[k] as i32 - c[k]).abs() <= 12);
    assert!(
        near(corner, [0x20, 0x50, 0xd0]),
        "the first video is showing: {corner:?}"
    );
    let (ma, mb) = (mouth_rows(&a), mouth_rows(&b));
    eprintln!("mouth rows: {ma} at the first shot, {mb} at the second");
    assert!(mb >= ma + 4, "the video played: mouth {ma} then {mb} rows");

    // The saved results: one row per trial, the key pressed, the list's columns.
    let csv = shots.join("results_t1.csv");
    let text = std::fs::read_to_string(&csv).unwrap_or_else(|e| panic!("{}: {e}", csv.display()));
    let rows = talkinghead::csv::parse(&text).unwrap();
    assert_eq!(rows.len(), 3, "{text}");
    let col = |name: &str| {
        rows[0]
            .cells
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", rows[0].cells))
    };
    assert_eq!(rows[1].cells[col("id")], "blue");
    assert_eq!(rows[1].cells[col("response")], "j");
    assert_eq!(rows[1].cells[col("condition")], "first");
    assert_eq!(rows[2].cells[col("id")], "orange");
    assert_eq!(rows[2].cells[col("response")], "f");
    let rt: f64 = rows[1].cells[col("rt")].parse().unwrap();
    assert!(rt > 0.0, "rt {rt}");
    let _ = std::fs::remove_dir_all(&d);
}
