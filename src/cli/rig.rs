//! `talkinghead rig`: a hand-rigged speaker clone from a RON recipe and the generic head.

use std::path::PathBuf;

use anyhow::Result;
use talkinghead::model::generic::GenericHead;
use talkinghead::rig::{read_recipe, rig, write_clone};

/// Build a speaker clone (clone.glb, textures/{neutral,u,a,i}.png, speaker.ron) by composing the
/// six articulatory parameters from the generic head's Face Units, as a RON recipe says.
///
/// Example: talkinghead rig assets/speakers/rigged-recipe.ron -o assets/speakers/rigged
/// (scripts/build-rigged-speaker runs exactly this).
#[derive(clap::Args)]
#[command(about = "Build a speaker clone from the generic head's Face Units, as a RON recipe says")]
pub struct Args {
    /// The recipe (RON): per parameter the Face Unit weights, the jaw's motion and the excursion
    /// of +1; ranges, texture blend, texture colours and phoneme targets.
    pub recipe: PathBuf,
    /// Output speaker directory (created if needed; its files are overwritten).
    #[arg(short, long)]
    pub output: PathBuf,
    /// The generic head directory; default: the recipe's `generic`, relative to the recipe file.
    #[arg(long)]
    pub generic: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let recipe = read_recipe(&args.recipe)?;
    let generic_dir = args.generic.clone().unwrap_or_else(|| {
        args.recipe
            .parent()
            .unwrap_or(std::path::Path::new("."))
            .join(&recipe.generic)
    });
    let generic = GenericHead::load(&generic_dir)?;
    let rigged = rig(&recipe, &args.recipe, &generic, &generic_dir)?;
    write_clone(&rigged, &args.output)?;
    for n in &rigged.notes {
        println!("{n}");
    }
    println!("wrote {}", args.output.display());
    Ok(())
}
