//! `talkinghead visemes`: a phoneme script to the 15 Oculus/Meta visemes, as timed events and
//! per-frame weights.

use std::path::PathBuf;

use anyhow::Result;
use talkinghead::interop::visemes::{events, NAMES};
use talkinghead::phonetics::{load_script, Alphabet, LoadOptions};

/// Turn a timed phoneme script into the 15 visemes of Oculus/Meta lip sync, events and weights.
///
/// The set of OVRLipSync and OpenXR's XR_META_face_tracking_visemes, in their order: sil PP FF
/// TH DD kk CH SS nn RR aa E ih oh ou. Each phone is one timed event (an English diphthong two,
/// one per vowel; pauses and gaps are sil), mapped from French or English SAMPA by what the lips
/// and jaw do (French [ʁ] kk, English [ɹ] RR, French schwa oh, English schwa E; [h] takes the
/// next sound's viseme). Per-frame weights cross-fade neighbouring events over 40 ms either side
/// of their boundary and sum to 1.
///
/// OUT.json holds the events (start, end, viseme, phone) and the frames (time, 15 weights);
/// OUT.csv one row per frame: time, the event's viseme, the 15 weights.
///
/// Examples:
///   talkinghead visemes assets/demo/aba.ron -o aba-visemes.json
///   talkinghead visemes hello.lab --fps 30 -o hello-visemes.csv
#[derive(clap::Args)]
#[command(
    verbatim_doc_comment,
    about = "Turn a timed phoneme script into the 15 Oculus/Meta lip-sync visemes"
)]
pub struct Args {
    /// The phoneme script (.ron, .TextGrid, .pho or .lab).
    pub script: PathBuf,
    /// Output: .json (events and frames) or .csv (frames).
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Frames per second of the weights.
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// TextGrid tier to read (default: the tier named like phones/phonemes/segments).
    #[arg(long)]
    pub tier: Option<String>,
    /// Alphabet of the labels: sampa or ipa (default: detected from the labels).
    #[arg(long)]
    pub alphabet: Option<Alphabet>,
    /// Language of the labels: fr or en (default: detected, else fr).
    #[arg(long)]
    pub language: Option<String>,
}

pub fn run(args: Args) -> Result<()> {
    if !(args.fps.is_finite() && args.fps > 0.0 && args.fps <= 1000.0) {
        anyhow::bail!("--fps {} is not a frame rate between 0 and 1000", args.fps);
    }
    let script = load_script(
        &args.script,
        &LoadOptions {
            tier: args.tier.clone(),
            alphabet: args.alphabet,
            language: args.language.clone(),
        },
    )?;
    let v = events(&script);
    for w in &v.warnings {
        eprintln!("warning: {}: {w}", args.script.display());
    }
    let werr = |e: std::io::Error| anyhow::anyhow!("cannot write {}: {e}", args.output.display());
    let csv = args
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    if csv {
        let f = std::fs::File::create(&args.output).map_err(werr)?;
        v.write_csv(args.fps, std::io::BufWriter::new(f))
            .map_err(werr)?;
    } else {
        let text = serde_json::to_string(&v.to_json(args.fps))?;
        std::fs::write(&args.output, text).map_err(werr)?;
    }
    let mut used: Vec<&str> = NAMES
        .iter()
        .copied()
        .filter(|n| v.events.iter().any(|e| e.viseme == *n))
        .collect();
    used.dedup();
    eprintln!(
        "{}: {} phones ({}) -> {} viseme events ({}), {:.3} s at {} fps -> {}",
        args.script.display(),
        script.phones.len(),
        script.language,
        v.events.len(),
        used.join(" "),
        v.duration(),
        args.fps,
        args.output.display()
    );
    Ok(())
}
