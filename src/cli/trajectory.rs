//! `talkinghead trajectory`: a phoneme script to the six parameters over time (CSV, and a plot).

use std::path::PathBuf;

use anyhow::{Context, Result};
use talkinghead::model::clone;
use talkinghead::phonetics::{
    load_script, plot, write_csv_file, Alphabet, LoadOptions, ParamSource, SpeakerModel,
};
use talkinghead::render::parse_size;

/// Turn a timed phoneme script into articulatory parameters: one CSV row per frame, from time 0 to
/// the end of the script (header time,jaw_open,jaw_advance,lip_protrusion,lip_opening,lip_raise,larynx).
///
/// The script may be native RON (.ron), a Praat TextGrid (.TextGrid, long or short form, UTF-8
/// or UTF-16), an MBROLA .pho or an HTK/HTS .lab (times in 100 ns), in SAMPA or IPA, French or
/// English. Targets come from the speaker's speaker.ron; coarticulation blends them
/// (Cohen–Massaro dominance, with bilabial closure and labiodental contact enforced and rounding
/// anticipated across consonants).
///
/// Example: talkinghead trajectory assets/demo/aba.TextGrid --fps 100 -o aba.csv --plot aba.png
#[derive(clap::Args)]
#[command(about = "Turn a timed phoneme script into the six parameters, one CSV row per frame")]
pub struct Args {
    /// The phoneme script (.ron, .TextGrid, .pho or .lab).
    pub script: PathBuf,
    /// Speaker clone directory (or bundled speaker name) whose speaker.ron gives the targets and
    /// coarticulation overrides (default: the bundled default speaker, else the built-in table).
    #[arg(long)]
    pub speaker: Option<String>,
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
    #[arg(long, default_value = "1600x900", value_parser = parse_plot_size)]
    pub plot_size: (u32, u32),
}

/// A plot size: a size as every other option takes it, at least 200x150 so that the labels fit.
fn parse_plot_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = parse_size(s)?;
    if w < 200 || h < 150 {
        return Err(format!("`{s}`: the plot must be at least 200x150 pixels"));
    }
    Ok((w, h))
}

/// The speaker's `speaker.ron`: the one named (a directory or a bundled speaker's name), else
/// the default speaker's when it is there; `None` means the built-in default table.
fn speaker_dir(arg: Option<&str>) -> Result<Option<std::path::PathBuf>> {
    match arg {
        Some(a) => Ok(Some(clone::resolve_speaker(Some(a))?)),
        None => {
            let d = clone::default_speaker_dir();
            Ok(d.join("speaker.ron").is_file().then_some(d))
        }
    }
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
    let speaker = match speaker_dir(args.speaker.as_deref())? {
        Some(dir) => {
            SpeakerModel::load(&dir).with_context(|| format!("speaker {}", dir.display()))?
        }
        None => SpeakerModel::default_table(),
    };
    let traj = speaker
        .trajectory(&script, args.lenient)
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
