//! Matches the generic head onto a synthetic session's neutral markers and scores it against
//! the truth: `cargo run --release --example match_neutral -- SESSION_DIR [--rw 0,1,10]
//! [--noise MM] [--export FILE.json]`. The export (generic skin, fleshpoints, FDP pairs, true
//! skin) feeds `scripts/compare-trimesh`.

use std::path::PathBuf;
use std::time::Instant;

// Each includer uses a part of the shared scaffolding.
#[allow(dead_code)]
#[path = "../tests/common/synthetic_neutral.rs"]
mod synthetic_neutral;
use synthetic_neutral::SyntheticNeutral;
use talkinghead::fit::matching::{match_mesh, MatchOptions};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let mut session: Option<PathBuf> = None;
    let mut rws = vec![0.0, 1.0, 10.0];
    let mut noise = 0.1;
    let mut export: Option<PathBuf> = None;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--rw" => {
                rws = args
                    .next()
                    .unwrap_or_default()
                    .split(',')
                    .map(|s| s.parse())
                    .collect::<Result<_, _>>()?
            }
            "--noise" => noise = args.next().unwrap_or_default().parse()?,
            "--export" => export = args.next().map(PathBuf::from),
            _ => session = Some(PathBuf::from(a)),
        }
    }
    let session = session.ok_or_else(|| {
        anyhow::anyhow!(
            "usage: match_neutral SESSION_DIR [--rw 0,1,10] [--noise MM] [--export FILE]"
        )
    })?;
    let generic = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/generic");
    let data = SyntheticNeutral::load(&session, &generic, noise, 7)?;
    println!(
        "{}: {} fleshpoints, {} pairs, noise {noise} mm",
        session.display(),
        data.fleshpoints.len(),
        data.pairs.len()
    );
    for rw in rws {
        let options = MatchOptions {
            rw,
            ..MatchOptions::default()
        };
        let input = data.input();
        let t = Instant::now();
        let r = match_mesh(&input, &options, &mut |_| {})?;
        let secs = t.elapsed().as_secs_f64();
        for h in &r.history {
            println!(
                "  rw {:>4} it {:>2}  all {:.3} ({:.3})  feature {:.3} ({:.3})  levels {} cubes {:>4}  {:.3} s",
                h.rw, h.iteration, h.all_mean_mm, h.all_max_mm, h.feature_mean_mm, h.feature_max_mm, h.levels, h.cubes, h.seconds
            );
        }
        let b = data.score(&r.positions, true);
        let s = data.score(&r.positions, false);
        let skin = data
            .generic
            .mesh
            .parts
            .iter()
            .position(|p| p.name == "skin")
            .unwrap_or(0);
        let w = s.skin_worst_vertex as usize;
        let (gp, tp) = (r.positions[skin][w], data.truth[skin][w]);
        let near = data
            .true_markers
            .iter()
            .zip(&data.labels)
            .map(|(m, l)| {
                (
                    (0..3)
                        .map(|k| (m.position[k] - gp[k]).powi(2))
                        .sum::<f64>()
                        .sqrt(),
                    l,
                )
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        println!(
            "  skin within 10 mm of a bead: {:.3} mean {:.3} max ({} vertices)",
            b.skin_mean_mm, b.skin_max_mm, b.skin_vertices
        );
        println!("  worst skin vertex {w}: matched {gp:.1?}, true {tp:.1?}, nearest marker {} at {:.1} mm", near.1, near.0);
        println!(
            "rw {rw}: {secs:.3} s; vs truth: skin near markers {:.3} mean {:.3} max ({} vertices); true markers to matched {:.3} / {:.3}; FDP vertices {:.3} / {:.3}",
            s.skin_mean_mm, s.skin_max_mm, s.skin_vertices, s.markers_mean_mm, s.markers_max_mm, s.feature_mean_mm, s.feature_max_mm
        );
    }
    if let Some(path) = export {
        let skin = data
            .generic
            .mesh
            .parts
            .iter()
            .position(|p| p.name == "skin")
            .unwrap_or(0);
        let part = &data.generic.mesh.parts[skin];
        let on_skin: Vec<usize> = (0..data.fleshpoints.len())
            .filter(|&i| data.fleshpoints[i].part == skin)
            .collect();
        let json = serde_json::json!({
            "source_vertices": part.positions,
            "faces": part.indices.chunks_exact(3).collect::<Vec<_>>(),
            "target_points": on_skin.iter().map(|&i| data.fleshpoints[i].position).collect::<Vec<_>>(),
            "landmark_vertices": data.pairs.iter().map(|p| p.vertex).collect::<Vec<_>>(),
            "landmark_targets": data.pairs.iter().map(|p| data.fleshpoints[p.fleshpoint].position).collect::<Vec<_>>(),
            "true_vertices": data.truth[skin],
            "true_markers": on_skin.iter().map(|&i| data.true_markers[i].position).collect::<Vec<_>>(),
        });
        std::fs::write(&path, serde_json::to_string(&json)?)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
