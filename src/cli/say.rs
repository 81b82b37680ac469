//! `talkinghead say`: text-to-audiovisual speech. espeak-ng gives the sound and the timed
//! phonemes; they are played in the window, or rendered to a video (or frames + WAV) with `-o`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{bail, Context, Result};
use talkinghead::player::espeak;
use talkinghead::player::offscreen::Offscreen;
use talkinghead::player::track::TimedPhone;
use talkinghead::player::window::{CameraControl, ClearScene, FrameState, SceneFactory};

use super::playback::{self, RunOptions};

/// Say a sentence: espeak-ng synthesises it, the face articulates it.
///
/// Without -o it plays in a window with its sound (see `talkinghead play --help` for the
/// controls); with -o it renders a video (.mp4, .mkv, .mov, through ffmpeg) or, for any other
/// path, a directory of PNG frames with speech.wav and script.ron (which `play` reads).
///
/// Example: talkinghead say "Bonjour, je suis content de vous voir."
///
/// Example: talkinghead say "Hello there" --voice en -o hello.mp4
#[derive(clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The text to say.
    pub text: String,
    /// espeak-ng voice: a language such as fr, en, en-us (`espeak-ng --voices` lists them).
    #[arg(long, default_value = "fr")]
    pub voice: String,
    /// Render to this video file (.mp4, .mkv, .mov) or directory instead of opening a window.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// The speaker clone directory (default: the committed default speaker).
    #[arg(long)]
    pub speaker: Option<PathBuf>,
    /// Frame size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480", value_parser = playback::parse_size)]
    pub size: (u32, u32),
    /// Frames per second of the rendered video.
    #[arg(long, default_value_t = 50.0)]
    pub fps: f64,
    /// In the window: start with looping on.
    #[arg(long = "loop")]
    pub looping: bool,
    /// In the window: quit after this many presented frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// In the window: save the last presented frame to this PNG.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let speech = espeak::synthesize(&args.text, &args.voice)?;
    let shown: Vec<&str> = speech.phones.iter().map(|p| p.phone.as_str()).collect();
    println!(
        "espeak-ng ({}): {:.3} s of speech, phones: {}",
        args.voice,
        speech.pcm.duration(),
        shown.join(" ")
    );
    let lang = args
        .voice
        .split(['-', '_'])
        .next()
        .unwrap_or("fr")
        .to_string();
    let script = script_ron(&lang, &speech.phones, Some("speech.wav"));
    let Some(out) = args.output else {
        let dir = std::env::temp_dir().join(format!("talkinghead-say-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let script_path = dir.join("script.ron");
        std::fs::write(&script_path, &script)?;
        speech.pcm.write_wav(&dir.join("speech.wav"))?;
        let input = playback::load(&script_path, args.speaker.as_deref())?;
        let result = playback::play_in_window(
            input,
            RunOptions {
                title: format!("talkinghead — \"{}\"", args.text),
                size: args.size,
                frames: args.frames,
                screenshot: args.screenshot,
                looping: args.looping,
                pcm: Some(speech.pcm),
            },
        );
        std::fs::remove_dir_all(&dir).ok();
        return result;
    };
    if !(args.fps > 0.0 && args.fps <= 1000.0) {
        bail!(
            "--fps {} is out of range; expected 0 < fps <= 1000",
            args.fps
        );
    }
    let is_video = out
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "mp4" | "mkv" | "mov"));
    // The script and the sound are written first: rendering reads the script back like `play`.
    let (dir, temp) = if is_video {
        let d = std::env::temp_dir().join(format!("talkinghead-say-{}", std::process::id()));
        (d, true)
    } else {
        (out.clone(), false)
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let script_path = dir.join("script.ron");
    std::fs::write(&script_path, &script)
        .with_context(|| format!("cannot write {}", script_path.display()))?;
    let wav = dir.join("speech.wav");
    speech.pcm.write_wav(&wav)?;
    let input = playback::load(&script_path, args.speaker.as_deref())?;
    let duration = input.duration.max(speech.pcm.duration());
    let n = (duration * args.fps).ceil() as u64;
    let scene: SceneFactory = Box::new(|_, _, _| Ok(Box::new(ClearScene)));
    let mut off = Offscreen::new(args.size, scene)?;
    let frame_at = |k: u64| {
        let t = k as f64 / args.fps;
        FrameState {
            time: t,
            params: (input.params)(t),
            camera: CameraControl::default(),
        }
    };
    let result = if is_video {
        encode(&out, &wav, args.size, args.fps, n, |k| {
            Ok(off.frame(&frame_at(k))?.into_raw())
        })
    } else {
        let frames = dir.join("frames");
        std::fs::create_dir_all(&frames)?;
        for k in 0..n {
            let img = off.frame(&frame_at(k))?;
            let p = frames.join(format!("{k:05}.png"));
            img.save(&p)
                .with_context(|| format!("cannot write {}", p.display()))?;
        }
        Ok(())
    };
    if temp {
        std::fs::remove_dir_all(&dir).ok();
    }
    result?;
    if is_video {
        println!(
            "wrote {} ({n} frames at {} fps, {}x{}, with the speech)",
            out.display(),
            args.fps,
            args.size.0,
            args.size.1
        );
    } else {
        println!(
            "wrote {n} frames to {}/frames, the sound to {} and the script to {}",
            dir.display(),
            wav.display(),
            script_path.display()
        );
    }
    Ok(())
}

/// Pipes raw RGBA frames to ffmpeg, muxed with the WAV.
fn encode(
    out: &Path,
    wav: &Path,
    size: (u32, u32),
    fps: f64,
    frames: u64,
    mut frame: impl FnMut(u64) -> Result<Vec<u8>>,
) -> Result<()> {
    if size.0 % 2 == 1 || size.1 % 2 == 1 {
        bail!(
            "--size {}x{}: a video needs even sides (yuv420p)",
            size.0,
            size.1
        );
    }
    let mut child = Command::new("ffmpeg")
        .args([
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgba",
        ])
        .args(["-s", &format!("{}x{}", size.0, size.1)])
        .args(["-framerate", &format!("{fps}"), "-i", "-", "-i"])
        .arg(wav)
        .args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-c:a", "aac"])
        .arg(out)
        .stdin(Stdio::piped())
        .spawn()
        .context("cannot run ffmpeg (scripts/setup installs it)")?;
    {
        let stdin = child.stdin.as_mut().context("ffmpeg has no stdin")?;
        for k in 0..frames {
            let data = frame(k)?;
            stdin
                .write_all(&data)
                .context("ffmpeg stopped reading frames")?;
        }
    }
    drop(child.stdin.take());
    let status = child.wait()?;
    if !status.success() {
        bail!("ffmpeg failed ({status}) writing {}", out.display());
    }
    Ok(())
}

/// The native phoneme-script form (DESIGN.md, "Phoneme script").
fn script_ron(language: &str, phones: &[TimedPhone], audio: Option<&str>) -> String {
    let mut s = format!("PhonemeScript(language: {language:?}, alphabet: Sampa, audio: ");
    match audio {
        Some(a) => s.push_str(&format!("Some({a:?}),\n")),
        None => s.push_str("None,\n"),
    }
    s.push_str("  phones: [\n");
    for p in phones {
        s.push_str(&format!(
            "    (phone: {:?}, start: {:.4}, end: {:.4}),\n",
            p.phone, p.start, p.end
        ));
    }
    s.push_str("  ])\n");
    s
}
