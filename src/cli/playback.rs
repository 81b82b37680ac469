//! What `play` and `say` share: loading what to play through the library's utterance path
//! (showing its warnings), choosing the clock (the sound card when there is sound, else
//! monotonic, said in one line), opening the window with the channels and reporting what it
//! measured.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use talkinghead::channels::{ChannelOptions, Envelope};
use talkinghead::model::SpeakerClone;
use talkinghead::phonetics::PhonemeScript;
use talkinghead::player::audio;
use talkinghead::player::clock::{Clock, MonotonicClock, SystemWall};
use talkinghead::player::scene::HeadScene;
use talkinghead::player::window::{self, Show, WindowOptions};
use talkinghead::render::{Antialias, FaceUnits};
use talkinghead::sound::Sound;
use talkinghead::utterance::{self, Speaker, Utterance};

use super::channels::ChannelArgs;

/// The clone `--speaker` names (a directory or a bundled name; none: the default speaker).
pub fn load_speaker(arg: Option<&str>) -> Result<SpeakerClone> {
    Ok(utterance::load_speaker(arg)?)
}

/// Reads a trajectory CSV (`.csv`) or a phoneme script (.ron, .TextGrid, .pho, .lab), whose
/// trajectory is built with the clone's targets and coarticulation model; prints its warnings.
pub fn load(path: &Path, clone: &SpeakerClone, lenient: bool) -> Result<Utterance> {
    let u = Utterance::load(path, Speaker::Clone(clone), lenient)
        .with_context(|| format!("in {}", path.display()))?;
    warn(&u);
    Ok(u)
}

/// The trajectory of a script with the clone's targets and coarticulation model; prints its
/// warnings.
pub fn from_script(
    script: &PhonemeScript,
    clone: &SpeakerClone,
    lenient: bool,
) -> Result<Utterance> {
    let u = Utterance::from_script(script, Speaker::Clone(clone), lenient)?;
    warn(&u);
    Ok(u)
}

fn warn(u: &Utterance) {
    for w in &u.warnings {
        eprintln!("warning: {w}");
    }
}

/// The channels `args` ask for (on by default) and the Face Units that draw blinks and gaze,
/// with one line saying which are on. A speaker without the units plays without blinks and gaze
/// (saying why), unless `--blink` or `--gaze` asked for them.
pub fn channels_for(
    clone: &SpeakerClone,
    args: &ChannelArgs,
) -> Result<(ChannelOptions, Option<FaceUnits>)> {
    let mut options = args.options(true);
    let units = match utterance::face_units_for(clone, &options) {
        Ok(u) => u,
        Err(e) if !(args.blink || args.gaze) => {
            println!("no blinks or gaze: {e}");
            options.blink = false;
            options.gaze = false;
            None
        }
        Err(e) => return Err(e.into()),
    };
    println!("channels: {}", options.describe());
    Ok((options, units))
}

/// How to run the window, from the common flags.
pub struct RunOptions {
    pub title: String,
    pub size: (u32, u32),
    pub frames: Option<u64>,
    pub screenshot: Option<PathBuf>,
    pub looping: bool,
    /// Print frame times once a second, and their distribution at the end.
    pub stats: bool,
    pub antialias: Antialias,
    /// Sound already in memory (say); else the utterance's `audio` is loaded.
    pub pcm: Option<Sound>,
    pub clone: SpeakerClone,
    /// Blinks, gaze and head motion, and the Face Units that draw blinks and gaze.
    pub channels: ChannelOptions,
    pub units: Option<FaceUnits>,
}

/// Plays `input` in a window and prints what was measured.
pub fn play_in_window(input: Utterance, opts: RunOptions) -> Result<()> {
    // Before opening the sound: without a display there is nothing to play it with.
    window::check_display()?;
    let pcm = match (opts.pcm, &input.audio) {
        (Some(p), _) => Some(p),
        (None, Some(path)) => Some(audio::load_wav(path)?),
        (None, None) => None,
    };
    let duration = input
        .duration()
        .max(pcm.as_ref().map_or(0.0, |p| p.duration()));
    let envelope = pcm
        .as_ref()
        .map(|p| Envelope::from_samples(&p.samples, p.channels, p.rate));
    let (mut clock, audio_out): (Box<dyn Clock>, _) = match &pcm {
        Some(p) => match audio::play(p, duration) {
            Ok((out, clock)) => (Box::new(clock), Some(out)),
            Err(e) => {
                println!("no sound ({e}); the animation runs on a monotonic clock");
                (
                    Box::new(MonotonicClock::new(Arc::new(SystemWall::new()), duration)),
                    None,
                )
            }
        },
        None => {
            println!("no audio for this input; the animation runs on a monotonic clock");
            (
                Box::new(MonotonicClock::new(Arc::new(SystemWall::new()), duration)),
                None,
            )
        }
    };
    if opts.looping {
        clock.set_looping(true);
    }
    println!("{}", clock.describe());
    let animation = input.animate(&opts.channels, envelope.as_ref());
    let channels = animation.channels;
    let input = animation.utterance;
    let source = input.track;
    let show = Show {
        clock,
        params: Box::new(move |t| source.at(t)),
        pose: Box::new(move |t| {
            channels
                .as_ref()
                .map_or(talkinghead::channels::Pose::REST, |c| c.at(t))
        }),
        phones: input.phones,
        audio: audio_out,
    };
    let scene = HeadScene::factory(opts.clone, opts.units, opts.antialias);
    let report = window::run(
        show,
        scene,
        WindowOptions {
            title: opts.title,
            size: opts.size,
            frames: opts.frames,
            screenshot: opts.screenshot,
            stats: opts.stats,
        },
    )?;
    println!(
        "presented {} frames at {}x{} on {}, present mode {}: mean frame interval {:.2} ms, acquire+draw+present {:.2} ms (acquire {:.2} ms)",
        report.frames,
        report.size.0,
        report.size.1,
        report.adapter,
        report.present_mode,
        report.mean_interval_ms,
        report.mean_render_ms,
        report.mean_acquire_ms
    );
    if opts.stats {
        let [p50, p95, p99, max] = report.interval_percentiles_ms;
        println!(
            "frame interval: median {p50:.2} ms, p95 {p95:.2} ms, p99 {p99:.2} ms, max {max:.2} ms ({:.1} frames/s from the mean)",
            1e3 / report.mean_interval_ms.max(1e-9)
        );
        if let Some(kb) = peak_resident_kb() {
            println!("memory: peak resident {:.1} MB", kb as f64 / 1024.0);
        }
    }
    if let Some((callbacks, frames, latency, underruns)) = report.audio {
        println!(
            "sound: {callbacks} callbacks, {frames} frames delivered, {underruns} underruns, output latency reported {:.1} ms (subtracted from the clock)",
            latency * 1e3
        );
    }
    if let Some((path, t)) = report.screenshot {
        println!(
            "screenshot {} shows t = {t:.6} s (copied from the {})",
            path.display(),
            report.screenshot_source
        );
    }
    Ok(())
}

/// The process's peak resident memory (VmHWM), in KiB, where the system tells it.
fn peak_resident_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}
