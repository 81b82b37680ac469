//! `talkinghead speakers`: how much of each parameter's action is shared across speakers.

use std::path::PathBuf;

use anyhow::{Context, Result};
use talkinghead::fit::speakers::{
    analyse, check_same_mesh, plot_shares, summary_lines, SpeakerModel, LOWER_FACE_RADIUS_MM,
};
use talkinghead::model::{resolve_speaker, SpeakerClone};

/// Compare speaker clones' articulation: speaker-independent versus speaker-specific actions.
///
/// For each parameter, splits the speakers' skin actions A_sk (on the common generic mesh) into
/// the common action (their mean), what one shared pattern with a speaker-specific gain adds
/// (rank 1, PARAFAC per parameter) and the speaker-specific rest; on the whole skin and on the
/// lower face (vertices within --radius mm of the mouth feature points 8.1–8.4). Also the neutral
/// shapes' deviations from their mean and a three-way HOSVD. Writes a JSON report and, with
/// --figure, a PNG of the shares.
///
/// Example: talkinghead speakers default f2 m1 m2 -o speakers.json --figure speakers.png
#[derive(clap::Args)]
#[command(about = "Compare clones' articulation: what speakers share, and what is their own")]
pub struct Args {
    /// Speakers, by bundled name (assets/speakers/NAME) or clone directory; at least 2.
    #[arg(required = true, num_args = 1..)]
    pub speakers: Vec<String>,
    /// The JSON report to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also draw the shares per parameter to this PNG.
    #[arg(long)]
    pub figure: Option<PathBuf>,
    /// Radius of the lower-face region around the mouth feature points, mm.
    #[arg(long, default_value_t = LOWER_FACE_RADIUS_MM)]
    pub radius: f64,
}

pub fn run(args: Args) -> Result<()> {
    if args.speakers.len() < 2 {
        anyhow::bail!(
            "the analysis needs at least 2 speakers, got {} ({})",
            args.speakers.len(),
            args.speakers.join(", ")
        );
    }
    if !(args.radius.is_finite() && args.radius > 0.0) {
        anyhow::bail!(
            "--radius must be a positive number of mm, got {}",
            args.radius
        );
    }
    let bar = indicatif::ProgressBar::new(args.speakers.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut clones = Vec::new();
    for name in &args.speakers {
        bar.set_message(format!("loading {name}"));
        let dir = resolve_speaker(Some(name))?;
        let clone = SpeakerClone::load(&dir)
            .with_context(|| format!("cannot load the speaker {name} ({})", dir.display()))?;
        clones.push(clone);
        bar.inc(1);
    }
    bar.finish_and_clear();
    check_same_mesh(&clones)?;
    let models: Vec<SpeakerModel> = clones.iter().map(SpeakerModel::from_clone).collect();
    drop(clones);
    let report = analyse(&models, args.radius)?;
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(&args.output, json)
        .with_context(|| format!("cannot write the report {}", args.output.display()))?;
    if let Some(fig) = &args.figure {
        plot_shares(&report, fig)?;
    }
    for line in summary_lines(&report) {
        println!("{line}");
    }
    println!("report: {}", args.output.display());
    if let Some(fig) = &args.figure {
        println!("figure: {}", fig.display());
    }
    Ok(())
}
