//! Experiment batches end to end with ffmpeg/ffprobe: frame rate, frame count, duration and audio
//! stream of the videos; dubbed rows carry the other WAV; offsets move the sound by the asked
//! amount; bad rows are reported and the others render; manifests hash what is on disk; any
//! `--jobs` gives the same frames; shards merge. The face here is a fake (a rectangle whose mouth
//! opens with jaw_open) so that these checks do not depend on the renderer.

use std::path::{Path, PathBuf};
use std::process::Command;

use image::{Rgba, RgbaImage};
use talkinghead::experiment::batch::{run_batch, Backend, BatchOptions, Loaded, Speaker};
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

/// Scripts are text files: the first line a duration in seconds, the second (optional) a WAV
/// relative to the script. Speakers: `fake` or an existing directory.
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
            .map(|l| script.parent().unwrap().join(l.trim()));
        Ok(Loaded {
            track: Box::new(Wave(d)),
            audio,
        })
    }
    fn renderer(
        &self,
        _: &Speaker,
        _: &str,
        size: (u32, u32),
        background: [u8; 3],
    ) -> Result<Box<dyn FrameSource>, String> {
        Ok(Box::new(FakeFace { size, background }))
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
    use talkinghead::experiment::{Audio, Fps};
    let d = tmp("dir");
    let mut rec = Recorder { seen: vec![] };
    let sound = Audio::read_wav(&{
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
    let a = Audio::read_wav(&d.join("frames/audio.wav")).unwrap();
    assert_eq!(a.frames(), 4004);
    assert!(a.samples.iter().all(|&s| s == 0.0));
    assert_eq!(r.files.len(), 16);
    let _ = std::fs::remove_dir_all(&d);
}
