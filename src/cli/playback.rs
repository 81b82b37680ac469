//! What `play` and `say` share: reading what to play (a phoneme script in any format the
//! phonetics module reads, or a trajectory CSV), choosing the clock (the sound card when there is
//! sound, else monotonic, said in one line), opening the window and reporting what it measured.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use talkinghead::model::{resolve_speaker, SpeakerClone};
use talkinghead::phonetics::{
    load_script, read_csv, LoadOptions, ParamSource, PhonemeScript, SpeakerModel,
};
use talkinghead::player::audio::{self, Pcm};
use talkinghead::player::clock::{Clock, MonotonicClock, SystemWall};
use talkinghead::player::scene::HeadScene;
use talkinghead::player::track::{phones_of_labels, TimedPhone};
use talkinghead::player::window::{self, Show, WindowOptions};

/// What there is to play.
pub struct Input {
    pub phones: Vec<TimedPhone>,
    pub source: Box<dyn ParamSource>,
    pub audio: Option<PathBuf>,
}

/// The clone `--speaker` names (a directory or a bundled name; none: the default speaker).
pub fn load_speaker(arg: Option<&str>) -> Result<SpeakerClone> {
    let dir = resolve_speaker(arg)?;
    Ok(SpeakerClone::load(&dir)?)
}

/// Reads a trajectory CSV (`.csv`) or a phoneme script (.ron, .TextGrid, .pho, .lab), whose
/// trajectory is built with the clone's targets and coarticulation model.
pub fn load(path: &Path, clone: &SpeakerClone, lenient: bool) -> Result<Input> {
    let is_csv = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    if is_csv {
        return Ok(Input {
            phones: Vec::new(),
            source: Box::new(read_csv(path)?),
            audio: None,
        });
    }
    let script = load_script(path, &LoadOptions::default())?;
    from_script(&script, clone, lenient).with_context(|| format!("in {}", path.display()))
}

/// The trajectory of a script with the clone's targets and coarticulation model.
pub fn from_script(script: &PhonemeScript, clone: &SpeakerClone, lenient: bool) -> Result<Input> {
    let speaker = SpeakerModel::of_clone(&clone.file, &clone.mesh)
        .with_context(|| format!("speaker {}", clone.dir.display()))?;
    let traj = speaker.trajectory(script, lenient)?;
    for w in traj.warnings() {
        eprintln!("warning: {w}");
    }
    Ok(Input {
        phones: phones_of_labels(traj.labels()),
        source: Box::new(traj),
        audio: script.audio.clone(),
    })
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
    /// Sound already in memory (say); else `Input::audio` is loaded.
    pub pcm: Option<Pcm>,
    pub clone: SpeakerClone,
}

/// Plays `input` in a window and prints what was measured.
pub fn play_in_window(input: Input, opts: RunOptions) -> Result<()> {
    // Before opening the sound: without a display there is nothing to play it with.
    window::check_display()?;
    let pcm = match (opts.pcm, &input.audio) {
        (Some(p), _) => Some(p),
        (None, Some(path)) => Some(audio::load_wav(path)?),
        (None, None) => None,
    };
    let duration = input
        .source
        .duration()
        .max(pcm.as_ref().map_or(0.0, |p| p.duration()));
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
    let source = input.source;
    let show = Show {
        clock,
        params: Box::new(move |t| source.at(t)),
        phones: input.phones,
        audio: audio_out,
    };
    let scene = HeadScene::factory(opts.clone);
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
    }
    if let Some((callbacks, frames, latency)) = report.audio {
        println!(
            "sound: {callbacks} callbacks, {frames} frames delivered, output latency reported {:.1} ms (subtracted from the clock)",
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
