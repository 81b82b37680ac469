//! `talkinghead render SCRIPT --gltf OUT.glb`: the speaker's clone with the speech as a glTF
//! morph-weight animation, the sound beside it.

use std::path::Path;

use anyhow::{Context, Result};
use talkinghead::interop::arkit::ArkitFrames;
use talkinghead::interop::gltf_anim::{animated_glb, combined_mesh, Speech};
use talkinghead::params::Params;

use super::playback;
use super::render::Args;

pub fn run(args: &Args, out: &Path) -> Result<()> {
    let fps = args.fps.as_f64();
    if !(fps > 0.0 && fps <= 1000.0) {
        anyhow::bail!("--fps must be between 0 and 1000 for --gltf");
    }
    let clone = playback::load_speaker(args.speaker.as_deref())?;
    let input = playback::load(&args.script, &clone, args.lenient)?;
    let gain = args.articulation_gain;
    let rows: Vec<(f64, Params)> = input
        .track
        .sample(fps)
        .into_iter()
        .map(|(t, a)| (t, a.map(|x| x * gain)))
        .collect();
    if rows.is_empty() {
        anyhow::bail!("{} has no frame at {fps} fps", args.script.display());
    }
    let times: Vec<f64> = rows.iter().map(|(t, _)| *t).collect();
    let params: Vec<Params> = rows.iter().map(|(_, a)| *a).collect();
    let (rig, solver) = super::arkit::solver(&clone)?;
    let (weights, rec) = solver.solve_all(&params);
    let frames = ArkitFrames {
        times: times.clone(),
        weights,
    };
    let bytes = animated_glb(
        &clone,
        Some(&rig),
        &Speech {
            times: &times,
            params: &params,
            arkit: Some(&frames.weights),
        },
    )
    .map_err(anyhow::Error::msg)
    .with_context(|| format!("building {}", out.display()))?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(out, &bytes).with_context(|| format!("cannot write {}", out.display()))?;
    let wav = out.with_extension("wav");
    let sound = args.audio.clone().or(input.audio.clone());
    let sound_note = match &sound {
        Some(src) => {
            std::fs::copy(src, &wav)
                .with_context(|| format!("cannot copy {} to {}", src.display(), wav.display()))?;
            format!("sound {}", wav.display())
        }
        None => "no sound (the script names none and --audio is not given)".to_string(),
    };
    let set = combined_mesh(&clone, Some(&rig));
    let targets: Vec<String> = set
        .parts
        .iter()
        .filter(|p| !p.targets.is_empty())
        .map(|p| format!("{} {}", p.name, p.targets.len()))
        .collect();
    println!(
        "{}: {} frames at {fps} fps ({:.3} s) of {}, animations `speech` (six parameters) and `speech-arkit` (ARKit weights, lower-face error mean {:.2} mm, max {:.2} mm); morph targets per part: {}; {:.1} MB; {sound_note}",
        out.display(),
        rows.len(),
        times.last().copied().unwrap_or(0.0),
        clone.file.name,
        rec.mean_mm,
        rec.max_mm,
        targets.join(", "),
        bytes.len() as f64 / 1e6
    );
    Ok(())
}
