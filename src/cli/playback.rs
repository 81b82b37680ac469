//! What `play` and `say` share: reading what to play (a phoneme script or a trajectory CSV),
//! choosing the clock (the sound card when there is sound, else monotonic, said in one line),
//! opening the window and reporting what it measured.
//!
//! Until the phonetics module is on main, scripts are read here in their native RON form only, and
//! their parameters come from per-phone targets (the speaker's `speaker.ron`, else a small table by
//! phone class) interpolated between phone centres, without coarticulation.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use serde::Deserialize;
use talkinghead::model::speaker::SpeakerFile;
use talkinghead::params::{Params, NAMES, N_PARAMS};
use talkinghead::player::audio::{self, Pcm};
use talkinghead::player::clock::{Clock, MonotonicClock, SystemWall};
use talkinghead::player::track::TimedPhone;
use talkinghead::player::window::{self, ClearScene, SceneFactory, Show, WindowOptions};

/// What there is to play.
pub struct Input {
    pub phones: Vec<TimedPhone>,
    pub params: Box<dyn Fn(f64) -> Params>,
    pub duration: f64,
    pub audio: Option<PathBuf>,
}

#[derive(Deserialize)]
#[serde(rename = "PhonemeScript")]
struct ScriptFile {
    #[serde(default)]
    #[allow(dead_code)]
    language: String,
    #[serde(default)]
    #[allow(dead_code)]
    alphabet: Alphabet,
    #[serde(default)]
    audio: Option<String>,
    phones: Vec<PhoneRow>,
}

#[derive(Deserialize, Default)]
enum Alphabet {
    #[default]
    Sampa,
    Ipa,
}

#[derive(Deserialize)]
struct PhoneRow {
    phone: String,
    start: f64,
    end: f64,
}

/// Reads a phoneme script (`.ron`) or a trajectory CSV (`.csv`).
pub fn load(path: &Path, speaker: Option<&Path>) -> Result<Input> {
    let is_csv = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    if is_csv {
        return load_csv(path);
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let file: ScriptFile = ron::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}:{}: not a phoneme script ({}); expected PhonemeScript(language: .., alphabet: Sampa, audio: .., phones: [(phone: \"a\", start: 0.0, end: 0.1), ..])",
            path.display(),
            e.span.start.line,
            e.code
        )
    })?;
    let phones: Vec<TimedPhone> = file
        .phones
        .into_iter()
        .map(|p| TimedPhone {
            phone: p.phone,
            start: p.start,
            end: p.end,
        })
        .collect();
    for (i, p) in phones.iter().enumerate() {
        if !p.start.is_finite() || !p.end.is_finite() || p.end <= p.start || p.start < 0.0 {
            bail!(
                "{}: phone {} [{}] runs from {} to {}: expected 0 <= start < end",
                path.display(),
                i + 1,
                p.phone,
                p.start,
                p.end
            );
        }
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let audio = file.audio.map(|a| dir.join(a));
    let targets = speaker_targets(speaker)?;
    let duration = phones.last().map_or(0.0, |p| p.end);
    let params = phone_trajectory(phones.clone(), targets);
    Ok(Input {
        phones,
        params,
        duration,
        audio,
    })
}

fn speaker_targets(speaker: Option<&Path>) -> Result<Option<SpeakerFile>> {
    let Some(dir) = speaker else { return Ok(None) };
    let path = dir.join("speaker.ron");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let s: SpeakerFile = ron::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{}:{}: {}", path.display(), e.span.start.line, e.code))?;
    Ok(Some(s))
}

/// Targets by phone class, in the parameter order (jaw_open, jaw_advance, lip_protrusion,
/// lip_opening, lip_raise, larynx), for scripts played without a speaker's own targets.
fn class_target(phone: &str) -> Params {
    match phone {
        "a" | "A" | "a~" | "A:" | "aI" | "aU" => [1.5, 0.0, -0.3, 0.8, 0.0, 0.0],
        "E" | "e" | "e~" | "{" | "e@" | "eI" => [0.9, 0.0, -0.6, 0.4, 0.0, 0.0],
        "i" | "I" | "i:" | "j" | "J" | "I@" => [0.4, 0.0, -1.0, 0.1, 0.0, 0.3],
        "u" | "u:" | "U" | "w" | "H" | "y" | "U@" => [0.3, 0.0, 1.5, -0.3, 0.0, -0.3],
        "o" | "O" | "o~" | "O:" | "2" | "9" | "9~" | "Q" | "@U" | "OI" => {
            [0.8, 0.0, 1.0, 0.2, 0.0, -0.2]
        }
        "@" | "V" | "3:" => [0.6, 0.0, 0.0, 0.3, 0.0, 0.0],
        "p" | "b" | "m" => [0.2, 0.0, 0.0, -1.5, 0.0, 0.0],
        "f" | "v" => [0.3, 0.0, -0.2, -0.5, 1.2, 0.0],
        "S" | "Z" | "tS" | "dZ" => [0.3, 0.0, 1.0, 0.0, 0.0, 0.0],
        "_" | "" | "#" | "sil" | "sp" | "pau" => [0.0; N_PARAMS],
        _ => [0.4, 0.0, -0.2, 0.1, 0.0, 0.0],
    }
}

/// Targets at phone centres, linear in between, rest at both ends.
fn phone_trajectory(
    phones: Vec<TimedPhone>,
    speaker: Option<SpeakerFile>,
) -> Box<dyn Fn(f64) -> Params> {
    let mut keys: Vec<(f64, Params)> = vec![(0.0, [0.0; N_PARAMS])];
    for p in &phones {
        let target = speaker
            .as_ref()
            .and_then(|s| s.targets.get(&p.phone))
            .map(|t| t.params)
            .unwrap_or_else(|| class_target(&p.phone));
        keys.push((0.5 * (p.start + p.end), target));
    }
    if let Some(last) = phones.last() {
        keys.push((last.end, [0.0; N_PARAMS]));
    }
    Box::new(move |t| interpolate(&keys, t))
}

fn interpolate(keys: &[(f64, Params)], t: f64) -> Params {
    let i = keys.partition_point(|k| k.0 <= t);
    if i == 0 {
        return keys.first().map_or([0.0; N_PARAMS], |k| k.1);
    }
    if i == keys.len() {
        return keys[i - 1].1;
    }
    let (t0, a) = keys[i - 1];
    let (t1, b) = keys[i];
    let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
    std::array::from_fn(|k| a[k] + (b[k] - a[k]) * w)
}

fn load_csv(path: &Path) -> Result<Input> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines().enumerate();
    let header = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    let want = format!("time,{}", NAMES.join(","));
    if header != want {
        bail!(
            "{}:1: the header is \"{header}\"; expected \"{want}\"",
            path.display()
        );
    }
    let mut keys: Vec<(f64, Params)> = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        if cols.len() != N_PARAMS + 1 {
            bail!(
                "{}:{}: {} columns; expected {}",
                path.display(),
                i + 1,
                cols.len(),
                N_PARAMS + 1
            );
        }
        let num = |s: &str| -> Result<f64> {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .with_context(|| format!("{}:{}: \"{s}\" is not a number", path.display(), i + 1))
        };
        let t = num(cols[0])?;
        if keys.last().is_some_and(|k| k.0 >= t) {
            bail!("{}:{}: time {t} does not increase", path.display(), i + 1);
        }
        let mut p = [0.0; N_PARAMS];
        for k in 0..N_PARAMS {
            p[k] = num(cols[k + 1])?;
        }
        keys.push((t, p));
    }
    if keys.is_empty() {
        bail!("{}: no rows after the header", path.display());
    }
    // The last row is drawn for one frame interval.
    let step = if keys.len() > 1 {
        keys[keys.len() - 1].0 - keys[keys.len() - 2].0
    } else {
        0.0
    };
    let duration = keys[keys.len() - 1].0 + step;
    Ok(Input {
        phones: Vec::new(),
        params: Box::new(move |t| interpolate(&keys, t)),
        duration,
        audio: None,
    })
}

/// How to run the window, from the common flags.
pub struct RunOptions {
    pub title: String,
    pub size: (u32, u32),
    pub frames: Option<u64>,
    pub screenshot: Option<PathBuf>,
    pub looping: bool,
    /// Sound already in memory (say); else `Input::audio` is loaded.
    pub pcm: Option<Pcm>,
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
        .duration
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
    let show = Show {
        clock,
        params: input.params,
        phones: input.phones,
        audio: audio_out,
    };
    let scene: SceneFactory = Box::new(|_, _, _| Ok(Box::new(ClearScene)));
    let report = window::run(
        show,
        scene,
        WindowOptions {
            title: opts.title,
            size: opts.size,
            frames: opts.frames,
            screenshot: opts.screenshot,
        },
    )?;
    println!(
        "presented {} frames at {}x{} on {}, present mode {}: mean frame interval {:.2} ms, draw+present {:.2} ms",
        report.frames,
        report.size.0,
        report.size.1,
        report.adapter,
        report.present_mode,
        report.mean_interval_ms,
        report.mean_render_ms
    );
    if let Some((path, t)) = report.screenshot {
        println!(
            "screenshot {} shows t = {t:.6} s (copied from the {})",
            path.display(),
            report.screenshot_source
        );
    }
    Ok(())
}

/// Parses `640x480`.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("\"{s}\" is not a size; expected WIDTHxHEIGHT, e.g. 640x480"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| (16..=8192).contains(&n))
            .ok_or_else(|| format!("\"{s}\": each side must be a whole number from 16 to 8192"))
    };
    Ok((p(w)?, p(h)?))
}
