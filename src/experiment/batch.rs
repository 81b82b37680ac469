//! Running a stimulus list: each row is resolved (speaker, script, sound), skipped when the
//! directory already holds it from the same inputs, otherwise rendered; `--jobs` threads share the
//! rows, each with its own renderer; `--shard K/N` takes rows whose 0-based index is K−1 mod N. A
//! bad row is reported and the others go on. The stimuli a job makes are measured in batches of
//! up to [`CHECK_BATCH`] stimuli or [`CHECK_FRAMES`] frames, one ffmpeg decoding each batch
//! (the decoded frames' and samples' hashes, and the A/V offset: a stimulus fails when that is
//! more than [`SYNC_TOLERANCE_MS`] from the asked one). Each measured stimulus is appended to
//! the manifest's journal at once, so that a killed run loses only what was not yet measured;
//! the manifest is written at the end, in row order. A renderer that fails (a lost GPU device)
//! is dropped and the next stimulus makes a new one.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::manifest::{dir_sha256, Entry, Failure, Journal, Manifest};
use super::stimuli::{fmt_num, Modality, RowError, Stimulus, StimulusList};
use super::stimulus::{render_stimulus, Conditions, Output};
use super::sync::measure_decoded;
use super::video::{
    decode_files, decode_once, ffmpeg_version, Decoded, X264_CRF, X264_PARAMS, X264_PRESET,
};
use super::{sha256_file, ExperimentError, FrameSource, ParamSource, TOOL_VERSION};
use crate::sound::Sound;

/// How far (ms) the offset measured in a file may be from the one asked before the stimulus fails.
pub const SYNC_TOLERANCE_MS: f64 = 1.0;

/// A script loaded for a speaker.
pub struct Loaded {
    pub track: Box<dyn ParamSource>,
    /// The script's own sound, if it names one.
    pub audio: Option<PathBuf>,
}

/// The speaker a row asks for, found.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Speaker {
    pub dir: PathBuf,
}

/// What the batch needs from the rest of the program: finding speakers, reading scripts,
/// and making renderers. The real one wraps `render` and `phonetics`; tests use fakes.
pub trait Backend: Sync {
    /// A speaker directory, or a bundled speaker's name; `None`: the default speaker.
    fn speaker(&self, name: Option<&str>) -> Result<Speaker, String>;
    /// Checks a view name (front, profile, …).
    fn check_view(&self, view: &str) -> Result<(), String>;
    /// Reads a script or a trajectory CSV into parameters over time for this speaker.
    fn load(&self, script: &Path, speaker: &Speaker) -> Result<Loaded, String>;
    /// A renderer for this speaker, view, size and background; made once per job and reused.
    fn renderer(
        &self,
        speaker: &Speaker,
        view: &str,
        size: (u32, u32),
        background: [u8; 3],
    ) -> Result<Box<dyn FrameSource>, String>;
    /// How the renderers antialias, as the manifest records it (part of what makes a file up
    /// to date); "" for a backend without the choice.
    fn antialias(&self) -> &'static str {
        ""
    }
}

/// How to run a list.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    pub out_dir: PathBuf,
    /// Worker threads (at least 1).
    pub jobs: usize,
    /// `(K, N)`, K in 1..=N.
    pub shard: Option<(usize, usize)>,
    /// Draw progress bars (only on a terminal).
    pub progress: bool,
}

/// What a run did.
#[derive(Clone, Debug, Default)]
pub struct Summary {
    pub assigned: usize,
    pub rendered: usize,
    pub skipped: usize,
    pub failed: Vec<RowError>,
    pub frames: u64,
    pub seconds: f64,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} stimuli: {} rendered ({} frames in {:.1} s, {:.1} frames/s), {} already up to date, {} failed",
            self.assigned,
            self.rendered,
            self.frames,
            self.seconds,
            self.frames as f64 / self.seconds.max(1e-9),
            self.skipped,
            self.failed.len()
        )
    }
}

/// `K/N` with 1 <= K <= N.
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("shard `{s}` is not K/N with 1 <= K <= N (e.g. 2/8)");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let k: usize = k.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if k == 0 || n == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

/// Whether row `index` (0-based) belongs to shard `(k, n)`.
pub fn in_shard(index: usize, shard: Option<(usize, usize)>) -> bool {
    match shard {
        None => true,
        Some((k, n)) => index % n == k - 1,
    }
}

/// The encoder settings, as recorded in each entry.
pub fn encoder_settings() -> String {
    format!("libx264 preset={X264_PRESET} crf={X264_CRF} {X264_PARAMS} yuv420p bt709; aac 192k")
}

/// Stimuli a job has made are measured together, one ffmpeg run decoding up to this many: for a
/// short stimulus, starting ffmpeg (its 200-odd shared libraries) costs more than decoding it.
pub const CHECK_BATCH: usize = 8;

/// A batch is also measured once its stimuli hold this many frames: decoding that many costs
/// more than starting ffmpeg, so a larger batch gains little, and stimuli wait for their check
/// (and their place in the journal) no longer than that.
pub const CHECK_FRAMES: u64 = 100;

enum Outcome {
    Rendered(Entry, u64),
    Skipped(Entry),
    Failed(RowError),
}

/// What [`one`] did with a row.
enum Step {
    /// Up to date from an earlier run.
    Skipped(Entry),
    /// Made, still to be measured.
    Made(Made),
}

/// A stimulus made and not yet measured.
struct Made {
    /// Its entry, all but what the measuring fills in.
    entry: Entry,
    path: PathBuf,
    /// Whether the file has an audio stream.
    audio: bool,
    /// The sound that went in, before its shift and noise (none: no sound, or silence).
    reference: Option<Sound>,
    /// The offset asked, milliseconds.
    asked_ms: f64,
}

/// Runs the list into `opts.out_dir`. Errors returned here are about the directory itself; row
/// failures are in the summary (and in the manifest).
pub fn run_batch(
    list: &StimulusList,
    backend: &dyn Backend,
    opts: &BatchOptions,
) -> Result<Summary, ExperimentError> {
    let start = std::time::Instant::now();
    let out = &opts.out_dir;
    std::fs::create_dir_all(out).map_err(|e| ExperimentError::io(out, e))?;
    let ffmpeg = ffmpeg_version()?;
    // What earlier runs finished: the manifest, then the journal of a run that did not end.
    let mut previous: BTreeMap<String, Entry> = Manifest::read(out)?
        .map(|m| m.entries.into_iter().map(|e| (e.id.clone(), e)).collect())
        .unwrap_or_default();
    for e in Journal::read(out)? {
        previous.insert(e.id.clone(), e);
    }
    let journal = Mutex::new(Journal::open(out)?);
    let base = list.path.parent().unwrap_or(Path::new(".")).to_path_buf();

    // Assigned rows; a second row with an id already seen fails (it would overwrite the first).
    let mut seen = HashSet::new();
    let mut work: Vec<Result<&Stimulus, RowError>> = Vec::new();
    let mut assigned_rows = Vec::new();
    for (i, r) in list.rows.iter().enumerate() {
        if !in_shard(i, opts.shard) {
            continue;
        }
        assigned_rows.push(i + 1);
        work.push(match r {
            Ok(s) if !seen.insert(s.id.clone()) => Err(RowError {
                index: s.index,
                line: s.line,
                id: s.id.clone(),
                reason: format!("id `{}` is used by an earlier row", s.id),
            }),
            Ok(s) => Ok(s),
            Err(e) => Err(e.clone()),
        });
    }

    let bar = if opts.progress {
        indicatif::ProgressBar::new(work.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} stimuli {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );

    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, Outcome)>> = Mutex::new(Vec::new());
    let jobs = opts.jobs.max(1).min(work.len().max(1));
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                let mut cache: Option<(RendererKey, Box<dyn FrameSource>)> = None;
                let mut made: Vec<(usize, &Stimulus, Made)> = Vec::new();
                let record = |i: usize, outcome: Outcome| {
                    let outcome = match outcome {
                        Outcome::Rendered(e, n) => match journal.lock() {
                            Ok(mut j) => match j.append(&e) {
                                Ok(()) => Outcome::Rendered(e, n),
                                Err(err) => Outcome::Failed(unrecorded(
                                    &e,
                                    format!("made, but not recorded: {err}"),
                                )),
                            },
                            Err(_) => {
                                Outcome::Failed(unrecorded(&e, "the journal is poisoned".into()))
                            }
                        },
                        other => other,
                    };
                    if let Outcome::Failed(e) = &outcome {
                        bar.suspend(|| eprintln!("error: {e}"));
                    }
                    bar.inc(1);
                    if let Ok(mut r) = results.lock() {
                        r.push((i, outcome));
                    }
                };
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let item = work.get(i);
                    match item {
                        None => {}
                        Some(Err(e)) => record(i, Outcome::Failed(e.clone())),
                        Some(Ok(s)) => {
                            bar.set_message(s.id.clone());
                            match one(s, &base, out, backend, &previous, &ffmpeg, &mut cache) {
                                Ok(Step::Skipped(e)) => record(i, Outcome::Skipped(e)),
                                Ok(Step::Made(m)) => made.push((i, s, m)),
                                Err(reason) => record(i, Outcome::Failed(failure(s, reason))),
                            }
                        }
                    }
                    let frames: u64 = made.iter().map(|(_, _, m)| m.entry.frames).sum();
                    if made.len() >= CHECK_BATCH
                        || frames >= CHECK_FRAMES
                        || (item.is_none() && !made.is_empty())
                    {
                        let batch = std::mem::take(&mut made);
                        let checked = check(batch.iter().map(|(_, _, m)| m));
                        for ((i, s, _), result) in batch.into_iter().zip(checked) {
                            record(
                                i,
                                match result {
                                    Ok((e, n)) => Outcome::Rendered(e, n),
                                    Err(reason) => Outcome::Failed(failure(s, reason)),
                                },
                            );
                        }
                    }
                    if item.is_none() {
                        break;
                    }
                }
            });
        }
    });
    bar.finish_and_clear();

    let mut results = results.into_inner().unwrap_or_default();
    results.sort_by_key(|(i, _)| *i);
    let mut summary = Summary {
        assigned: work.len(),
        ..Summary::default()
    };
    let mut entries = Vec::new();
    let mut failed = Vec::new();
    for (_, o) in results {
        match o {
            Outcome::Rendered(e, frames) => {
                summary.rendered += 1;
                summary.frames += frames;
                entries.push(e);
            }
            Outcome::Skipped(e) => {
                summary.skipped += 1;
                entries.push(e);
            }
            Outcome::Failed(e) => {
                failed.push(Failure {
                    row: e.row(),
                    line: e.line,
                    id: e.id.clone(),
                    reason: e.reason.clone(),
                });
                summary.failed.push(e);
            }
        }
    }
    let manifest = Manifest {
        tool_version: TOOL_VERSION.into(),
        ffmpeg_version: ffmpeg.clone(),
        stimuli: list
            .path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        stimuli_sha256: list.sha256.clone(),
        total_rows: list.rows.len(),
        shard: opts
            .shard
            .map(|(k, n)| format!("{k}/{n}"))
            .unwrap_or_default(),
        rows: assigned_rows,
        entries,
        failed,
    };
    manifest.write(out)?;
    drop(journal);
    Journal::remove(out)?;
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}

/// Row `s` failed for `reason`.
fn failure(s: &Stimulus, reason: String) -> RowError {
    RowError {
        index: s.index,
        line: s.line,
        id: s.id.clone(),
        reason,
    }
}

/// The stimulus of entry `e` was made but could not be recorded.
fn unrecorded(e: &Entry, reason: String) -> RowError {
    RowError {
        index: e.row.saturating_sub(1),
        line: e.line,
        id: e.id.clone(),
        reason,
    }
}

/// Measures stimuli made: one decoding of them all (each alone if that fails, so that the error
/// is the right one's), then each one's A/V offset against the one asked. A stimulus whose
/// offset is off is removed.
fn check<'a>(made: impl Iterator<Item = &'a Made>) -> Vec<Result<(Entry, u64), String>> {
    let made: Vec<&Made> = made.collect();
    let files: Vec<(&Path, bool)> = made.iter().map(|m| (m.path.as_path(), m.audio)).collect();
    let decoded: Vec<Result<Decoded, ExperimentError>> = match decode_files(&files) {
        Ok(all) => all.into_iter().map(Ok).collect(),
        Err(_) if files.len() > 1 => files.iter().map(|&(p, a)| decode_once(p, a)).collect(),
        Err(e) => vec![Err(e)],
    };
    made.into_iter()
        .zip(decoded)
        .map(|(m, d)| finish(m, d.map_err(|e| e.to_string())?))
        .collect()
}

/// A stimulus's entry completed from its decoded file.
fn finish(m: &Made, decoded: Decoded) -> Result<(Entry, u64), String> {
    let sync =
        measure_decoded(&m.path, &decoded, m.reference.as_ref()).map_err(|e| e.to_string())?;
    if let Some(got) = sync.av_offset_ms {
        if (got - m.asked_ms).abs() > SYNC_TOLERANCE_MS {
            let _ = std::fs::remove_file(&m.path);
            return Err(format!(
                "the A/V offset measured in the encoded file is {got:.3} ms, {} ms was asked \
                 (more than {SYNC_TOLERANCE_MS} ms apart); the file is removed",
                fmt_num(m.asked_ms)
            ));
        }
    }
    let mut entry = m.entry.clone();
    entry.first_frame_pts_s = sync.video_first_pts;
    entry.audio_first_pts_s = sync.audio_first_pts;
    entry.measured_av_offset_ms = sync.av_offset_ms.map(|v| (v * 1000.0).round() / 1000.0);
    entry.decoded_frames_sha256 = decoded.video_sha256;
    entry.decoded_audio_sha256 = decoded.audio.map(|a| a.sha256).unwrap_or_default();
    entry.file_sha256 = sha256_file(&m.path).map_err(|e| e.to_string())?;
    let frames = entry.frames;
    Ok((entry, frames))
}

#[derive(Clone, PartialEq)]
struct RendererKey {
    speaker: Speaker,
    view: String,
    size: (u32, u32),
    background: [u8; 3],
}

/// One stimulus: resolve, then skip or render (its measuring is left to [`check`]).
fn one(
    s: &Stimulus,
    base: &Path,
    out: &Path,
    backend: &dyn Backend,
    previous: &BTreeMap<String, Entry>,
    ffmpeg: &str,
    cache: &mut Option<(RendererKey, Box<dyn FrameSource>)>,
) -> Result<Step, String> {
    let speaker = backend.speaker(s.speaker.as_deref())?;
    backend.check_view(&s.view)?;
    let loaded = backend.load(&s.script, &speaker)?;
    let (audio_source, audio_path) = match (&s.audio, &loaded.audio, s.modality) {
        (_, _, Modality::VideoOnly) => ("none", None),
        (Some(a), _, _) => ("list", Some(a.clone())),
        (None, Some(a), _) => ("script", Some(a.clone())),
        (None, None, _) => ("none", None),
    };
    let rel = |p: &Path| -> String {
        p.strip_prefix(base)
            .unwrap_or(p)
            .to_string_lossy()
            .into_owned()
    };
    let hash = |p: &Path| sha256_file(p).map_err(|e| e.to_string());
    let cond = s.condition_cells();
    let cell = |name: &str| {
        cond.iter()
            .find(|(k, _)| *k == name)
            .map(|(_, v)| v.clone())
            .unwrap_or_default()
    };
    let output = format!("{}.mp4", s.id);
    let mut entry = Entry {
        row: s.row(),
        line: s.line,
        id: s.id.clone(),
        output: output.clone(),
        script: rel(&s.script),
        script_sha256: hash(&s.script)?,
        audio_source: audio_source.into(),
        audio: audio_path.as_deref().map(rel).unwrap_or_default(),
        audio_sha256: match &audio_path {
            Some(p) => hash(p)?,
            None => String::new(),
        },
        speaker: speaker.dir.to_string_lossy().into_owned(),
        speaker_sha256: dir_sha256(&speaker.dir).map_err(|e| e.to_string())?,
        view: cell("view"),
        size: cell("size"),
        fps: cell("fps"),
        av_offset_ms: cell("av_offset_ms"),
        modality: cell("modality"),
        articulation_gain: cell("articulation_gain"),
        mask: cell("mask"),
        blur: cell("blur"),
        audio_snr_db: cell("audio_snr_db"),
        noise: cell("noise"),
        noise_seed: cell("noise_seed"),
        background: cell("background"),
        blink: cell("blink"),
        gaze: cell("gaze"),
        head_motion: cell("head_motion"),
        seed: cell("seed"),
        frames: 0,
        duration_s: 0.0,
        audio_rate: 0,
        audio_channels: 0,
        encoder: encoder_settings(),
        antialias: backend.antialias().into(),
        tool_version: TOOL_VERSION.into(),
        file_sha256: String::new(),
        frames_sha256: String::new(),
        decoded_frames_sha256: String::new(),
        decoded_audio_sha256: String::new(),
        ffmpeg_version: ffmpeg.into(),
        first_frame_pts_s: 0.0,
        audio_first_pts_s: None,
        measured_av_offset_ms: None,
    };
    let out_path = out.join(&output);
    if let Some(old) = previous.get(&s.id) {
        if old.key() == entry.key()
            && out_path.is_file()
            && sha256_file(&out_path).ok().as_deref() == Some(old.file_sha256.as_str())
        {
            let mut kept = old.clone();
            kept.row = s.row();
            kept.line = s.line;
            return Ok(Step::Skipped(kept));
        }
    }

    let sound = match &audio_path {
        Some(p) => Some(Sound::read_wav(p).map_err(|e| e.to_string())?),
        None => None,
    };
    let key = RendererKey {
        speaker: speaker.clone(),
        view: s.view.clone(),
        size: s.size,
        background: s.background,
    };
    if cache.as_ref().map(|(k, _)| k != &key).unwrap_or(true) {
        *cache = None; // free the old renderer before making the next
        let r = backend.renderer(&speaker, &s.view, s.size, s.background)?;
        *cache = Some((key, r));
    }
    let Some((_, source)) = cache.as_mut() else {
        return Err("no renderer".into());
    };
    let conditions = Conditions {
        modality: s.modality,
        articulation_gain: s.articulation_gain,
        mask: s.mask,
        blur: s.blur,
        av_offset_ms: s.av_offset_ms,
        noise: s.audio_snr_db.map(|db| (db, s.noise, s.noise_seed)),
        background: s.background,
        channels: s.channels,
    };
    let reference = sound.clone();
    let r = match render_stimulus(
        source.as_mut(),
        loaded.track.as_ref(),
        sound,
        s.fps,
        &conditions,
        &Output::Mp4(out_path.clone()),
        &mut |_| {},
    ) {
        Ok(r) => r,
        Err(e) => {
            if matches!(e, ExperimentError::Render(_)) {
                // A renderer that failed (a lost device) is not trusted with the next stimulus.
                *cache = None;
            }
            return Err(e.to_string());
        }
    };
    if r.silent {
        log::warn!(
            "row {} ({}): no sound in the script or the list; the audio stream is silence",
            s.row(),
            s.id
        );
    }
    entry.frames = r.frames;
    entry.duration_s = r.duration;
    if let Some((rate, ch)) = r.audio {
        entry.audio_rate = rate;
        entry.audio_channels = ch;
    }
    entry.frames_sha256 = r.frames_sha256;
    Ok(Step::Made(Made {
        entry,
        path: out_path,
        audio: r.audio.is_some(),
        // The shifted track is silence without a sound: there is nothing to find in it.
        reference: reference.filter(|_| !r.silent),
        asked_ms: s.av_offset_ms,
    }))
}
