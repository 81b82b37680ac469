//! Unit tests of the appearance model on small synthetic surfaces.

use super::*;

/// A 40 mm square in the plane z = `z` (bite frame), UV over the whole unit square (row 0 at
/// the top, y = 20), split into `n`² quads.
fn square(n: usize, z: f64, flip: bool) -> (Part, Vec<[f64; 3]>) {
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    for r in 0..=n {
        for c in 0..=n {
            let (u, v) = (c as f32 / n as f32, r as f32 / n as f32);
            positions.push([u * 40.0 - 20.0, 20.0 - v * 40.0, z as f32]);
            uvs.push([u, v]);
        }
    }
    let mut indices = Vec::new();
    for r in 0..n {
        for c in 0..n {
            let k = (r * (n + 1) + c) as u32;
            let (a, b, d, e) = (k, k + 1, k + n as u32 + 1, k + n as u32 + 2);
            // Counter-clockwise seen from +z (the camera side).
            if flip {
                indices.extend([a, b, d, b, e, d]);
            } else {
                indices.extend([a, d, b, b, d, e]);
            }
        }
    }
    let p64 = positions.iter().map(|p| p.map(|v| v as f64)).collect();
    (
        Part {
            name: "skin".into(),
            positions,
            uvs,
            indices,
            ..Default::default()
        },
        p64,
    )
}

/// Looks down −z from z = 500: camera x = x, y = −y, z = 500 − z.
fn camera() -> CameraCalibration {
    CameraCalibration {
        intrinsics: vec![400.0, 400.0, 64.0, 64.0],
        pose: vec![
            1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 500.0, 0.0, 0.0, 0.0, 1.0,
        ],
        size: vec![128, 128],
    }
}

/// A photo affine in the pixel coordinates: (2u, 2v, u + v) at continuous (u, v).
fn affine_photo() -> RgbaImage {
    RgbaImage::from_fn(128, 128, |j, i| {
        image::Rgba([(2 * j + 1) as u8, (2 * i + 1) as u8, (j + i + 1) as u8, 255])
    })
}

fn config<'a>(
    label: &'a str,
    skin: &'a [[f64; 3]],
    others: Vec<&'a [[f64; 3]]>,
    image: &'a RgbaImage,
) -> ConfigurationImage<'a> {
    ConfigurationImage {
        label,
        params: [0.0; 6],
        skin_positions: skin,
        other_positions: others,
        image,
    }
}

#[test]
fn warp_through_a_pinhole_camera_is_exact() {
    let (skin, pos) = square(4, 0.0, false);
    let photo = affine_photo();
    let cam = camera();
    let size = 32;
    let map = texel_map(&skin, size);
    let cfg = config("neutral", &pos, vec![], &photo);
    let sf = shape_free_texture(&skin, &[], &cfg, Some(&cam), &map, size).unwrap();
    for k in 0..size * size {
        let (col, row) = (k % size, k / size);
        let x = (col as f64 + 0.5) / size as f64 * 40.0 - 20.0;
        let y = 20.0 - (row as f64 + 0.5) / size as f64 * 40.0;
        let (u, v) = (400.0 * x / 500.0 + 64.0, -400.0 * y / 500.0 + 64.0);
        let want = [2.0 * u, 2.0 * v, u + v];
        // Within EDGE_PIXELS (2 px = 2.5 mm here) of the square's silhouette the photo mixes
        // the square with the background: those texels are hidden by design.
        if x.abs() > 17.0 || y.abs() > 17.0 {
            if x.abs() > 19.0 || y.abs() > 19.0 {
                assert!(
                    !sf.visible[k],
                    "texel {col},{row} on the silhouette but seen"
                );
            }
            continue;
        }
        assert!(sf.visible[k], "texel {col},{row} hidden");
        for ch in 0..3 {
            assert!(
                (sf.rgb[k][ch] as f64 - want[ch]).abs() < 2e-3,
                "texel {col},{row}: {:?} vs {want:?}",
                sf.rgb[k]
            );
        }
    }
}

#[test]
fn occluded_and_back_facing_texels_are_hidden() {
    let (skin, pos) = square(4, 0.0, false);
    // An occluder 10 mm in front of the left half (x < 0).
    let occ: Vec<[f64; 3]> = [[-30.0, -30.0], [0.0, -30.0], [0.0, 30.0], [-30.0, 30.0]]
        .iter()
        .map(|p| [p[0], p[1], 10.0])
        .collect();
    let occ_idx: Vec<u32> = vec![0, 1, 2, 0, 2, 3];
    let photo = affine_photo();
    let cam = camera();
    let size = 32;
    let map = texel_map(&skin, size);
    let occluders = [(occ_idx.as_slice(), 1usize)];
    let cfg = config("neutral", &pos, vec![&occ], &photo);
    let sf = shape_free_texture(&skin, &occluders, &cfg, Some(&cam), &map, size).unwrap();
    for k in 0..size * size {
        let x = ((k % size) as f64 + 0.5) / size as f64 * 40.0 - 20.0;
        let y = 20.0 - ((k / size) as f64 + 0.5) / size as f64 * 40.0;
        if x < -1.0 {
            assert!(!sf.visible[k], "x = {x} behind the occluder but seen");
        } else if x > 4.0 && x < 17.0 && y.abs() < 17.0 {
            // Away from the occluder's edge and the square's silhouette (EDGE_PIXELS).
            assert!(sf.visible[k], "x = {x} in the open but hidden");
        }
    }
    // The same square wound the other way faces away from the camera.
    let (back, pos) = square(4, 0.0, true);
    let cfg = config("neutral", &pos, vec![], &photo);
    let sf = shape_free_texture(&back, &[], &cfg, Some(&cam), &map, size).unwrap();
    assert!(sf.visible.iter().all(|v| !v));
}

#[test]
fn off_colour_texels_near_the_silhouette_are_left_to_the_fill() {
    // Skin colour with a dark stripe (columns 62-65), as a matched surface slightly off the
    // true one would see the background beside a silhouette.
    let photo = RgbaImage::from_fn(128, 128, |j, _| {
        if (62..66).contains(&j) {
            image::Rgba([40, 40, 48, 255])
        } else {
            image::Rgba([200, 160, 140, 255])
        }
    });
    let cam = camera();
    let size = 32;
    let lum = |v: &[f32; 3]| 0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2];
    // Face on, every texel is trusted, the stripe with it.
    let (skin, pos) = square(8, 0.0, false);
    let map = texel_map(&skin, size);
    let cfg = config("neutral", &pos, vec![], &photo);
    let sf = shape_free_texture(&skin, &[], &cfg, Some(&cam), &map, size).unwrap();
    let dark_seen = (0..size * size)
        .filter(|&k| sf.visible[k] && lum(&sf.rgb[k]) < 100.0)
        .count();
    assert!(dark_seen > 10, "{dark_seen} dark texels seen face on");
    // Turned 65° about y (cosine 0.42 towards the camera): the stripe's texels are hidden, the
    // skin's are seen.
    let (c, s) = (65f64.to_radians().cos(), 65f64.to_radians().sin());
    let turned: Vec<[f64; 3]> = pos.iter().map(|p| [p[0] * c, p[1], -p[0] * s]).collect();
    let cfg = config("neutral", &turned, vec![], &photo);
    let sf = shape_free_texture(&skin, &[], &cfg, Some(&cam), &map, size).unwrap();
    let seen: Vec<f32> = (0..size * size)
        .filter(|&k| sf.visible[k])
        .map(|k| lum(&sf.rgb[k]))
        .collect();
    assert!(seen.len() > 50, "{} texels seen turned", seen.len());
    assert!(
        seen.iter().all(|&l| l > 0.5 * 170.0),
        "a dark texel was kept at an oblique angle: {:?}",
        seen.iter().copied().fold(f32::INFINITY, f32::min)
    );
}

#[test]
fn unseen_texels_take_the_colour_of_the_nearest_seen_surface() {
    // A 40 mm square: its left half seen red, its right half seen blue except a strip
    // near the right edge; the strip is filled from the blue side, not the red.
    let (skin, pos) = square(4, 0.0, false);
    let size = 32;
    let map = texel_map(&skin, size);
    let mut values = vec![[0.0f32; 3]; size * size];
    let mut known = vec![false; size * size];
    for k in 0..size * size {
        let col = k % size;
        // Two skin tones of about the same brightness (a dark seed would be left out).
        if col < 16 {
            values[k] = [220.0, 130.0, 100.0];
            known[k] = true;
        } else if col < 24 {
            values[k] = [100.0, 150.0, 220.0];
            known[k] = true;
        }
    }
    fill_on_surface(&mut values, &mut known, &map, &pos, &skin.indices);
    for k in 0..size * size {
        assert!(known[k] || map[k].is_none());
        if k % size >= 24 && map[k].is_some() {
            assert!(
                values[k][2] > 190.0 && values[k][0] < 130.0,
                "{:?}",
                values[k]
            );
        }
    }
}

#[test]
fn push_pull_fills_holes_from_neighbours_only() {
    let size = 16;
    let known: Vec<bool> = (0..size * size).map(|k| k % size < 8).collect();
    let mut v: Vec<[f32; 3]> = (0..size * size)
        .map(|k| {
            if known[k] {
                [100.0, 50.0, 25.0]
            } else {
                [0.0; 3]
            }
        })
        .collect();
    push_pull(&mut v, &known, size);
    for p in &v {
        for (ch, want) in [100.0, 50.0, 25.0].iter().enumerate() {
            assert!((p[ch] - want).abs() < 1e-3, "{p:?}");
        }
    }
    // Two values: the fill stays between them, and the known texels are untouched.
    let mut v: Vec<[f32; 3]> = (0..size * size)
        .map(|k| match k % size {
            0..=3 => [200.0; 3],
            12..=15 => [40.0; 3],
            _ => [0.0; 3],
        })
        .collect();
    let known: Vec<bool> = (0..size * size)
        .map(|k| !(4..12).contains(&(k % size)))
        .collect();
    push_pull(&mut v, &known, size);
    for (k, p) in v.iter().enumerate() {
        assert!((40.0..=200.0).contains(&p[0]), "{p:?}");
        if k % size < 4 {
            assert_eq!(p[0], 200.0);
        }
    }
    assert!(v[5][0] > v[10][0], "the fill follows its nearer side");
}

/// Shape-free textures (no camera) made by the blend of a known B, with clamping.
fn blended_session(b: &[[f64; 7]; 3], params: &[Params]) -> Vec<RgbaImage> {
    let size = 32u32;
    let n = |x: u32, y: u32| [60.0 + 2.0 * x as f64, 80.0 + y as f64, 90.0];
    let d = |k: usize, x: u32, y: u32| match k {
        0 => [40.0 * (x as f64 / 32.0), -20.0, 10.0],
        1 => [-30.0, 30.0 * (y as f64 / 32.0), 0.0],
        _ => [10.0, 10.0, 60.0 * ((x + y) as f64 / 64.0)],
    };
    params
        .iter()
        .map(|a| {
            let w = clamped_weights(b, &design(a));
            RgbaImage::from_fn(size, size, |x, y| {
                let base = n(x, y);
                let mut rgb = [0u8; 3];
                for ch in 0..3 {
                    let v = base[ch] + (0..3).map(|k| w[k] * d(k, x, y)[ch]).sum::<f64>();
                    rgb[ch] = v.round().clamp(0.0, 255.0) as u8;
                }
                image::Rgba([rgb[0], rgb[1], rgb[2], 255])
            })
        })
        .collect()
}

/// The appearance model of configurations given as shape-free textures (no camera), at
/// `texture_size`.
fn model_of_textures(
    skin: &Part,
    pos: &[[f64; 3]],
    labels: &[&str],
    params: &[Params],
    images: &[RgbaImage],
    texture_size: u32,
) -> AppearanceModel {
    let configurations = (0..params.len())
        .map(|c| ConfigurationImage {
            params: params[c],
            ..config(labels[c], pos, vec![], &images[c])
        })
        .collect();
    build_appearance(
        &AppearanceInput {
            skin,
            occluders: vec![],
            configurations,
            camera: None,
            texture_size,
            lip_mask: None,
            remove_lighting: false,
            inside_mouth: None,
        },
        &mut |_, _| {},
    )
    .unwrap()
}

#[test]
fn blend_and_linear_model_recover_synthetic_textures() {
    let (skin, pos) = square(2, 0.0, false);
    let mut b = [[0.0; 7]; 3];
    for k in 0..3 {
        b[k][k + 1] = 1.0;
    }
    b[2][5] = 0.3;
    let mut params: Vec<Params> = vec![
        [0.0; 6],
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    ];
    let labels = [
        "neutral", "u", "a", "i", "p_a", "p_i", "p_u", "t_a", "t_i", "t_u", "k_a", "k_i",
    ];
    // Deterministic spread, partly outside [0, 1] so that clamping matters.
    for c in 0..8 {
        let f = |s: usize| (((c * 7 + s * 3) % 11) as f64 / 10.0) * 1.6 - 0.3;
        params.push([f(0), f(1), f(2), f(3) - 0.5, f(4) * 0.5, f(5)]);
    }
    let images = blended_session(&b, &params);
    let model = model_of_textures(&skin, &pos, &labels, &params, &images, 32);
    let r = &model.report;
    assert!(
        r.blend_rms < 0.6,
        "blend rms {} with B = {:?}",
        r.blend_rms,
        model.blend
    );
    for (c, line) in r.configurations.iter().enumerate() {
        let want = clamped_weights(&b, &design(&params[c]));
        for k in 0..3 {
            assert!(
                (line.weights[k] - want[k]).abs() < 0.02,
                "{}: {:?} vs {want:?}",
                line.label,
                line.weights
            );
        }
        assert_eq!(line.visible_fraction, 1.0);
    }
    // The per-texel linear model cannot follow the clamping: worse than the blend here.
    assert!(r.linear_rms > r.blend_rms);
    assert!(r.linear_lips_rms.is_none());
}

#[test]
fn linear_model_is_exact_on_linear_textures() {
    let (skin, pos) = square(2, 0.0, false);
    let labels = [
        "neutral", "u", "a", "i", "p_a", "p_i", "p_u", "t_a", "t_i", "t_u",
    ];
    let params: Vec<Params> = (0..labels.len())
        .map(|c| {
            if c == 0 {
                [0.0; 6]
            } else {
                std::array::from_fn(|k| ((c * 5 + k * 3) % 7) as f64 / 3.0 - 1.0)
            }
        })
        .collect();
    let images: Vec<RgbaImage> = params
        .iter()
        .map(|a| {
            RgbaImage::from_fn(16, 16, |x, y| {
                let v = |ch: usize| {
                    120.0
                        + (0..6)
                            .map(|k| {
                                a[k] * ((x as f64 + 3.0 * k as f64 + ch as f64 * y as f64) % 9.0)
                            })
                            .sum::<f64>()
                };
                image::Rgba([v(0) as u8, v(1) as u8, v(2) as u8, 255])
            })
        })
        .collect();
    let model = model_of_textures(&skin, &pos, &labels, &params, &images, 16);
    // Truncation to u8 is the only departure from linearity (≤ 1, RMS ≈ 0.29 per value).
    assert!(model.report.linear_rms < 0.6, "{}", model.report.linear_rms);
}

#[test]
fn bad_inputs_are_clear_errors() {
    let (skin, pos) = square(2, 0.0, false);
    let photo = affine_photo();
    let cam = camera();
    let build = |configs: Vec<ConfigurationImage>, camera: Option<&CameraCalibration>| {
        build_appearance(
            &AppearanceInput {
                skin: &skin,
                occluders: vec![],
                configurations: configs,
                camera,
                texture_size: 16,
                lip_mask: None,
                remove_lighting: false,
                inside_mouth: None,
            },
            &mut |_, _| {},
        )
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default()
    };
    assert!(build(vec![], None).contains("no configurations"));
    let some = |labels: &[&'static str]| -> Vec<ConfigurationImage> {
        labels
            .iter()
            .map(|l| config(l, &pos, vec![], &photo))
            .collect()
    };
    let e = build(some(&["neutral", "u", "a"]), Some(&cam));
    assert!(e.contains("`i`"), "{e}");
    let small = RgbaImage::new(64, 64);
    let mut cfgs = some(&["neutral", "u", "a", "i"]);
    cfgs[2].image = &small;
    let e = build(cfgs, Some(&cam));
    assert!(
        e.contains("`a`") && e.contains("(64, 64)") && e.contains("(128, 128)"),
        "{e}"
    );
    let short = &pos[..3];
    let mut cfgs = some(&["neutral", "u", "a", "i"]);
    cfgs[1].skin_positions = short;
    let e = build(cfgs, Some(&cam));
    assert!(
        e.contains("`u`") && e.contains("3 vertices, expected 9"),
        "{e}"
    );
}

/// A 16×16 texture of lip red with an unseen band (rows 7 and 8) where the lips meet.
fn lips_meeting() -> (ShapeFree, Vec<bool>) {
    let size = 16;
    let mut t = ShapeFree {
        rgb: vec![[180.0, 90.0, 105.0]; size * size],
        visible: vec![true; size * size],
        oblique: vec![false; size * size],
    };
    for c in 0..size {
        for r in [7, 8] {
            t.visible[r * size + c] = false;
            t.rgb[r * size + c] = [0.0; 3];
        }
    }
    (t, vec![true; size * size])
}

#[test]
fn light_lip_texels_at_the_seen_edge_are_dropped() {
    let size = 16;
    let (mut t, lips) = lips_meeting();
    // Beside the band: a tooth's pixel, and one only a little lighter than the lip.
    t.rgb[6 * size + 4] = [225.0, 193.0, 193.0];
    t.rgb[9 * size + 10] = [190.0, 100.0, 112.0];
    // Away from the band, a highlight that the photo did see on the lip.
    t.rgb[2 * size + 4] = [225.0, 193.0, 193.0];
    assert_eq!(drop_light_lip_texels(&mut t, &lips, size), 1);
    assert!(!t.visible[6 * size + 4], "the tooth's pixel was kept");
    assert!(t.visible[9 * size + 10] && t.visible[2 * size + 4]);
    // Outside the lip mask nothing is dropped.
    let (mut t, _) = lips_meeting();
    t.rgb[6 * size + 4] = [225.0, 193.0, 193.0];
    assert_eq!(
        drop_light_lip_texels(&mut t, &vec![false; size * size], size),
        0
    );
}

#[test]
fn own_colour_rises_from_the_edge_of_what_a_photo_saw() {
    // Seen: the columns left of 100; a lip band along the top rows keeps its own colour.
    for (size, reach) in [(256usize, 2usize), (1024, 8)] {
        let inside = vec![true; size * size];
        let visible: Vec<bool> = (0..size * size).map(|k| k % size < 100).collect();
        let lips: Vec<bool> = (0..size * size).map(|k| k / size < 10).collect();
        let f = edge_feather(&visible, &inside, Some(&lips), size);
        let at = |r: usize, c: usize| f[r * size + c];
        let row = 50;
        assert!(at(row, 99) > 0.0 && at(row, 99) < 0.51, "{}", at(row, 99));
        for c in 100 - reach..99 {
            assert!(at(row, c) >= at(row, c + 1), "not rising inwards at {c}");
        }
        assert_eq!(at(row, 100 - reach), 1.0);
        assert_eq!(at(row, 10), 1.0);
        assert_eq!(at(5, 99), 1.0, "a lip texel keeps its own colour");
    }
}

/// An open tube (radius 10 mm, from y = −20 to 20 mm, 12 sides, 9 bands): only the texels near
/// its lower rim are near the neck's cut, none near the upper rim or between.
#[test]
fn the_neck_cut_is_the_lowest_open_border() {
    let (sides, bands) = (12usize, 9usize);
    let mut positions = Vec::new();
    for j in 0..=bands {
        for i in 0..sides {
            let t = i as f32 / sides as f32 * std::f32::consts::TAU;
            let y = -20.0 + 40.0 * j as f32 / bands as f32;
            positions.push([10.0 * t.cos(), y, 10.0 * t.sin()]);
        }
    }
    let at = |i: usize, j: usize| (j * sides + i % sides) as u32;
    let mut indices = Vec::new();
    for j in 0..bands {
        for i in 0..sides {
            indices.extend([at(i, j), at(i, j + 1), at(i + 1, j)]);
            indices.extend([at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)]);
        }
    }
    // One texel at each triangle's centroid.
    let map: Vec<Option<(u32, [f32; 3])>> = (0..indices.len() / 3)
        .map(|t| Some((t as u32, [1.0 / 3.0; 3])))
        .collect();
    let near = project::near_neck_cut(&positions, &indices, &map, 4.0);
    for (t, &n) in near.iter().enumerate() {
        let band = t / (2 * sides);
        // The lowest band's centroids lie 1.5 and 3.0 mm above the lower rim, the next band's
        // 5.9 and 7.4 mm; the highest band's lie as near the upper rim.
        assert_eq!(n, band == 0, "triangle {t} in band {band}");
    }
}
