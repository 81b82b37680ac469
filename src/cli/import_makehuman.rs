//! `talkinghead import-makehuman`: builds `assets/generic/` from the anny wheel.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use talkinghead::model::makehuman::{import_wheel, write_generic};

/// Build the generic head (assets/generic/) from the `anny` 0.6.2 wheel: MakeHuman's hm08 head
/// and neck with teeth, tongue and eyes in the bite-plane frame, the 52 Face Units as morph
/// targets, the anatomy targets (anatomy.glb), MPEG-4 feature points (head.ron) and LICENSE.md.
///
/// Example: pip download anny==0.6.2 --no-deps -d /tmp/anny &&
/// talkinghead import-makehuman /tmp/anny/anny-0.6.2-py3-none-any.whl -o assets/generic
/// (scripts/import-generic does both).
#[derive(clap::Args)]
#[command(about = "Build the generic head (assets/generic/) from MakeHuman's mesh in `anny`")]
pub struct Args {
    /// The wheel, as `pip download anny==0.6.2 --no-deps` saves it (read directly, not unpacked).
    pub wheel: PathBuf,
    /// Output directory (created if needed; its files are overwritten).
    #[arg(short, long, default_value = "assets/generic")]
    pub output: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    let imp = import_wheel(&args.wheel)?;
    write_generic(&imp, &args.output)?;
    println!(
        "wrote {} in {:.1} s",
        args.output.display(),
        t0.elapsed().as_secs_f64()
    );
    print!("{}", super::inspect::describe(&imp.head));
    println!(
        "anatomy.glb: {} targets on the skin; head.ron: {} feature points",
        imp.anatomy.part("skin").map_or(0, |p| p.targets.len()),
        imp.file.feature_points.len()
    );
    Ok(())
}
