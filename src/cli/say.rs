//! `talkinghead say`: text-to-audiovisual speech. espeak-ng gives the sound and the timed
//! phonemes; they are played in the window, or rendered to a video (or frames + WAV) with `-o`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use talkinghead::channels::Envelope;
use talkinghead::experiment::video::{write_png_frame, Mp4Writer};
use talkinghead::experiment::Fps;
use talkinghead::phonetics::ron_script;
use talkinghead::player::espeak;
use talkinghead::player::scene::BACKGROUND;
use talkinghead::render::{FrameRenderer, GpuContext, View};

use super::channels::ChannelArgs;
use super::playback::{self, RunOptions};

/// Say a sentence: espeak-ng synthesises it, the face articulates it.
///
/// Without -o it plays in a window with its sound (see `talkinghead play --help` for the
/// controls); with -o it renders a video (.mp4, .mkv, .mov, through ffmpeg) or, for any other
/// path, a directory of PNG frames with speech.wav and script.ron (which `play` reads).
///
/// The face blinks, moves its eyes and its head a little (seeded: --seed N gives the same
/// face every run); --no-blink, --no-gaze and --no-head-motion turn one off, --still all three.
///
/// Example: talkinghead say "Bonjour, je suis content de vous voir."
///
/// Example: talkinghead say "Hello there" --voice en -o hello.mp4
#[derive(clap::Args)]
#[command(
    verbatim_doc_comment,
    about = "Say a sentence: espeak-ng gives sound and phonemes, the face speaks them"
)]
pub struct Args {
    /// The text to say.
    pub text: String,
    /// espeak-ng voice: a language such as fr, en, en-us (`espeak-ng --voices` lists them).
    #[arg(long, default_value = "fr")]
    pub voice: String,
    /// Render to this video file (.mp4, .mkv, .mov) or directory instead of opening a window.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Speaker clone: a directory, or the name of a bundled speaker (default: assets/speakers/default).
    #[arg(long)]
    pub speaker: Option<String>,
    /// Frame size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480", value_parser = talkinghead::render::parse_size)]
    pub size: (u32, u32),
    /// Frames per second of the rendered video.
    #[arg(long, default_value_t = 50)]
    pub fps: u32,
    /// In the window: start with looping on.
    #[arg(long = "loop")]
    pub looping: bool,
    /// In the window: quit after this many presented frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// In the window: save the last presented frame to this PNG.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    #[command(flatten)]
    pub channels: ChannelArgs,
}

pub fn run(args: Args) -> Result<()> {
    let clone = playback::load_speaker(args.speaker.as_deref())?;
    let (channels, units) = playback::channels_for(&clone, &args.channels)?;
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
    let Some(out) = args.output else {
        let input = playback::from_script(&speech.script(&lang, None), &clone, true)?;
        let result = playback::play_in_window(
            input,
            RunOptions {
                title: format!("talkinghead — \"{}\"", args.text),
                size: args.size,
                frames: args.frames,
                screenshot: args.screenshot,
                looping: args.looping,
                stats: false,
                antialias: Default::default(),
                pcm: Some(speech.pcm),
                clone,
                channels,
                units,
            },
        );
        return result;
    };
    if args.fps == 0 || args.fps > 1000 {
        bail!("--fps {} is out of range; expected 1 to 1000", args.fps);
    }
    let fps = Fps::new(args.fps);
    let is_video = out
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "mp4" | "mkv" | "mov"));
    // The script and the sound are written first (for a directory they are part of the output).
    let dir = if is_video {
        std::env::temp_dir().join(format!("talkinghead-say-{}", std::process::id()))
    } else {
        out.clone()
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let script_path = dir.join("script.ron");
    let wav = dir.join("speech.wav");
    let script = speech.script(&lang, Some(wav.clone()));
    ron_script::write(&script, &script_path)?;
    speech.pcm.write_wav(&wav)?;
    let input = playback::from_script(&script, &clone, true)?;
    let duration = input.duration().max(speech.pcm.duration());
    let n = fps.frame_count(duration);
    let envelope =
        Envelope::from_samples(&speech.pcm.samples, speech.pcm.channels, speech.pcm.rate);
    let animation = input.animate(&channels, Some(&envelope));
    let mut renderer = FrameRenderer::with_units(
        GpuContext::new_headless()?,
        &clone,
        units.as_ref(),
        View::Front,
        args.size,
        BACKGROUND,
    )?;
    renderer.set_texture_blend(clone.file.texture_blend);
    let mut frame = |k: u64| {
        let (params, pose) = animation.at(fps.time_of(k));
        renderer.frame_posed(&params, &pose)
    };
    let result = (|| -> Result<()> {
        if is_video {
            let mut writer = Mp4Writer::start(&out, args.size, fps, Some(&wav))?;
            for k in 0..n {
                writer.write(&frame(k))?;
            }
            writer.finish()?;
        } else {
            let frames = dir.join("frames");
            std::fs::create_dir_all(&frames)
                .with_context(|| format!("cannot create {}", frames.display()))?;
            for k in 0..n {
                write_png_frame(&frames, k, &frame(k))?;
            }
        }
        Ok(())
    })();
    if is_video {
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
            "wrote {n} frames to {}, the sound to {} and the script to {}",
            dir.join("frames").display(),
            wav.display(),
            script_path.display()
        );
    }
    Ok(())
}
