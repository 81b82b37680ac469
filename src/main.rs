//! The `talkinghead` command line: parses arguments and calls the library.

mod cli;

use clap::{Parser, Subcommand};

/// A generic talking head: six articulatory parameters (jaw opening, jaw advance, lip
/// protrusion, lip opening, lip raising, larynx) drive a speaker clone P = M + A·a.
#[derive(Parser)]
#[command(name = "talkinghead", version, about, long_about = None)]
#[command(
    after_help = "Parameters, in order: jaw_open, jaw_advance, lip_protrusion, lip_opening, lip_raise, larynx.\n0 is the speaker's neutral face; 1 is one standard deviation of the speaker's movement.\nRun `talkinghead <command> --help` for the options of a command."
)]
struct Cli {
    /// Which renderer draws the frames (play, say, render, experiment, frame): the CPU
    /// renderer where the GPU is a software one (lavapipe, llvmpipe), except with
    /// --antialias msaa4, the GPU elsewhere; or the one named. Both draw the same image.
    #[arg(long, global = true, value_enum, default_value_t = talkinghead::render::Raster::Auto)]
    raster: talkinghead::render::Raster,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    // Speech animation.
    #[cfg(feature = "espeak")]
    Say(cli::say::Args),
    Play(cli::play::Args),
    // Offscreen stimuli for experiments.
    Render(cli::render::Args),
    Experiment(cli::experiment::Args),
    Frame(cli::frame::Args),
    Strip(cli::strip::Args),
    Trajectory(cli::trajectory::Args),
    Fap(cli::fap::Args),
    Arkit(cli::arkit::Args),
    Visemes(cli::visemes::Args),
    // Speakers and meshes.
    Inspect(cli::inspect::Args),
    Synth(cli::synth::Args),
    Fit(cli::fit::Args),
    Speakers(cli::speakers::Args),
    Rig(cli::rig::Args),
    ImportMakehuman(cli::import_makehuman::Args),
}

fn main() {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn"))
        .format_timestamp(None)
        .init();
    let cli = Cli::parse();
    talkinghead::render::set_default_raster(cli.raster);
    let result = match cli.command {
        #[cfg(feature = "espeak")]
        Command::Say(args) => cli::say::run(args),
        Command::Play(args) => cli::play::run(args),
        Command::Render(args) => cli::render::run(args),
        Command::Experiment(args) => cli::experiment::run(args),
        Command::Frame(args) => cli::frame::run(args),
        Command::Strip(args) => cli::strip::run(args),
        Command::Trajectory(args) => cli::trajectory::run(args),
        Command::Fap(args) => cli::fap::run(args),
        Command::Arkit(args) => cli::arkit::run(args),
        Command::Visemes(args) => cli::visemes::run(args),
        Command::Inspect(args) => cli::inspect::run(args),
        Command::Synth(args) => cli::synth::run(args),
        Command::Fit(args) => cli::fit::run(args),
        Command::Speakers(args) => cli::speakers::run(args),
        Command::Rig(args) => cli::rig::run(args),
        Command::ImportMakehuman(args) => cli::import_makehuman::run(args),
    };
    if let Err(e) = result {
        eprintln!("error: {}", one_sentence(&e));
        std::process::exit(1);
    }
}

/// The error and its causes as one line, without repeating a cause its parent already quotes.
fn one_sentence(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}
