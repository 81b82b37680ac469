//! `talkinghead strip`: a phoneme script as a strip of frames, one at the middle of each phone,
//! with the phone and its time under it.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use talkinghead::experiment::backend::GpuBackend;
use talkinghead::experiment::batch::Backend;
use talkinghead::experiment::stimuli::DEFAULT_BACKGROUND;
use talkinghead::phonetics::{load_script, LoadOptions, ParamSource, SpeakerModel};
use talkinghead::render::{parse_color, parse_size};

/// Render a phoneme script as a strip of frames: one frame at the middle of each phone (pauses
/// left out), the phone and its time under it, in rows of --columns, written to one PNG.
///
/// The frames are those `render` draws at the same times: the script's trajectory on the
/// speaker (its targets, coarticulation and lip contacts), rendered offscreen.
///
/// Example: talkinghead say "Bonjour" -o bonjour && talkinghead strip bonjour/script.ron -o bonjour-strip.png
#[derive(clap::Args)]
#[command(
    verbatim_doc_comment,
    about = "Render a script as one labelled PNG: a frame at the middle of each phone"
)]
pub struct Args {
    /// A phoneme script (.ron, .TextGrid, .pho, .lab).
    pub script: PathBuf,
    /// Output PNG.
    #[arg(short, long)]
    pub output: PathBuf,
    /// A speaker clone directory or the name of a bundled speaker (default: the default speaker).
    #[arg(long)]
    pub speaker: Option<String>,
    /// Size of each frame, WxH.
    #[arg(long, default_value = "160x160", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Camera: front, profile or three-quarter.
    #[arg(long, default_value = "front")]
    pub view: String,
    /// Frames per row.
    #[arg(long, default_value_t = 8)]
    pub columns: usize,
    /// Background colour, #rrggbb.
    #[arg(long, value_parser = parse_color)]
    pub background: Option<[u8; 3]>,
    /// The line above the frames (default: the script's file name and the speaker).
    #[arg(long)]
    pub title: Option<String>,
    /// A phoneme the speaker has no target for takes one of its class (with a warning) instead
    /// of failing.
    #[arg(long)]
    pub lenient: bool,
}

pub fn run(args: Args) -> Result<()> {
    if args.columns == 0 {
        bail!("--columns must be at least 1");
    }
    let backend = GpuBackend {
        lenient: args.lenient,
        ..Default::default()
    };
    let speaker = backend
        .speaker(args.speaker.as_deref())
        .map_err(anyhow::Error::msg)?;
    backend.check_view(&args.view).map_err(anyhow::Error::msg)?;
    let script = load_script(&args.script, &LoadOptions::default())?;
    let model = SpeakerModel::load(&speaker.dir)
        .with_context(|| format!("speaker {}", speaker.dir.display()))?;
    let traj = model
        .trajectory(&script, args.lenient)
        .with_context(|| format!("in {}", args.script.display()))?;
    for w in traj.warnings() {
        eprintln!("warning: {}: {w}", args.script.display());
    }
    let phones: Vec<_> = traj.labels().iter().filter(|l| l.sampa != "_").collect();
    if phones.is_empty() {
        bail!("{} has no phones besides pauses", args.script.display());
    }
    let background = args.background.unwrap_or(DEFAULT_BACKGROUND);
    let mut source = backend
        .renderer(&speaker, &args.view, args.size, background)
        .map_err(anyhow::Error::msg)?;
    let mut cells = Vec::with_capacity(phones.len());
    for l in &phones {
        let t = 0.5 * (l.start + l.end);
        let frame = source
            .frame(&traj.at(t))
            .with_context(|| format!("rendering t = {t:.3} s"))?;
        cells.push((format!("[{}] {t:.2} s", l.label), frame));
    }
    let file_name = |p: &std::path::Path| {
        p.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    };
    let title = args.title.clone().unwrap_or_else(|| {
        format!(
            "{} on {}: the middle of each phone",
            file_name(&args.script),
            file_name(&speaker.dir)
        )
    });
    talkinghead::render::sheet::contact_sheet(&title, &cells, args.columns, &args.output)
        .map_err(anyhow::Error::msg)?;
    println!(
        "{}: {} phones, {:.3} s -> {}",
        args.script.display(),
        phones.len(),
        traj.duration(),
        args.output.display()
    );
    Ok(())
}
