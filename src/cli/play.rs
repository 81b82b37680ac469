//! `talkinghead play`: a window with sound, where the sound card's clock drives the animation.

use std::path::PathBuf;

use anyhow::Result;
use talkinghead::render::Antialias;

use super::channels::ChannelArgs;
use super::playback::{self, RunOptions};

/// Play a phoneme script (or a trajectory CSV with --audio) in a window, with its sound.
///
/// The animation time is read from the sound card (frames played, corrected by the output
/// latency it reports), so the lips stay on the sound over minutes; without sound it runs on a
/// monotonic clock and says so. With no display, use `talkinghead render SCRIPT -o OUT.mp4`, or
/// run the window under `xvfb-run -a`.
///
/// Controls: space pause/resume, Left/Right seek 1 s (Shift: 0.1 s), L loop on/off, R restart,
/// drag with the left button to orbit, wheel to zoom, 1/2/3 front/profile/three-quarter view,
/// H prints the controls, Esc quits.
///
/// Example: talkinghead say "Bonjour" -o bonjour && talkinghead play bonjour/script.ron
///
/// Blinks, gaze and small head motion are on (seeded: --seed N gives the same face every run);
/// --no-blink, --no-gaze and --no-head-motion turn one off, --still all three.
///
/// Where the CPU renderer draws (by default without a GPU), its frames are written straight into
/// the window's pixels (X11, through shared memory); TALKINGHEAD_PRESENT=surface sends them
/// through the GPU's surface instead, as on other window systems.
///
/// Example (testing the window): xvfb-run -a talkinghead play S.ron --frames 20 --screenshot s.png
#[derive(clap::Args)]
#[command(
    verbatim_doc_comment,
    about = "Play a phoneme script or trajectory CSV in a window, with its sound"
)]
pub struct Args {
    /// A phoneme script (.ron, .TextGrid, .pho, .lab), or a trajectory CSV (.csv) with --audio.
    pub script: PathBuf,
    /// Speaker clone: a directory, or the name of a bundled speaker (default: assets/speakers/default).
    #[arg(long)]
    pub speaker: Option<String>,
    /// A WAV file to play instead of the script's own `audio`.
    #[arg(long)]
    pub audio: Option<PathBuf>,
    /// Start with looping on (toggle with L).
    #[arg(long = "loop")]
    pub looping: bool,
    /// Quit after this many presented frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// Save the last presented frame to this PNG and print the animation time it shows.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Map phonemes the speaker has no target for by class (with a warning) instead of failing.
    #[arg(long)]
    pub lenient: bool,
    /// Print the frame rate and frame times (median, p99, max) once a second while playing,
    /// and the whole run's frame-interval distribution at the end.
    #[arg(long)]
    pub stats: bool,
    /// How edges are smoothed.
    #[arg(long, value_enum, default_value_t = Antialias::Fxaa)]
    pub antialias: Antialias,
    /// Window size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480", value_parser = talkinghead::render::parse_size)]
    pub size: (u32, u32),
    #[command(flatten)]
    pub channels: ChannelArgs,
}

pub fn run(args: Args) -> Result<()> {
    let clone = playback::load_speaker(args.speaker.as_deref())?;
    let mut input = playback::load(&args.script, &clone, args.lenient)?;
    let (channels, units) = playback::channels_for(&clone, &args.channels)?;
    if let Some(a) = args.audio {
        input.audio = Some(a);
    }
    let title = format!(
        "talkinghead — {}",
        args.script
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    );
    playback::play_in_window(
        input,
        RunOptions {
            title,
            size: args.size,
            frames: args.frames,
            screenshot: args.screenshot,
            looping: args.looping,
            stats: args.stats,
            antialias: args.antialias,
            pcm: None,
            clone,
            channels,
            units,
        },
    )
}
