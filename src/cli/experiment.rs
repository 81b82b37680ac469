//! `talkinghead experiment`: a stimulus list (CSV) to a directory of videos with a manifest;
//! `--shard K/N` for a share of the list, `--merge` to join shards.

use std::path::PathBuf;

use anyhow::{bail, Result};
use talkinghead::experiment::backend::GpuBackend;
use talkinghead::experiment::batch::{parse_shard, run_batch, BatchOptions};
use talkinghead::experiment::merge::merge;
use talkinghead::experiment::stimuli::{read_list, Defaults, DEFAULT_BACKGROUND};
use talkinghead::experiment::Fps;
use talkinghead::render::{parse_color, parse_size};

use super::channels::ChannelArgs;

/// Render a list of audiovisual stimuli, one CSV row each, into OUTDIR/<id>.mp4 with
/// manifest.csv and manifest.json (every parameter, the tool version, SHA-256 of every file and
/// of its decoded frames and samples).
///
/// Columns (an empty cell takes the default; paths are relative to the CSV's folder):
///   id, script                 required: the output name, and a phoneme script or trajectory CSV
///   audio                      a WAV replacing the script's sound (dubbing, e.g. McGurk)
///   speaker                    a speaker directory or a bundled speaker's name
///   view, size, fps            front|profile|three-quarter, WxH, frames per second
///   av_offset_ms               shift of the sound; positive: the sound comes later
///   modality                   av | video-only (no audio stream) | audio-only (still neutral face)
///   articulation_gain          scales the trajectory around rest (a = 0)
///   mask                       none | mouth | lower-face | upper-face
///   blur                       Gaussian σ in pixels
///   audio_snr_db, noise, noise_seed   noise at that SNR: white or speech(-shaped); seed (default: from id)
///   background                 #rrggbb
///   blink, gaze, head_motion   on | off (default off, or as the flags below say): blinks, eye
///                              movements, small head rotations; never the six parameters
///   seed                       their seed (default: --seed, else one from the id)
/// An unknown column stops the run before anything renders. A bad row is reported (row, id,
/// reason) and the others render; the exit code is then 1. Stimuli whose file and manifest entry
/// already match are skipped, so a run can be resumed.
///
/// Examples:
///   talkinghead experiment stimuli.csv -o out/ --jobs 2
///   talkinghead experiment stimuli.csv -o out-3/ --shard 3/8      (e.g. in a SLURM array job)
///   talkinghead experiment --merge -o out/ out-1/ out-2/ ... out-8/
#[derive(clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The stimulus list (CSV); with --merge, the shard directories to join.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// The experiment directory.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Stimuli rendered at once, each job with its own renderer (the frames do not depend on it).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Render only share K of N (rows whose 0-based index is K−1 modulo N), K = 1..N.
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Join shard directories (the inputs) into OUTPUT, checking that no row is missing or twice.
    #[arg(long, conflicts_with = "shard")]
    pub merge: bool,
    /// Speaker for rows with an empty `speaker` cell (default: the default speaker).
    #[arg(long)]
    pub speaker: Option<String>,
    /// Size for rows with an empty `size` cell.
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Frame rate for rows with an empty `fps` cell.
    #[arg(long, default_value = "50")]
    pub fps: Fps,
    /// View for rows with an empty `view` cell.
    #[arg(long, default_value = "front")]
    pub view: String,
    /// Background for rows with an empty `background` cell, #rrggbb.
    #[arg(long, value_parser = parse_color)]
    pub background: Option<[u8; 3]>,
    /// A phoneme the speaker has no target for takes one of its class (with a warning) instead
    /// of failing.
    #[arg(long)]
    pub lenient: bool,
    /// Channels for rows with empty `blink`, `gaze`, `head_motion` or `seed` cells (all off
    /// unless turned on here).
    #[command(flatten)]
    pub channels: ChannelArgs,
}

pub fn run(args: Args) -> Result<()> {
    if args.merge {
        let r = merge(&args.output, &args.inputs)?;
        for row in &r.missing {
            eprintln!("error: row {row} is in no shard");
        }
        for (row, dirs) in &r.twice {
            let d: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
            eprintln!(
                "error: row {row} is in more than one shard: {}",
                d.join(", ")
            );
        }
        for (row, id, reason) in &r.failed {
            eprintln!("error: row {row}, id {id}: failed in its shard: {reason}");
        }
        if !r.missing.is_empty() || !r.twice.is_empty() {
            bail!(
                "the shards do not cover the list exactly once ({} rows missing, {} twice); nothing merged",
                r.missing.len(),
                r.twice.len()
            );
        }
        println!(
            "merged {} shards into {}: {} stimuli, {} failed",
            r.shards,
            args.output.display(),
            r.entries,
            r.failed.len()
        );
        if !r.failed.is_empty() {
            bail!(
                "{} rows failed in their shards; re-run those shards",
                r.failed.len()
            );
        }
        return Ok(());
    }
    let [list_path] = args.inputs.as_slice() else {
        bail!(
            "give one stimulus list (or --merge with shard directories); got {} inputs",
            args.inputs.len()
        );
    };
    if args.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let defaults = Defaults {
        speaker: args.speaker.clone(),
        view: args.view.clone(),
        size: args.size,
        fps: args.fps,
        background: args.background.unwrap_or(DEFAULT_BACKGROUND),
        channels: args.channels.options(false),
        seed: args.channels.seed,
    };
    let list = read_list(list_path, &defaults)?;
    let backend = GpuBackend {
        lenient: args.lenient,
    };
    let summary = run_batch(
        &list,
        &backend,
        &BatchOptions {
            out_dir: args.output.clone(),
            jobs: args.jobs,
            shard: args.shard,
            progress: true,
        },
    )?;
    println!("{summary}");
    println!("manifest: {}", args.output.join("manifest.json").display());
    if !summary.failed.is_empty() {
        bail!(
            "{} of {} stimuli failed (listed above and in manifest.json)",
            summary.failed.len(),
            summary.assigned
        );
    }
    Ok(())
}
