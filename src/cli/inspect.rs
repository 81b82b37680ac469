//! `talkinghead inspect`: what a mesh or a speaker clone directory holds.

use std::path::PathBuf;

use anyhow::Result;
use talkinghead::model::speaker::Provenance;
use talkinghead::model::{read_glb, MeshSet, SpeakerClone};
use talkinghead::params::NAMES;
use talkinghead::phonetics::SpeakerModel;

/// Print what a mesh (.glb) or a speaker clone directory holds.
///
/// For a mesh: parts, vertex and triangle counts, bounds in mm, morph targets. For a clone
/// directory (clone.glb + textures/ + speaker.ron), after checking it: name, provenance,
/// parameter ranges, phoneme targets, texture sizes, feature points, then its mesh.
///
/// With --articulation, for a clone: every phoneme said alone, at its centre, measured on the
/// speaker's own mesh in mm (inner-lip gap, smallest and widest gap across the mouth, mouth
/// width, protrusion, lower lip to the upper incisors, jaw opening), saying which targets the
/// session measured and which were derived; and a contact sheet of its visemes (front and
/// profile).
///
/// Examples:
///   talkinghead inspect assets/speakers/default
///   talkinghead inspect default --articulation --sheet default-visemes.png
#[derive(clap::Args)]
pub struct Args {
    /// A .glb file, a speaker clone directory or a bundled speaker's name.
    pub file: PathBuf,
    /// Measure every phoneme as the speaker articulates it (a clone only).
    #[arg(long)]
    pub articulation: bool,
    /// With --articulation: where to write the contact sheet of the visemes (PNG).
    #[arg(long, default_value = "visemes.png", requires = "articulation")]
    pub sheet: PathBuf,
}

/// The visemes a contact sheet shows: rest, then bilabial, labiodental, open, spread, rounded.
pub const SHEET_PHONEMES: [&str; 6] = ["_", "p", "f", "a", "i", "u"];

pub fn run(args: Args) -> Result<()> {
    let as_dir = if args.file.is_dir() {
        Some(args.file.clone())
    } else if !args.file.exists() && args.file.extension().is_none() {
        Some(talkinghead::model::resolve_speaker(args.file.to_str())?)
    } else {
        None
    };
    if let Some(dir) = as_dir {
        let clone = SpeakerClone::load(&dir)?;
        if args.articulation {
            return articulation(&clone, &args.sheet);
        }
        print!("{}", describe_clone(&clone));
        return Ok(());
    }
    if args.articulation {
        anyhow::bail!(
            "--articulation needs a speaker clone directory, not the mesh {}",
            args.file.display()
        );
    }
    let set = read_glb(&args.file)?;
    print!("{}", describe(&set));
    Ok(())
}

/// The articulation report of a clone, and its contact sheet.
fn articulation(clone: &SpeakerClone, sheet: &std::path::Path) -> Result<()> {
    use talkinghead::phonetics::articulation::{format_report, realise, report};
    use talkinghead::render::{offscreen::srgb_to_linear, FrameRenderer, View};
    let speaker = SpeakerModel::of_clone(&clone.file, &clone.mesh)?;
    let (neutral, rows) = report(&speaker, &clone.mesh).map_err(anyhow::Error::msg)?;
    print!("{}", format_report(&clone.file.name, &neutral, &rows));
    let mut cells = Vec::new();
    for view in [View::Front, View::Profile] {
        let mut r = FrameRenderer::new(clone, view, (256, 256), srgb_to_linear([48, 51, 56]))?;
        for ph in SHEET_PHONEMES {
            let a = if ph == "_" {
                talkinghead::params::NEUTRAL
            } else {
                realise(&speaker, ph)?
            };
            let label = if ph == "_" {
                "rest".to_string()
            } else {
                format!("[{ph}]")
            };
            cells.push((format!("{label} {}", view.name()), r.frame(&a)));
        }
    }
    talkinghead::render::sheet::contact_sheet(
        &format!("{}: visemes as spoken (front, profile)", clone.file.name),
        &cells,
        SHEET_PHONEMES.len(),
        sheet,
    )
    .map_err(anyhow::Error::msg)?;
    println!("contact sheet: {}", sheet.display());
    Ok(())
}

/// A human-readable summary of a speaker clone.
pub fn describe_clone(clone: &SpeakerClone) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let f = &clone.file;
    let _ = writeln!(s, "speaker `{}` ({})", f.name, clone.dir.display());
    let _ = match &f.provenance {
        Provenance::HandRigged { recipe } => writeln!(s, "provenance: hand-rigged from {recipe}"),
        Provenance::Fitted { session, report } => writeln!(
            s,
            "provenance: fitted from session {session}{}",
            report
                .as_ref()
                .map(|r| format!(", report {r}"))
                .unwrap_or_default()
        ),
    };
    let _ = writeln!(s, "parameter ranges (1 = one standard deviation):");
    for name in NAMES {
        let (lo, hi) = f.ranges[name];
        let _ = writeln!(s, "  {name:<15} {lo:>7.2} .. {hi:.2}");
    }
    let derived = f.targets.values().filter(|t| t.derived).count();
    let names: Vec<&str> = f.targets.keys().map(String::as_str).collect();
    let _ = writeln!(
        s,
        "phoneme targets: {} ({derived} derived by class): {}",
        f.targets.len(),
        names.join(" ")
    );
    let (w, h) = clone.textures.neutral.dimensions();
    let _ = writeln!(s, "textures: neutral, u, a, i, each {w}x{h}");
    let _ = writeln!(
        s,
        "texture blend B (rows u, a, i; columns 1, then the parameters):"
    );
    for row in &f.texture_blend {
        let cells: Vec<String> = row.iter().map(|x| format!("{x:>6.2}")).collect();
        let _ = writeln!(s, "  {}", cells.join(" "));
    }
    let fps: Vec<String> = f
        .feature_points
        .iter()
        .map(|(k, v)| format!("{k}->{v}"))
        .collect();
    let _ = writeln!(s, "feature points: {} {}", fps.len(), fps.join(" "));
    if let Some(fapu) = &f.fapu {
        let _ = writeln!(
            s,
            "FAPU distances (mm): ES0 {:.1} IRISD0 {:.1} ENS0 {:.1} MNS0 {:.1} MW0 {:.1}",
            fapu.es0, fapu.irisd0, fapu.ens0, fapu.mns0, fapu.mw0
        );
    }
    let _ = writeln!(s, "mesh (clone.glb):");
    s.push_str(&describe(&clone.mesh));
    s
}

/// A human-readable summary of a mesh set.
pub fn describe(set: &MeshSet) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let verts: usize = set.parts.iter().map(|p| p.vertex_count()).sum();
    let tris: usize = set.parts.iter().map(|p| p.triangle_count()).sum();
    let _ = writeln!(
        s,
        "{} parts, {verts} vertices, {tris} triangles",
        set.parts.len()
    );
    if let Some((lo, hi)) = set.bounds() {
        let _ = writeln!(
            s,
            "bounds (mm): x {:.1}..{:.1}  y {:.1}..{:.1}  z {:.1}..{:.1}  (size {:.1} x {:.1} x {:.1})",
            lo[0], hi[0], lo[1], hi[1], lo[2], hi[2],
            hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
        );
    }
    for p in &set.parts {
        let _ = writeln!(
            s,
            "  {:<12} {:>6} vertices {:>6} triangles  uv: {}  targets: {}",
            p.name,
            p.vertex_count(),
            p.triangle_count(),
            if p.uvs.is_empty() { "no" } else { "yes" },
            p.targets.len()
        );
        if let Some((lo, hi)) = p.bounds() {
            let _ = writeln!(
                s,
                "               bounds (mm): x {:.1}..{:.1}  y {:.1}..{:.1}  z {:.1}..{:.1}",
                lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
            );
        }
        if !p.targets.is_empty() {
            let names: Vec<&str> = p.targets.iter().map(|t| t.name.as_str()).collect();
            let _ = writeln!(s, "               morph targets: {}", names.join(", "));
        }
    }
    s
}
