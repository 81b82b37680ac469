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
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    Inspect(cli::inspect::Args),
    ImportMakehuman(cli::import_makehuman::Args),
    Rig(cli::rig::Args),
}

fn main() {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn"))
        .format_timestamp(None)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect(args) => cli::inspect::run(args),
        Command::ImportMakehuman(args) => cli::import_makehuman::run(args),
        Command::Rig(args) => cli::rig::run(args),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
