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
    // The skin's texture: neutral + Σ w_k (T_k − neutral), w = B·[1, a] (speakers only).
    let mut texture: Option<image::RgbImage> = None;
    let (mut set, fps): (MeshSet, Vec<u32>) = if dir.join("clone.glb").exists() {
        let set = read_glb(&dir.join("clone.glb"))?;
        let sp: talkinghead::model::speaker::SpeakerFile =
            ron::from_str(&std::fs::read_to_string(dir.join("speaker.ron"))?)?;
        let load = |n: &str| {
            image::open(dir.join("textures").join(format!("{n}.png"))).map(|i| i.to_rgb8())
        };
        let mut t = load("neutral")?;
        let base = t.clone();
        for (k, name) in ["u", "a", "i"].iter().enumerate() {
            let b = sp.texture_blend[k];
            let w = b[0] + (0..6).map(|j| b[j + 1] * params[j]).sum::<f64>();
            let tk = load(name)?;
            for (px, (q, n)) in t.pixels_mut().zip(tk.pixels().zip(base.pixels())) {
                for c in 0..3 {
                    let v = px[c] as f64 + w * (q[c] as f64 - n[c] as f64);
                    px[c] = v.round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        texture = Some(t);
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
                let s = 0.45 + 0.55 * lambert;
                let mut col_rgb = part.base_color;
                if let (Some(tex), "skin") = (&texture, part.name.as_str()) {
                    // Barycentric coordinates of the pixel centre in the projected triangle.
                    let w0 = zb.world(col, row);
                    let d = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
                    let l1 = ((w0[0] - a[0]) * (c[1] - a[1]) - (w0[1] - a[1]) * (c[0] - a[0])) / d;
                    let l2 = ((b[0] - a[0]) * (w0[1] - a[1]) - (b[1] - a[1]) * (w0[0] - a[0])) / d;
                    let uv = |i: usize| part.uvs[tri[i] as usize];
                    let u = (1.0 - l1 - l2) * uv(0)[0] + l1 * uv(1)[0] + l2 * uv(2)[0];
                    let v = (1.0 - l1 - l2) * uv(0)[1] + l1 * uv(1)[1] + l2 * uv(2)[1];
                    let (tw, th) = tex.dimensions();
                    let tx = ((u * tw as f32) as u32).min(tw - 1);
                    let ty = ((v * th as f32) as u32).min(th - 1);
                    let t = tex.get_pixel(tx, ty);
                    col_rgb = [
                        t[0] as f32 / 255.0,
                        t[1] as f32 / 255.0,
                        t[2] as f32 / 255.0,
                        1.0,
                    ];
                }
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
