//! A quick geometric look at a head before the GPU renderer: CPU orthographic z-buffer views
//! (front and profile side by side), flat Lambert shading, feature points in red.
//!
//! cargo run --example preview -- assets/generic [--params jaw_open=2] [-o preview.png]
//! The directory is the generic head (head.glb + head.ron) or a speaker (clone.glb + speaker.ron).

use std::path::PathBuf;

use talkinghead::model::raster::ZBuffer;
use talkinghead::model::{read_glb, MeshSet};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = PathBuf::from(
        args.first()
            .ok_or("usage: preview DIR [--params k=v,..] [-o OUT.png]")?,
    );
    let mut params = [0.0f64; 6];
    let mut out = PathBuf::from("preview.png");
    let mut i = 1;
    while i < args.len() {
        match args[i].as_str() {
            "--params" => {
                params = talkinghead::params::parse_assignments(&args[i + 1])?;
                i += 2;
            }
            "-o" => {
                out = PathBuf::from(&args[i + 1]);
                i += 2;
            }
            a => return Err(format!("unknown argument {a}").into()),
        }
    }
    let (mut set, fps): (MeshSet, Vec<u32>) = if dir.join("clone.glb").exists() {
        let set = read_glb(&dir.join("clone.glb"))?;
        let sp: talkinghead::model::speaker::SpeakerFile =
            ron::from_str(&std::fs::read_to_string(dir.join("speaker.ron"))?)?;
        (set, sp.feature_points.values().copied().collect())
    } else {
        let g = talkinghead::model::generic::GenericHead::load(&dir)?;
        let fps = g.file.feature_points.values().copied().collect();
        (g.mesh, fps)
    };
    // Apply the six parameters to parts whose targets are named after them.
    for part in &mut set.parts {
        for t in &part.targets {
            if let Some(k) = talkinghead::params::NAMES.iter().position(|n| *n == t.name) {
                for (p, d) in part.positions.iter_mut().zip(&t.deltas) {
                    for c in 0..3 {
                        p[c] += params[k] as f32 * d[c];
                    }
                }
            }
        }
    }
    let px = 0.6;
    let (w, h) = (360usize, 560usize);
    let mut img = image::RgbImage::new(2 * w as u32, h as u32);
    for view in 0..2 {
        // Front: x right = speaker's right on screen, i.e. screen x = −x? A viewer facing the
        // speaker sees the speaker's left on the screen's right: screen x = x.
        let project = |p: [f32; 3]| -> [f32; 3] {
            if view == 0 {
                [p[0], p[1], p[2]]
            } else {
                [p[2], p[1], p[0]] // profile seen from the speaker's left
            }
        };
        let mut zb = ZBuffer::new(w, h, -108.0, 175.0, px);
        let views: Vec<Vec<[f32; 3]>> = set
            .parts
            .iter()
            .map(|p| p.positions.iter().map(|&q| project(q)).collect())
            .collect();
        for (k, part) in set.parts.iter().enumerate() {
            zb.draw(k, &views[k], &part.indices);
        }
        for row in 0..h {
            for col in 0..w {
                let Some((k, t)) = zb.hit[row * w + col] else {
                    img.put_pixel(
                        (view * w + col) as u32,
                        row as u32,
                        image::Rgb([40, 44, 52]),
                    );
                    continue;
                };
                let part = &set.parts[k];
                let v = &views[k];
                let tri = &part.indices[t as usize * 3..t as usize * 3 + 3];
                let (a, b, c) = (v[tri[0] as usize], v[tri[1] as usize], v[tri[2] as usize]);
                let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                let n = [
                    e1[1] * e2[2] - e1[2] * e2[1],
                    e1[2] * e2[0] - e1[0] * e2[2],
                    e1[0] * e2[1] - e1[1] * e2[0],
                ];
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-9);
                let lambert = (0.3 * n[0] + 0.4 * n[1] + 0.87 * n[2]).abs() / l;
                let s = 0.25 + 0.75 * lambert;
                let col_rgb = part.base_color;
                img.put_pixel(
                    (view * w + col) as u32,
                    row as u32,
                    image::Rgb([
                        (255.0 * col_rgb[0] * s) as u8,
                        (255.0 * col_rgb[1] * s) as u8,
                        (255.0 * col_rgb[2] * s) as u8,
                    ]),
                );
            }
        }
        if let Some(skin) = set.part("skin") {
            for &f in &fps {
                let q = project(skin.positions[f as usize]);
                let col = ((q[0] - zb.origin[0]) / px) as i64;
                let row = ((zb.origin[1] - q[1]) / px) as i64;
                for dr in -2..=2i64 {
                    for dc in -2..=2i64 {
                        let (r, c) = (row + dr, col + dc);
                        if r >= 0 && c >= 0 && (r as usize) < h && (c as usize) < w {
                            img.put_pixel(
                                (view * w) as u32 + c as u32,
                                r as u32,
                                image::Rgb([255, 0, 0]),
                            );
                        }
                    }
                }
            }
        }
    }
    img.save(&out)?;
    println!("wrote {}", out.display());
    Ok(())
}
