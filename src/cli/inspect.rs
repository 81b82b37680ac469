//! `talkinghead inspect`: what a mesh holds.

use std::path::PathBuf;

use anyhow::Result;
use talkinghead::model::{read_glb, MeshSet};

/// Print what a mesh (.glb) holds: parts, vertex and triangle counts, bounds in mm, morph targets.
#[derive(clap::Args)]
pub struct Args {
    /// A .glb file.
    pub file: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    let set = read_glb(&args.file)?;
    print!("{}", describe(&set));
    Ok(())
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
