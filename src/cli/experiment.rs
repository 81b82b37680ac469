//! `talkinghead experiment`: a stimulus list (CSV) to a directory of videos with a manifest;
//! `--shard K/N` for a share of the list, `--merge` to join shards, `--latin-square K` for
//! counterbalanced lists and `--export psychopy,jspsych` for experiments that run as they are.

use std::path::PathBuf;

use anyhow::{bail, Result};
use talkinghead::experiment::backend::GpuBackend;
use talkinghead::experiment::batch::{parse_shard, run_batch, BatchOptions};
use talkinghead::experiment::export::{
    conditions_table, find_jspsych, parse_export, write_exports, Export,
};
use talkinghead::experiment::latin::write_lists;
use talkinghead::experiment::manifest::Manifest;
use talkinghead::experiment::merge::merge;
use talkinghead::experiment::stimuli::{read_list, Defaults, DEFAULT_BACKGROUND};
use talkinghead::experiment::Fps;
use talkinghead::render::{parse_color, parse_size, Antialias};

use super::channels::ChannelArgs;

/// Render a list of audiovisual stimuli, one CSV row each, into OUTDIR/<id>.mp4 with
/// manifest.csv and manifest.json (every parameter, the tool and ffmpeg versions, SHA-256 of
/// every file and of its decoded frames and samples, and each file's A/V offset and first-frame
/// PTS measured from the decoded file: a stimulus whose measured offset is more than 1 ms from
/// av_offset_ms fails).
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
///   item, condition            labels for --latin-square and the exports (they change nothing)
/// An unknown column stops the run before anything renders. A bad row is reported (row, id,
/// reason) and the others render; the exit code is then 1. Stimuli are measured as each job
/// makes them, up to 8 stimuli or 100 frames in one ffmpeg decoding, and each is then appended
/// to OUTDIR/manifest.journal.jsonl, so a killed run (or a lost GPU) loses at most those not
/// yet measured: run the same command again and stimuli whose file and entry match are skipped.
///
/// Exports (written once every row is made; all paths relative to OUTDIR):
///   --export psychopy   conditions.csv (a PsychoPy Builder conditions file: `stimulus`, `id`
///                       and every column of the list) and play_psychopy.py (plays them in the
///                       list's order, or `--order random --seed N`; one key per trial)
///   --export jspsych    index.html + timeline.json: preloads the videos, one key per trial,
///                       results saved as CSV; serve OUTDIR (python3 -m http.server) and open
///                       it (?order=random&seed=N, ?list=list_2, ?participant=P, ?keys=f,j).
///                       jsPsych is copied into OUTDIR/jspsych from scripts/setup-jspsych's
///                       staging (or --jspsych DIR); without it the page says how to get it.
///   --latin-square K    K lists (list_1.csv … beside the manifest; timeline_list_J.json with
///                       jspsych): each item once per list, in every condition across the
///                       lists. Items are the `item` column (default: the script), conditions
///                       the `condition` column (default: the row's condition cells).
///
/// Examples:
///   talkinghead experiment stimuli.csv -o out/ --jobs 2
///   talkinghead experiment stimuli.csv -o out/ --export psychopy,jspsych --latin-square 3
///   talkinghead experiment stimuli.csv -o out-3/ --shard 3/8      (e.g. in a SLURM array job)
///   talkinghead experiment --merge -o out/ out-1/ out-2/ ... out-8/
///   talkinghead experiment stimuli.csv -o out/ --export jspsych   (after a merge: renders
///                                                                  nothing, writes the export)
#[derive(clap::Args)]
#[command(
    verbatim_doc_comment,
    about = "Render a CSV list of audiovisual stimuli to videos, with a measured manifest"
)]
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
    /// Write an experiment that runs the stimuli: psychopy, jspsych, or psychopy,jspsych.
    #[arg(long, value_name = "KINDS", value_delimiter = ',', value_parser = parse_export,
          conflicts_with_all = ["shard", "merge"])]
    pub export: Vec<Export>,
    /// Split the list into K counterbalanced lists (Latin square over the `item` and
    /// `condition` columns), written beside the manifest.
    #[arg(long, value_name = "K", conflicts_with_all = ["shard", "merge"])]
    pub latin_square: Option<usize>,
    /// Where jsPsych's staged files are (default: what scripts/setup-jspsych put in target/).
    #[arg(long, value_name = "DIR")]
    pub jspsych: Option<PathBuf>,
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
    /// How edges are smoothed.
    #[arg(long, value_enum, default_value_t = Antialias::Fxaa)]
    pub antialias: Antialias,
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
        antialias: args.antialias,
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
        if !args.export.is_empty() || args.latin_square.is_some() {
            eprintln!("error: no export and no Latin square written while stimuli are missing");
        }
        bail!(
            "{} of {} stimuli failed (listed above and in manifest.json)",
            summary.failed.len(),
            summary.assigned
        );
    }
    if args.export.is_empty() && args.latin_square.is_none() {
        return Ok(());
    }
    let Some(manifest) = Manifest::read(&args.output)? else {
        bail!("{}: no manifest after the run", args.output.display());
    };
    let table = conditions_table(&list, &manifest)?;
    let lists = match args.latin_square {
        Some(k) => {
            let (lists, files) = write_lists(&args.output, &table, k)?;
            for f in files {
                println!("latin square: {}", f.display());
            }
            lists
        }
        None => Vec::new(),
    };
    let mut kinds = args.export.clone();
    kinds.dedup();
    if kinds.is_empty() {
        return Ok(());
    }
    let jspsych = match &args.jspsych {
        Some(d) => Some(d.clone()),
        None => find_jspsych(),
    };
    let written = write_exports(&args.output, &table, &lists, &kinds, jspsych.as_deref())?;
    for f in written
        .files
        .iter()
        .filter(|f| f.parent() == Some(args.output.as_path()))
    {
        println!("export: {}", f.display());
    }
    if kinds.contains(&Export::JsPsych) {
        if written.jspsych_copied {
            println!(
                "export: {} (jsPsych and its licences)",
                args.output.join("jspsych").display()
            );
        } else {
            eprintln!(
                "warning: jsPsych was not found (run scripts/setup-jspsych, or give --jspsych DIR); \
                 index.html says how to add it"
            );
        }
    }
    Ok(())
}
