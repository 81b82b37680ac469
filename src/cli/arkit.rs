//! `talkinghead arkit`: ARKit's 52 blendshape weights out of a script or trajectory, and
//! `talkinghead arkit import`: a Live Link Face CSV into the six parameters.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use talkinghead::interop::arkit::{
    self, read_live_link_csv, to_json, write_live_link_csv, ArkitFrames, ReadOptions, RigSource,
    Solver,
};
use talkinghead::model::{assets_dir, SpeakerClone};
use talkinghead::params::{Params, NAMES};
use talkinghead::phonetics::write_csv_file;

use super::playback;

/// ARKit's 52 blendshape weights out of the six parameters, and Live Link Face captures in.
///
/// `arkit SCRIPT|TRAJ.csv -o OUT.csv` writes, per frame, the 52 weights in [0, 1] that best
/// reproduce the speaker's face on the mouth and the jaw (bounded least squares on the skin
/// within 45 mm of the lips' feature points, the lower teeth and the tongue; the mouth, jaw,
/// cheek-puff, nose-sneer and tongue blendshapes, the eye and brow ones left at 0), using the ARKit
/// targets `fit` and `rig` carry over from the generic head's Face Units (arkit.glb in the
/// speaker directory). The CSV is Live Link Face's export (Timecode, BlendShapeCount, the 52
/// weights, the 9 head and eye angles at 0), which Unreal, Unity, Blender and Maya importers
/// read; --json writes the weights for web players. It prints how far the ARKit face is from the
/// six-parameter face on the lower face (mean and max, mm).
///
/// `arkit import IN.csv -o OUT.csv` reads a Live Link Face CSV (an iPhone capture, or any CSV
/// with a Timecode column and the blendshape columns) and fits the six parameters of the speaker
/// to each frame by least squares on the same region: a trajectory CSV for render and play. The
/// larynx, which no blendshape moves, stays at rest (0).
///
/// Examples:
///   talkinghead arkit assets/demo/aba.ron -o aba-arkit.csv
///   talkinghead arkit assets/demo/aba.TextGrid --speaker m1 --json -o aba-arkit.json
///   talkinghead arkit import take.csv -o take-traj.csv && talkinghead render take-traj.csv -o take.mp4
#[derive(clap::Args)]
#[command(
    verbatim_doc_comment,
    about = "ARKit's 52 blendshape weights out of the six parameters, and Live Link Face in",
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
pub struct Args {
    #[command(subcommand)]
    pub action: Option<Action>,
    #[command(flatten)]
    pub export: ExportArgs,
}

#[derive(clap::Subcommand)]
pub enum Action {
    Import(ImportArgs),
}

#[derive(clap::Args)]
pub struct ExportArgs {
    /// A phoneme script (.ron, .TextGrid, .pho, .lab) or a trajectory CSV (.csv).
    #[arg(required = true)]
    pub script: Option<PathBuf>,
    /// Output: Live Link Face CSV, or JSON with --json (or a .json name).
    #[arg(short = 'o', long = "output", required = true)]
    pub output: Option<PathBuf>,
    /// Speaker clone directory or bundled speaker name (default: the default speaker).
    #[arg(long)]
    pub speaker: Option<String>,
    /// Frames per second (Live Link Face records at 60).
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// Write JSON (names, fps, one array of 52 weights per frame, the reconstruction error).
    #[arg(long)]
    pub json: bool,
    /// Map phonemes the speaker has no target for to one of the same class (with a warning).
    #[arg(long)]
    pub lenient: bool,
    /// How much the fit also asks that `arkit import` give the parameters back, against the
    /// distance between the faces alone (0: only the distance).
    #[arg(long, default_value_t = arkit::CONSISTENCY)]
    pub round_trip_weight: f64,
}

/// Fit the six parameters to each frame of a Live Link Face CSV: least squares on the mouth and
/// jaw of the speaker (skin within 45 mm of the lips' feature points, lower teeth, tongue), with
/// the speaker's ARKit targets. Eye, brow and head columns do not move that region and are
/// ignored. Writes the trajectory CSV that `render` and `play` take, one row per input frame.
///
/// Example: talkinghead arkit import take.csv --fps 60 -o take-traj.csv --speaker default
#[derive(clap::Args)]
pub struct ImportArgs {
    /// The Live Link Face CSV (Timecode, BlendShapeCount, the 52 blendshapes, the angles).
    pub input: PathBuf,
    /// Output trajectory CSV.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Speaker clone directory or bundled speaker name (default: the default speaker).
    #[arg(long)]
    pub speaker: Option<String>,
    /// The frame rate the timecodes' frame numbers (HH:MM:SS:FF) count in.
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// Read blendshape columns the file lacks as 0 instead of stopping.
    #[arg(long)]
    pub missing_as_zero: bool,
}

pub fn run(args: Args) -> Result<()> {
    match args.action {
        Some(Action::Import(a)) => import(a),
        None => export(args.export),
    }
}

fn check_fps(fps: f64) -> Result<()> {
    if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
        anyhow::bail!("--fps {fps} is not a frame rate between 0 and 1000");
    }
    Ok(())
}

/// The clone's ARKit solver, saying where its targets came from.
pub fn solver(clone: &SpeakerClone) -> Result<(arkit::ArkitRig, Solver)> {
    let rig = arkit::load(clone, &assets_dir().join("generic"))
        .with_context(|| format!("the ARKit targets of {}", clone.dir.display()))?;
    if rig.source == RigSource::Transferred {
        eprintln!(
            "note: {} has no {}; its ARKit targets were transferred from the generic head now (fit and rig write the file)",
            clone.dir.display(),
            arkit::FILE
        );
    }
    let solver = Solver::new(clone, &rig)?;
    Ok((rig, solver))
}

fn export(args: ExportArgs) -> Result<()> {
    let (Some(script), Some(output)) = (args.script, args.output) else {
        anyhow::bail!("give a script or trajectory CSV and -o OUT.csv (see --help)");
    };
    check_fps(args.fps)?;
    let clone = playback::load_speaker(args.speaker.as_deref())?;
    let input = playback::load(&script, &clone, args.lenient)?;
    let rows = input.track.sample(args.fps);
    if rows.is_empty() {
        anyhow::bail!("{} has no frame at {} fps", script.display(), args.fps);
    }
    if !(args.round_trip_weight.is_finite() && args.round_trip_weight >= 0.0) {
        anyhow::bail!(
            "--round-trip-weight {} is not a number ≥ 0",
            args.round_trip_weight
        );
    }
    let (_, solver) = solver(&clone)?;
    let solver = solver.with_consistency(args.round_trip_weight);
    let params: Vec<Params> = rows.iter().map(|(_, a)| *a).collect();
    let t0 = std::time::Instant::now();
    let (weights, rec) = solver.solve_all(&params);
    let secs = t0.elapsed().as_secs_f64();
    let frames = ArkitFrames {
        times: rows.iter().map(|(t, _)| *t).collect(),
        weights,
    };
    let json = args.json
        || output
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    let werr = |e: std::io::Error| anyhow::anyhow!("cannot write {}: {e}", output.display());
    if json {
        let doc = to_json(&frames, args.fps, &clone.file.name, Some(&rec));
        let text = serde_json::to_string(&doc)?;
        std::fs::write(&output, text).map_err(werr)?;
    } else {
        let f = std::fs::File::create(&output).map_err(werr)?;
        write_live_link_csv(&frames, args.fps, std::io::BufWriter::new(f)).map_err(werr)?;
    }
    eprintln!(
        "{}: {} frames at {} fps on {} -> {} ({:.1} ms per frame)",
        script.display(),
        rows.len(),
        args.fps,
        clone.file.name,
        output.display(),
        1e3 * secs / rows.len() as f64
    );
    eprintln!(
        "reconstruction on the lower face ({}): mean {:.3} mm, max {:.3} mm, RMS {:.3} mm (the six-parameter face moves mean {:.2} mm, max {:.2} mm from neutral there)",
        solver.region,
        rec.mean_mm,
        rec.max_mm,
        rec.rms_mm,
        rec.displacement_mean_mm,
        rec.displacement_max_mm
    );
    Ok(())
}

fn import(args: ImportArgs) -> Result<()> {
    check_fps(args.fps)?;
    let frames = read_live_link_csv(
        &args.input,
        &ReadOptions {
            fps: args.fps,
            missing_as_zero: args.missing_as_zero,
        },
    )?;
    let clone = playback::load_speaker(args.speaker.as_deref())?;
    let (_, solver) = solver(&clone)?;
    let rows: Vec<(f64, Params)> = frames
        .times
        .iter()
        .zip(&frames.weights)
        .map(|(t, w)| (*t, solver.params(w)))
        .collect();
    write_csv_file(&rows, &args.output)?;
    eprintln!("note: no ARKit blendshape moves the throat; the larynx stays at rest (0)");
    report_ranges(&clone, &rows, &args.input);
    eprintln!(
        "{}: {} frames ({:.3} s) onto {} -> {}",
        args.input.display(),
        rows.len(),
        frames.times.last().copied().unwrap_or(0.0),
        clone.file.name,
        args.output.display()
    );
    Ok(())
}

/// Warns about parameters the import takes outside the range the speaker's session covered.
fn report_ranges(clone: &SpeakerClone, rows: &[(f64, Params)], input: &Path) {
    for (k, name) in NAMES.iter().enumerate() {
        let (lo, hi) = clone.file.ranges[*name];
        let (min, max) = rows
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, p)| {
                (a.min(p[k]), b.max(p[k]))
            });
        if min < lo - 0.5 * (hi - lo) || max > hi + 0.5 * (hi - lo) {
            eprintln!(
                "warning: {}: {name} goes from {min:.2} to {max:.2}, far outside the {lo:.2}..{hi:.2} of {}'s session",
                input.display(),
                clone.file.name
            );
        }
    }
}
