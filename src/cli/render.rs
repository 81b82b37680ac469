//! `talkinghead render`: one script (or trajectory CSV) to an mp4 with its sound, or to a
//! directory of numbered PNGs and a WAV, offscreen.

use std::path::PathBuf;

use anyhow::{Context, Result};
use talkinghead::experiment::backend::GpuBackend;
use talkinghead::experiment::batch::Backend;
use talkinghead::experiment::stimuli::{Modality, DEFAULT_BACKGROUND};
use talkinghead::experiment::stimulus::{render_stimulus, Conditions, Output, StimulusTimes};
use talkinghead::experiment::{Fps, Mask, NoiseKind, Sound};
use talkinghead::render::{parse_color, parse_size, Antialias};

use super::channels::ChannelArgs;

/// Render a phoneme script or a trajectory CSV offscreen: frame k shows time k/fps exactly.
///
/// An `.mp4` output is H.264 (yuv420p) with the script's sound (or --audio) muxed so that its
/// first sample is at t = 0, made by `ffmpeg` with fixed single-thread, bit-exact settings: the same
/// input gives the same file. Any other output is a directory of frame_00000.png … and audio.wav.
/// The number of frames is ⌈duration·fps⌉.
///
/// Example: talkinghead render assets/demo/aba.ron -o aba.mp4 --size 640x480 --fps 50
///
/// Blinks, gaze and head motion are off: --blink, --gaze and --head-motion turn them on, drawn
/// from --seed N (the same seed gives the same frames); the six parameters stay the same.
///
/// With --gltf OUT.glb instead of -o: the speaker's clone as a binary glTF that viewers play
/// (three.js, Blender…), its morph weights animated at --fps: animation `speech` drives the six
/// parameter targets, `speech-arkit` the clone's ARKit targets; the sound is copied to OUT.wav.
/// Only --speaker, --fps, --audio, --articulation-gain and --lenient apply.
/// Example: talkinghead render assets/demo/aba.ron --gltf aba.glb --fps 60
#[derive(clap::Args)]
#[command(
    verbatim_doc_comment,
    about = "Render a script or trajectory offscreen: PNG frames, or a video with sound"
)]
pub struct Args {
    /// A phoneme script (.ron, .TextGrid, .pho, .lab) or a trajectory CSV (then give --audio).
    pub script: PathBuf,
    /// OUT.mp4, or a directory for PNG frames and audio.wav.
    #[arg(short, long, required_unless_present = "gltf")]
    pub output: Option<PathBuf>,
    /// Write OUT.glb, the clone with the speech as a glTF animation, instead of a video.
    #[arg(long, conflicts_with = "output")]
    pub gltf: Option<PathBuf>,
    /// A speaker clone directory or the name of a bundled speaker (default: the default speaker).
    #[arg(long)]
    pub speaker: Option<String>,
    /// Frame size, WxH (even numbers for an mp4).
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Frames per second: 25, 29.97 or 30000/1001.
    #[arg(long, default_value = "50")]
    pub fps: Fps,
    /// Camera: front, profile or three-quarter.
    #[arg(long, default_value = "front")]
    pub view: String,
    /// A WAV that replaces the script's own sound (required for sound with a trajectory CSV).
    #[arg(long)]
    pub audio: Option<PathBuf>,
    /// Background colour, #rrggbb (also the colour of masks).
    #[arg(long, value_parser = parse_color)]
    pub background: Option<[u8; 3]>,
    /// av: face and sound; video-only: no audio stream; audio-only: the still neutral face.
    #[arg(long, default_value = "av", value_parser = Modality::parse)]
    pub modality: Modality,
    /// Shift of the sound against the face in ms; positive: the sound comes later.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub av_offset_ms: f64,
    /// Scales the trajectory around rest (a = 0): <1 hypo-, >1 hyper-articulation.
    #[arg(long, default_value_t = 1.0)]
    pub articulation_gain: f64,
    /// Hide part of the face: none, mouth, lower-face, upper-face.
    #[arg(long, default_value = "none", value_parser = Mask::parse)]
    pub mask: Mask,
    /// Gaussian blur of the frames, σ in pixels.
    #[arg(long, default_value_t = 0.0)]
    pub blur: f64,
    /// Add noise to the sound at this signal-to-noise ratio, in dB.
    #[arg(long, allow_hyphen_values = true)]
    pub audio_snr_db: Option<f64>,
    /// The noise for --audio-snr-db: white, or speech (shaped like the sound's long-term spectrum).
    #[arg(long, default_value = "white", value_parser = NoiseKind::parse)]
    pub noise: NoiseKind,
    /// Seed of the noise (the same seed gives the same noise).
    #[arg(long, default_value_t = 1)]
    pub noise_seed: u64,
    /// A phoneme the speaker has no target for takes one of its class (with a warning) instead
    /// of failing.
    #[arg(long)]
    pub lenient: bool,
    /// How edges are smoothed.
    #[arg(long, value_enum, default_value_t = Antialias::Fxaa)]
    pub antialias: Antialias,
    #[command(flatten)]
    pub channels: ChannelArgs,
}

pub fn run(args: Args) -> Result<()> {
    if let Some(glb) = &args.gltf {
        return super::render_gltf::run(&args, glb);
    }
    let output = args
        .output
        .clone()
        .context("give -o OUT.mp4 or --gltf OUT.glb")?;
    if args.fps.as_f64() <= 0.0 {
        anyhow::bail!("--fps must be positive");
    }
    let backend = GpuBackend {
        lenient: args.lenient,
        antialias: args.antialias,
    };
    let speaker = backend
        .speaker(args.speaker.as_deref())
        .map_err(anyhow::Error::msg)?;
    backend.check_view(&args.view).map_err(anyhow::Error::msg)?;
    let loaded = backend
        .load(&args.script, &speaker)
        .map_err(anyhow::Error::msg)?;
    let sound_path = args.audio.clone().or(loaded.audio.clone());
    let sound = match (&sound_path, args.modality) {
        (_, Modality::VideoOnly) | (None, _) => None,
        (Some(p), _) => Some(Sound::read_wav(p)?),
    };
    if sound.is_none() && args.modality == Modality::Av {
        log::warn!(
            "{}: no sound (the script names none and --audio is not given); the audio stream is silence",
            args.script.display()
        );
    }
    let background = args.background.unwrap_or(DEFAULT_BACKGROUND);
    let mut source = backend
        .renderer(&speaker, &args.view, args.size, background)
        .map_err(anyhow::Error::msg)?;
    let cond = Conditions {
        modality: args.modality,
        articulation_gain: args.articulation_gain,
        mask: args.mask,
        blur: args.blur,
        av_offset_ms: args.av_offset_ms,
        noise: args
            .audio_snr_db
            .map(|db| (db, args.noise, args.noise_seed)),
        background,
        channels: args.channels.options(false),
    };
    let out = Output::from_path(&output);
    let frames = args.fps.frame_count(loaded.track.duration());
    let bar = indicatif::ProgressBar::new(frames);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} frames ({per_sec}, eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let t0 = std::time::Instant::now();
    let r = render_stimulus(
        source.as_mut(),
        loaded.track.as_ref(),
        sound,
        args.fps,
        &cond,
        &out,
        &mut |k| bar.set_position(k),
    )
    .with_context(|| format!("rendering {}", args.script.display()))?;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "{}: {} frames at {} fps ({:.3} s{}) in {:.1} s ({:.1} frames/s, {:.2}× real time)",
        output.display(),
        r.frames,
        args.fps,
        r.duration,
        if r.audio.is_some() {
            ", with sound"
        } else {
            ", no sound"
        },
        secs,
        r.frames as f64 / secs,
        r.duration / secs
    );
    println!("{}", stage_report(&r.times, r.frames));
    Ok(())
}

/// The time per frame of each stage, one line.
fn stage_report(t: &StimulusTimes, frames: u64) -> String {
    let n = frames.max(1) as f64;
    let ms = |s: f64| format!("{:.2} ms", s * 1e3 / n);
    let mut parts = Vec::new();
    if let Some(c) = t.render.as_ref().and_then(|r| r.cpu) {
        parts.push(format!(
            "CPU renderer: deform {}, visibility {}, shading {}, antialiasing {}",
            ms(c.deform),
            ms(c.visible),
            ms(c.shade),
            ms(c.antialias)
        ));
    } else if let Some(r) = &t.render {
        match (r.deform, r.draw) {
            (Some(d), Some(w)) => parts.push(format!("deform {}, draw {} (device)", ms(d), ms(w))),
            _ => parts.push("deform, draw: no timestamp queries on this adapter".into()),
        }
        parts.push(format!(
            "submit {}, wait for the device {}, readback {}",
            ms(r.submit),
            ms(r.wait),
            ms(r.readback)
        ));
    }
    parts.push(format!("blur/mask/hash {}", ms(t.conditions)));
    match &t.encode {
        Some(e) => parts.push(format!(
            "encode {} (ffmpeg's CPU, beside rendering), waited for the encoder {}, encoder tail {:.2} s",
            e.ffmpeg_cpu.map_or("unknown".to_string(), ms),
            ms(e.queue_wait),
            e.finish
        )),
        None => parts.push(format!("PNG writing {}", ms(t.output))),
    }
    format!("per frame: {}", parts.join("; "))
}
