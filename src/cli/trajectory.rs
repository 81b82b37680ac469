//! `talkinghead trajectory`: a phoneme script to the six parameters over time (CSV, and a plot).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use talkinghead::model::speaker::SpeakerFile;
use talkinghead::phonetics::{
    load_script, plot, write_csv_file, Alphabet, BuildOptions, CoarticulationModel, LoadOptions,
    ParamSource, TargetTable, Trajectory,
};

/// Turn a timed phoneme script into articulatory parameters: one CSV row per frame, from time 0 to
/// the end of the script (header time,jaw_open,jaw_advance,lip_protrusion,lip_opening,lip_raise,larynx).
///
/// The script may be native RON (.ron), a Praat TextGrid (.TextGrid, long or short form, UTF-8
/// or UTF-16), an MBROLA .pho or an HTK/HTS .lab (times in 100 ns), in SAMPA or IPA, French or
/// English. Targets come from the speaker's speaker.ron; coarticulation blends them
/// (Cohen–Massaro dominance, with bilabial closure and labiodental contact enforced and rounding
/// anticipated across consonants).
///
/// Example: talkinghead trajectory bonjour.TextGrid --fps 100 -o bonjour.csv --plot bonjour.png
#[derive(clap::Args)]
pub struct Args {
    /// The phoneme script (.ron, .TextGrid, .pho or .lab).
    pub script: PathBuf,
    /// Speaker clone directory whose speaker.ron gives the targets (default: the committed
    /// default speaker, else the built-in default table).
    #[arg(long)]
    pub speaker: Option<PathBuf>,
    /// Frames per second of the CSV.
    #[arg(long, default_value_t = 100.0)]
    pub fps: f64,
    /// Output CSV.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Also draw the six curves with the phone labels to this PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// TextGrid tier to read (default: the tier named like phones/phonemes/segments, else the
    /// only interval tier).
    #[arg(long)]
    pub tier: Option<String>,
    /// Alphabet of the labels: sampa or ipa (default: detected from the labels).
    #[arg(long)]
    pub alphabet: Option<Alphabet>,
    /// Language of the labels: fr or en (default: detected, else fr).
    #[arg(long)]
    pub language: Option<String>,
    /// Map phonemes the speaker has no target for to one of the same phonetic class (warning
    /// once per symbol) instead of stopping with an error.
    #[arg(long)]
    pub lenient: bool,
    /// Size of the plot in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1600x900", value_parser = parse_size)]
    pub plot_size: (u32, u32),
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT (e.g. 1600x900)"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("bad width in `{s}`"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("bad height in `{s}`"))?;
    if !(200..=16384).contains(&w) || !(150..=16384).contains(&h) {
        return Err(format!(
            "`{s}`: the plot must be 200x150 to 16384x16384 pixels"
        ));
    }
    Ok((w, h))
}

/// The committed default speaker, once it exists.
fn default_speaker_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/speakers/default");
    dir.join("speaker.ron").is_file().then_some(dir)
}

/// A speaker's targets and coarticulation model (the built-in defaults without a speaker).
pub fn speaker_model(dir: Option<&Path>) -> Result<(TargetTable, CoarticulationModel)> {
    let dir = dir.map(Path::to_path_buf).or_else(default_speaker_dir);
    let Some(dir) = dir else {
        return Ok((
            TargetTable::default_speaker(),
            CoarticulationModel::default(),
        ));
    };
    let path = dir.join("speaker.ron");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let speaker: SpeakerFile = ron::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}:{}: {} (expected the speaker.ron of DESIGN.md)",
            path.display(),
            e.span.start.line,
            e.code
        )
    })?;
    let table = TargetTable::from_speaker(&speaker);
    table
        .check()
        .with_context(|| format!("in {}", path.display()))?;
    let model = CoarticulationModel::with_overrides(speaker.coarticulation.as_ref())
        .with_context(|| format!("in {}", path.display()))?;
    Ok((table, model))
}

pub fn run(args: Args) -> Result<()> {
    if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= 10_000.0) {
        anyhow::bail!("--fps {} is not a frame rate between 0 and 10000", args.fps);
    }
    let opts = LoadOptions {
        tier: args.tier.clone(),
        alphabet: args.alphabet,
        language: args.language.clone(),
    };
    let script = load_script(&args.script, &opts)?;
    let (table, model) = speaker_model(args.speaker.as_deref())?;
    let traj = Trajectory::new(
        &script,
        &table,
        &model,
        &BuildOptions {
            lenient: args.lenient,
        },
    )
    .with_context(|| format!("in {}", args.script.display()))?;
    for w in traj.warnings() {
        eprintln!("warning: {}: {w}", args.script.display());
    }
    let rows = traj.sample(args.fps);
    write_csv_file(&rows, &args.output)?;
    if let Some(png) = &args.plot {
        let title = format!(
            "{} ({}, {:?})",
            args.script
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            script.language,
            script.alphabet
        );
        plot::plot_trajectory(&rows, traj.labels(), &title, png, args.plot_size)?;
    }
    eprintln!(
        "{}: {} phones, {:.3} s, {} rows at {} fps -> {}",
        args.script.display(),
        script.phones.len(),
        traj.duration(),
        rows.len(),
        args.fps,
        args.output.display()
    );
    Ok(())
}
