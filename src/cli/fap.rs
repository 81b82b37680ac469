//! `talkinghead fap export | import`: MPEG-4 FAP streams out of and into the six parameters.

use std::path::PathBuf;

use anyhow::{Context, Result};
use talkinghead::model::clone;
use talkinghead::mpeg4::{fap_def, FapFile, FapMap};
use talkinghead::phonetics::{self, write_csv_file, LoadOptions};

/// MPEG-4 facial animation parameters (FAP) in and out, in the reference text format (.fap:
/// header `2.1 NAME FPS NFRAMES`, then per frame a 68-bit mask line and a line with the frame
/// number and one value per set bit).
///
/// The FAPs are those the jaw, the lips and the chin move (3 open_jaw, 4/5 mid lips, 6/7 stretch
/// corners, 8–11 lips, 12/13 raise corners, 14 thrust_jaw, 15 shift_jaw, 16/17 push lips and
/// their outer-lip versions 51–60), wherever the clone has the feature point (FDP) they move;
/// values are in FAPU/1024 of the speaker's mouth–nose separation (MNS) or mouth width (MW).
///
/// Examples:
///   talkinghead fap export assets/demo/aba.TextGrid -o aba.fap --fps 25
///   talkinghead fap import aba.fap -o aba.csv --speaker other
///   talkinghead fap retarget assets/demo/aba.TextGrid --from m1 --to default -o aba-on-f1.csv
#[derive(clap::Args)]
#[command(about = "MPEG-4 facial animation parameters (.fap) out of the six parameters, and in")]
pub struct Args {
    #[command(subcommand)]
    pub action: Action,
}

#[derive(clap::Subcommand)]
pub enum Action {
    Export(ExportArgs),
    Import(ImportArgs),
    Retarget(RetargetArgs),
}

/// Show one speaker's animation on another through MPEG-4: the script's (or trajectory's) FAP
/// stream on speaker --from, imported onto speaker --to. FAPU normalisation carries each
/// movement over in proportion to the faces (a jaw that opens by 0.2 MNS on one opens by 0.2 MNS
/// on the other), whatever the two speakers' parameter units. The larynx, which has no FAP, is
/// copied as it is (in units of each speaker's own σ).
///
/// Example: talkinghead fap retarget assets/demo/aba.TextGrid --from m1 --to default -o aba-on-f1.csv
#[derive(clap::Args)]
pub struct RetargetArgs {
    /// A phoneme script (timed for --from) or a trajectory CSV of --from.
    pub script: PathBuf,
    /// The speaker whose movements these are.
    #[arg(long)]
    pub from: String,
    /// The speaker to show them on (default: the default speaker).
    #[arg(long)]
    pub to: Option<String>,
    /// Output trajectory CSV for --to (what `render --speaker TO` and `play` take).
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Frames per second of the intermediate FAP stream and of the output.
    #[arg(long, default_value_t = 50.0)]
    pub fps: f64,
    /// Map phonemes --from has no target for to one of the same class (with a warning).
    #[arg(long)]
    pub lenient: bool,
}

/// Write the FAP stream of a phoneme script or a trajectory CSV, computed from the clone's
/// feature-point displacements (one frame per 1/fps, every FAP the clone has in each frame).
#[derive(clap::Args)]
pub struct ExportArgs {
    /// A phoneme script (.ron, .TextGrid, .pho, .lab) or a trajectory CSV (.csv).
    pub script: PathBuf,
    /// Output FAP file.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Speaker clone directory or bundled speaker name (default: the default speaker).
    #[arg(long)]
    pub speaker: Option<String>,
    /// Frames per second of the stream.
    #[arg(long, default_value_t = 25.0)]
    pub fps: f64,
    /// Map phonemes the speaker has no target for to one of the same class (with a warning).
    #[arg(long)]
    pub lenient: bool,
}

/// Read a FAP stream and estimate the six parameters per frame by least squares on the jaw and
/// lip FAPs present (FAP ≈ F·a, F from the clone's feature-point displacements); other FAPs
/// (eyes, brows, head, visemes…) are ignored. The larynx has no FAP: it stays at rest (0).
/// Writes the trajectory CSV that `render` and `play` take.
#[derive(clap::Args)]
pub struct ImportArgs {
    /// Input FAP file.
    pub input: PathBuf,
    /// Output trajectory CSV.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Speaker clone directory or bundled speaker name (default: the default speaker).
    #[arg(long)]
    pub speaker: Option<String>,
}

pub fn run(args: Args) -> Result<()> {
    match args.action {
        Action::Export(a) => export(a),
        Action::Import(a) => import(a),
        Action::Retarget(a) => retarget(a),
    }
}

/// A script (timed with the speaker in `dir`'s targets) or a trajectory CSV, sampled at `fps`.
fn sampled(
    script: &std::path::Path,
    dir: &std::path::Path,
    lenient: bool,
    fps: f64,
) -> Result<Vec<(f64, talkinghead::Params)>> {
    let speaker = phonetics::SpeakerModel::load(dir)?;
    let source = phonetics::open(script, &LoadOptions::default(), Some(&speaker), lenient)
        .with_context(|| format!("cannot read {}", script.display()))?;
    for w in &source.warnings {
        eprintln!("warning: {}: {w}", script.display());
    }
    Ok(source.params.sample(fps))
}

fn retarget(args: RetargetArgs) -> Result<()> {
    if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= 1000.0) {
        anyhow::bail!("--fps {} is not a frame rate between 0 and 1000", args.fps);
    }
    let from = clone::resolve_speaker(Some(&args.from))?;
    let to = clone::resolve_speaker(args.to.as_deref())?;
    let (map_from, map_to) = (FapMap::load(&from)?, FapMap::load(&to)?);
    let sampled = sampled(&args.script, &from, args.lenient, args.fps)?;
    let rows: Vec<_> = sampled.iter().map(|(_, a)| *a).collect();
    let fap = map_from.export(&rows, args.fps, "retarget");
    let mut imported = map_to.import(&fap);
    for (row, (_, a)) in imported.rows.iter_mut().zip(&sampled) {
        row.1[5] = a[5];
    }
    write_csv_file(&imported.rows, &args.output)?;
    eprintln!(
        "{} on {} → {} ({} frames at {} fps, through FAPs {:?}; residual RMS {:.2} FAP units; larynx copied)",
        from.display(),
        to.display(),
        args.output.display(),
        imported.rows.len(),
        args.fps,
        imported.used,
        imported.residual_rms
    );
    Ok(())
}

fn export(args: ExportArgs) -> Result<()> {
    if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= 1000.0) {
        anyhow::bail!("--fps {} is not a frame rate between 0 and 1000", args.fps);
    }
    let dir = clone::resolve_speaker(args.speaker.as_deref())?;
    let map = FapMap::load(&dir)?;
    let rows: Vec<_> = sampled(&args.script, &dir, args.lenient, args.fps)?
        .into_iter()
        .map(|(_, a)| a)
        .collect();
    let name = args.script.file_stem().map_or_else(
        || "talkinghead".into(),
        |s| s.to_string_lossy().into_owned(),
    );
    let fap = map.export(&rows, args.fps, &name);
    fap.write(&args.output)?;
    if map.fapu_measured {
        eprintln!(
            "note: {} has no fapu; measured on its neutral mesh: MNS0 {:.2} mm, MW0 {:.2} mm",
            dir.display(),
            map.fapu.mns0,
            map.fapu.mw0
        );
    }
    // FAPs the larynx moves by more than 2 FAP units per unit: an import cannot tell them from
    // the lips and the jaw, since no FAP carries the larynx.
    let larynx: Vec<String> = map
        .rows
        .iter()
        .filter(|r| r.gains[5].abs() > 2.0)
        .map(|r| format!("{} ({:+.0}/unit)", r.def.number, r.gains[5]))
        .collect();
    if !larynx.is_empty() {
        eprintln!(
            "note: this speaker's larynx moves FAPs {}; `fap import` leaves the larynx at rest and \
             puts that motion on the other parameters",
            larynx.join(", ")
        );
    }
    let names: Vec<String> = map
        .rows
        .iter()
        .map(|r| format!("{} {}", r.def.number, r.def.name))
        .collect();
    eprintln!(
        "{}: {} frames at {} fps, FAPs {} -> {}",
        args.script.display(),
        rows.len(),
        args.fps,
        names.join(", "),
        args.output.display()
    );
    Ok(())
}

fn import(args: ImportArgs) -> Result<()> {
    let fap = FapFile::read(&args.input)?;
    let dir = clone::resolve_speaker(args.speaker.as_deref())?;
    let map = FapMap::load(&dir)?;
    let imported = map.import(&fap);
    if imported.rows.is_empty() {
        anyhow::bail!("{} holds no frame", args.input.display());
    }
    write_csv_file(&imported.rows, &args.output)?;
    eprintln!("note: the larynx has no MPEG-4 FAP; it stays at rest (0)");
    if !imported.ignored.is_empty() {
        let list: Vec<String> = imported
            .ignored
            .iter()
            .map(|&n| match (n, fap_def(n)) {
                (1, _) => "1 viseme".to_string(),
                (2, _) => "2 expression".to_string(),
                (_, Some(d)) => format!("{n} {} (the clone lacks FDP {})", d.name, d.fdp),
                _ => n.to_string(),
            })
            .collect();
        eprintln!("note: FAPs ignored: {}", list.join(", "));
    }
    if imported.used.is_empty() {
        eprintln!(
            "warning: {} has none of the jaw and lip FAPs this speaker has; every frame is at rest",
            args.input.display()
        );
    }
    eprintln!(
        "{}: {} frames at {} fps, fitted on FAPs {:?} (residual RMS {:.2} FAP units) -> {}",
        args.input.display(),
        imported.rows.len(),
        fap.fps,
        imported.used,
        imported.residual_rms,
        args.output.display()
    );
    Ok(())
}
