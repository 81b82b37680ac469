//! `talkinghead inspect`: what a mesh or a speaker clone directory holds.

use std::path::PathBuf;

use anyhow::Result;
use talkinghead::model::speaker::Provenance;
use talkinghead::model::{read_glb, MeshSet, SpeakerClone};
use talkinghead::params::NAMES;

/// Print what a mesh (.glb) or a speaker clone directory holds.
///
/// For a mesh: parts, vertex and triangle counts, bounds in mm, morph targets. For a clone
/// directory (clone.glb + textures/ + speaker.ron), after checking it: name, provenance,
/// parameter ranges, phoneme targets, texture sizes, feature points, then its mesh.
///
/// Example: talkinghead inspect assets/speakers/default
#[derive(clap::Args)]
pub struct Args {
    /// A .glb file or a speaker clone directory.
    pub file: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    if args.file.is_dir() {
        let clone = SpeakerClone::load(&args.file)?;
        print!("{}", describe_clone(&clone));
        return Ok(());
    }
    let set = read_glb(&args.file)?;
    print!("{}", describe(&set));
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
