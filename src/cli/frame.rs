//! `talkinghead frame`: one still frame of a speaker clone, rendered offscreen to a PNG.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use talkinghead::model::{resolve_speaker, SpeakerClone};
use talkinghead::params::{parse_assignments, NEUTRAL};
use talkinghead::phonetics::articulation::realise;
use talkinghead::phonetics::SpeakerModel;
use talkinghead::render::offscreen::srgb_to_linear;
use talkinghead::render::{parse_color, parse_size, Antialias, FrameRenderer, View};

/// Render one frame of a speaker clone to a PNG file.
///
/// The face is set by --params (parameters not named stay at 0, the neutral face) or by
/// --phoneme (the phoneme as the speaker says it alone: its target, coarticulation and contacts).
///
/// Example: talkinghead frame --params jaw_open=1.5,lip_protrusion=-0.5 --view three-quarter -o open.png
#[derive(clap::Args)]
pub struct Args {
    /// Speaker clone: a directory, or the name of a bundled speaker (default: assets/speakers/default).
    #[arg(long)]
    pub speaker: Option<String>,
    /// Parameter values, e.g. jaw_open=1,lip_protrusion=-0.5 (1 = one standard deviation).
    #[arg(long, conflicts_with = "phoneme")]
    pub params: Option<String>,
    /// A phoneme (SAMPA) said alone sets the parameters (lips closed for p b m), e.g. a, i, u, p.
    #[arg(long)]
    pub phoneme: Option<String>,
    /// Camera: front, profile (from the speaker's left) or three-quarter.
    #[arg(long, default_value = "front", value_parser = parse_view)]
    pub view: View,
    /// Image size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Background colour, #rrggbb.
    #[arg(long, default_value = "#303338", value_parser = parse_color)]
    pub background: [u8; 3],
    /// Refuse parameter values outside the ranges speaker.ron declares.
    #[arg(long)]
    pub check_range: bool,
    /// How edges are smoothed.
    #[arg(long, value_enum, default_value_t = Antialias::Fxaa)]
    pub antialias: Antialias,
    /// Output PNG file.
    #[arg(short, long)]
    pub output: PathBuf,
}

fn parse_view(s: &str) -> Result<View, String> {
    View::from_name(s)
        .ok_or_else(|| format!("`{s}` is not a view: expected front, profile or three-quarter"))
}

pub fn run(args: Args) -> Result<()> {
    let dir = resolve_speaker(args.speaker.as_deref())?;
    let clone = SpeakerClone::load(&dir)?;
    let params = match (&args.params, &args.phoneme) {
        (Some(text), _) => parse_assignments(text).context("in --params")?,
        (None, Some(ph)) => {
            let speaker = SpeakerModel::of_clone(&clone.file, &clone.mesh)?;
            if !speaker.table.map.contains_key(ph.as_str()) {
                bail!(
                    "{} has no target for the phoneme `{ph}` (it has: {})",
                    dir.join("speaker.ron").display(),
                    speaker.table.known()
                );
            }
            realise(&speaker, ph)?
        }
        (None, None) => NEUTRAL,
    };
    if args.check_range {
        clone.check_range(&params)?;
    }
    let mut renderer = FrameRenderer::new(
        &clone,
        args.view,
        args.size,
        srgb_to_linear(args.background),
    )?;
    renderer.set_antialias(args.antialias);
    let image = renderer.frame(&params);
    image
        .save(&args.output)
        .with_context(|| format!("cannot write {}", args.output.display()))?;
    Ok(())
}
