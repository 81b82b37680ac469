//! `talkinghead synth`: a synthetic speaker's motion-capture session with its ground truth.

use std::path::PathBuf;

use anyhow::Result;
use talkinghead::model::assets_dir;
use talkinghead::synth::{generate, SynthSpec};

/// Make a synthetic speaker and its motion-capture session, with the ground truth.
///
/// From SPEC.ron (anatomy, gesture recruitment, corpus, marker layout, head motion, noise, seed)
/// it writes SESSION_DIR/session.ron, markers.c3d and markers.trc (one frame per configuration),
/// photos/NNNN.png from the calibrated camera in session.ron, and truth/ (true meshes, true
/// parameters, the true linear model as a clone, the variance it explains, true textures;
/// truth/README.md explains each file). The same spec and seed give the same files.
///
/// Example: talkinghead synth assets/synth/f1.ron -o sessions/f1
#[derive(clap::Args)]
pub struct Args {
    /// The speaker spec (RON), e.g. assets/synth/f1.ron or assets/synth/m1.ron.
    pub spec: PathBuf,
    /// The session directory to write (created; existing files are replaced).
    #[arg(short, long)]
    pub output: PathBuf,
    /// The generic head's directory (head.glb, anatomy.glb, head.ron, masks/).
    #[arg(long)]
    pub generic: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let spec = SynthSpec::load(&args.spec)?;
    let generic = args.generic.unwrap_or_else(|| assets_dir().join("generic"));
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let summary = generate(
        &spec,
        &args.spec,
        &generic,
        &args.output,
        &mut |done, total, what| {
            bar.set_length(total);
            bar.set_position(done);
            bar.set_message(what.to_string());
        },
    )?;
    bar.finish_and_clear();
    println!(
        "{}: {} markers × {} frames; the true six-parameter model explains {:.2} % of the markers' variance ({:.2} % of the skin's); {:.1} s",
        args.output.display(),
        summary.markers,
        summary.frames,
        100.0 * summary.variance_explained_markers,
        100.0 * summary.variance_explained_skin,
        summary.seconds
    );
    Ok(())
}
