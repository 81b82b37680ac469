//! The appearance model on a generated session: the photos warped through the *true* meshes of
//! each configuration must reproduce the true shape-free textures (`truth/textures/NNNN.png`) on
//! visible texels, up to the renderer's lighting, which the photos carry and the textures do not.
//!
//! What is compared: the photo is `srgb(L(x) · linear(albedo) + specular + rim)` with a
//! lighting `L` that varies smoothly over the face. Dividing the warped texture by the truth in
//! linear light leaves that lighting field; it is estimated per configuration and channel as a
//! smooth field (a wide box blur of the ratio over visible texels) and divided out, and what
//! remains is compared with the truth in 8-bit units. A misregistered warp leaves the truth's
//! high-frequency detail (lip border, bumps) in the residual, which the smooth field cannot
//! absorb; a correct one leaves only the specular highlights and the sampling blur.
//!
//! `TH_APPEARANCE_SESSION=DIR` runs it on an existing session (e.g. the stock f1 at full size)
//! instead of generating a reduced one, and prints the figures.

use std::path::{Path, PathBuf};

use image::RgbaImage;
use talkinghead::fit::appearance::{
    build_appearance, shape_free_texture, AppearanceInput, ConfigurationImage,
};
use talkinghead::model::raster::texel_map;
use talkinghead::model::{read_glb, MeshSet, Part};
use talkinghead::session::Session;
use talkinghead::synth::{generate, SynthSpec};
use talkinghead::Params;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The true mesh of every configuration (one morph target per label), all parts, in mm, where
/// the head stood when its photo was taken (its true head pose, in the lab's coordinates that
/// the camera is calibrated in).
fn true_meshes(dir: &Path, labels: &[String]) -> (MeshSet, Vec<Vec<Vec<[f64; 3]>>>) {
    let truth: talkinghead::session::truth::TruthFile =
        ron::from_str(&std::fs::read_to_string(dir.join("truth/truth.ron")).unwrap()).unwrap();
    let set = read_glb(&dir.join("truth/configurations.glb")).unwrap();
    let per_config = labels
        .iter()
        .enumerate()
        .map(|(c, label)| {
            set.parts
                .iter()
                .map(|p| {
                    let t = &p.targets[c];
                    assert_eq!(&t.name, label);
                    p.positions
                        .iter()
                        .zip(&t.deltas)
                        .map(|(q, d)| {
                            truth.configurations[c].to_lab([0, 1, 2].map(|k| (q[k] + d[k]) as f64))
                        })
                        .collect()
                })
                .collect()
        })
        .collect();
    (set, per_config)
}

fn true_params(dir: &Path) -> Vec<Params> {
    let csv = std::fs::read_to_string(dir.join("truth/params.csv")).unwrap();
    csv.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').skip(2).map(|x| x.parse().unwrap()).collect();
            std::array::from_fn(|k| v[k])
        })
        .collect()
}

fn lin(c: f32) -> f64 {
    let c = (c as f64 / 255.0).clamp(0.0, 1.0);
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn srgb(l: f64) -> f64 {
    let l = l.clamp(0.0, 1.0);
    255.0
        * if l <= 0.0031308 {
            12.92 * l
        } else {
            1.055 * l.powf(1.0 / 2.4) - 0.055
        }
}

struct Figures {
    /// RMS (8-bit) over visible texels after dividing out the fitted lighting.
    rms: f64,
    /// 90th percentile of the absolute error (8-bit).
    p90: f64,
    /// The same RMS with a single gain per channel instead of the lighting.
    rms_gain: f64,
    visible: usize,
}

/// Per texel, the unit normal of the true mesh (interpolated vertex normals).
fn texel_normals(
    indices: &[u32],
    positions: &[[f64; 3]],
    map: &[Option<(u32, [f32; 3])>],
) -> Vec<[f64; 3]> {
    let p32: Vec<[f32; 3]> = positions.iter().map(|p| p.map(|v| v as f32)).collect();
    let vn = Part::compute_normals(&p32, indices);
    map.iter()
        .map(|m| match m {
            Some((t, w)) => {
                let tri = &indices[3 * *t as usize..3 * *t as usize + 3];
                let mut n = [0.0; 3];
                for j in 0..3 {
                    for d in 0..3 {
                        n[d] += w[j] as f64 * vn[tri[j] as usize][d] as f64;
                    }
                }
                let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
                n.map(|v| v / l)
            }
            None => [0.0, 0.0, 1.0],
        })
        .collect()
}

/// Solves a small dense system by Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for i in 0..n {
        let p = (i..n)
            .max_by(|&x, &y| a[x][i].abs().total_cmp(&a[y][i].abs()))
            .unwrap();
        a.swap(i, p);
        b.swap(i, p);
        for r in i + 1..n {
            let f = a[r][i] / a[i][i];
            let pivot = a[i].clone();
            for (x, p) in a[r][i..].iter_mut().zip(&pivot[i..]) {
                *x -= f * p;
            }
            b[r] -= f * b[i];
        }
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        x[i] = (b[i] - (i + 1..n).map(|c| a[i][c] * x[c]).sum::<f64>()) / a[i][i];
    }
    x
}

/// The quadratic monomials of a normal: the lighting basis.
fn basis(n: [f64; 3]) -> [f64; 10] {
    let [x, y, z] = n;
    [1.0, x, y, z, x * x, y * y, z * z, x * y, y * z, z * x]
}

/// Compares a warped texture with the truth after dividing out a lighting `q(n)` (per channel, a
/// quadratic in the surface normal, fit in linear light over the visible texels).
fn compare(
    warped: &[[f32; 3]],
    visible: &[bool],
    normals: &[[f64; 3]],
    truth: &RgbaImage,
    size: usize,
) -> Figures {
    let t = image::imageops::resize(
        truth,
        size as u32,
        size as u32,
        image::imageops::FilterType::Triangle,
    );
    let raw = t.as_raw();
    let ks: Vec<usize> = (0..size * size).filter(|&k| visible[k]).collect();
    let mut errs = Vec::with_capacity(3 * ks.len());
    let mut e2_gain = 0.0;
    for ch in 0..3 {
        let tl = |k: usize| lin(raw[4 * k + ch] as f32);
        let wl = |k: usize| lin(warped[k][ch]);
        let mut a = vec![vec![0.0; 10]; 10];
        let mut b = vec![0.0; 10];
        for &k in &ks {
            let f = basis(normals[k]).map(|v| v * tl(k));
            for i in 0..10 {
                b[i] += f[i] * wl(k);
                for j in 0..10 {
                    a[i][j] += f[i] * f[j];
                }
            }
        }
        let q = solve(a, b);
        let gain = ks.iter().map(|&k| wl(k) * tl(k)).sum::<f64>()
            / ks.iter().map(|&k| tl(k) * tl(k)).sum::<f64>();
        for &k in &ks {
            let light: f64 = basis(normals[k]).iter().zip(&q).map(|(f, c)| f * c).sum();
            let truth8 = raw[4 * k + ch] as f64;
            errs.push(srgb(wl(k) / light.max(1e-3)) - truth8);
            e2_gain += (srgb(wl(k) / gain) - truth8).powi(2);
        }
    }
    let n = errs.len().max(1) as f64;
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let mut abs: Vec<f64> = errs.iter().map(|e| e.abs()).collect();
    abs.sort_by(f64::total_cmp);
    Figures {
        rms,
        p90: abs.get((0.9 * n) as usize).copied().unwrap_or(0.0),
        rms_gain: (e2_gain / n).sqrt(),
        visible: ks.len(),
    }
}

#[test]
fn photos_warped_through_the_true_meshes_give_the_true_textures() {
    let (dir, generated) = match std::env::var_os("TH_APPEARANCE_SESSION") {
        Some(d) => (PathBuf::from(d), false),
        None => {
            let d = std::env::temp_dir().join(format!("th-appearance-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&d);
            let path = repo().join("assets/synth/f1.ron");
            let mut spec = SynthSpec::load(&path).unwrap();
            spec.corpus = Some(
                [
                    "neutral", "a", "i", "u", "o", "e", "y", "p_a", "f_i", "m_u", "l_a",
                ]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            );
            spec.appearance.texture_size = 256;
            spec.appearance.photo_size = (320, 320);
            generate(
                &spec,
                Path::new("f1.ron"),
                &repo().join("assets/generic"),
                &d,
                &mut |_, _, _| {},
            )
            .unwrap();
            (d, true)
        }
    };
    let session = Session::load(&dir.join("session.ron")).unwrap();
    let camera = session.camera.clone().expect("a session with photos");
    let labels: Vec<String> = session
        .configurations
        .iter()
        .map(|c| c.label.clone())
        .collect();
    let (neutral, meshes) = true_meshes(&dir, &labels);
    let params = true_params(&dir);
    let si = neutral.parts.iter().position(|p| p.name == "skin").unwrap();
    let skin = &neutral.parts[si];
    let occluders: Vec<(&[u32], usize)> = neutral
        .parts
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != si)
        .map(|(i, p)| (p.indices.as_slice(), i))
        .collect();
    let photos: Vec<RgbaImage> = session
        .configurations
        .iter()
        .map(|c| {
            image::open(dir.join(c.texture.as_ref().unwrap()))
                .unwrap()
                .to_rgba8()
        })
        .collect();
    let size = 256;
    let configurations: Vec<ConfigurationImage> = (0..labels.len())
        .map(|c| ConfigurationImage {
            label: &labels[c],
            params: params[c],
            skin_positions: &meshes[c][si],
            other_positions: occluders
                .iter()
                .map(|(_, i)| meshes[c][*i].as_slice())
                .collect(),
            image: &photos[c],
        })
        .collect();
    let map = texel_map(skin, size);
    let mut worst: f64 = 0.0;
    let mut total = 0.0;
    for (c, config) in configurations.iter().enumerate() {
        let sf = shape_free_texture(skin, &occluders, config, Some(&camera), &map, size).unwrap();
        let truth = image::open(dir.join(format!("truth/textures/{c:04}.png")))
            .unwrap()
            .to_rgba8();
        let normals = texel_normals(&skin.indices, &meshes[c][si], &map);
        let f = compare(&sf.rgb, &sf.visible, &normals, &truth, size);
        // The same photo warped through the skin moved 1.5 mm to the side: a misregistration.
        let moved: Vec<[f64; 3]> = meshes[c][si]
            .iter()
            .map(|p| [p[0] + 1.5, p[1], p[2]])
            .collect();
        let off = ConfigurationImage {
            skin_positions: &moved,
            other_positions: config.other_positions.clone(),
            ..*config
        };
        let sf_off = shape_free_texture(skin, &occluders, &off, Some(&camera), &map, size).unwrap();
        let f_off = compare(&sf_off.rgb, &sf_off.visible, &normals, &truth, size);
        let inside = map.iter().filter(|m| m.is_some()).count() as f64;
        eprintln!(
            "{:>8}: visible {:.3}, rms {:.2} p90 {:.2} (single gain {:.2}); moved 1.5 mm: rms {:.2}",
            labels[c],
            f.visible as f64 / inside,
            f.rms,
            f.p90,
            f.rms_gain,
            f_off.rms
        );
        if c == 0 {
            // Registration to a fraction of a pixel: a half-millimetre shift (two thirds of a
            // photo pixel) either way along x or y must not fit better than the true meshes.
            // Within a quarter of a millimetre the error is flat to 1 % and noisy (texture
            // resampling): with the head moved in the photos, 0.15 mm to one side measured 2.996
            // against 3.041 and 0.10 mm 3.038, so smaller shifts do not tell.
            for (dx, dy) in [(0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (0.0, -0.5)] {
                let moved: Vec<[f64; 3]> = meshes[c][si]
                    .iter()
                    .map(|p| [p[0] + dx, p[1] + dy, p[2]])
                    .collect();
                let off = ConfigurationImage {
                    skin_positions: &moved,
                    other_positions: config.other_positions.clone(),
                    ..*config
                };
                let sf =
                    shape_free_texture(skin, &occluders, &off, Some(&camera), &map, size).unwrap();
                let g = compare(&sf.rgb, &sf.visible, &normals, &truth, size);
                eprintln!(
                    "  shifted ({dx}, {dy}) mm: rms {:.3} vs {:.3}",
                    g.rms, f.rms
                );
                assert!(g.rms > f.rms, "shift ({dx}, {dy}): {} ≤ {}", g.rms, f.rms);
            }
        }
        assert!(
            // The front camera sees about a sixth of the whole-head UV layout once grazing
            // texels and those next to a silhouette are left out (0.177 measured on the neutral).
            f.visible as f64 / inside > 0.12,
            "{}: only {} texels seen",
            labels[c],
            f.visible
        );
        // Silhouette texels, where a misregistration shows most, are left out, so a 1.5 mm
        // shift costs less than it would on every texel (3.37 against 5.46 on the neutral).
        assert!(
            f.rms < 0.75 * f_off.rms,
            "{}: {} vs misregistered {}",
            labels[c],
            f.rms,
            f_off.rms
        );
        worst = worst.max(f.rms);
        total += f.rms;
    }
    eprintln!(
        "mean rms {:.2}, worst {:.2}",
        total / labels.len() as f64,
        worst
    );
    assert!(worst < 13.0, "worst configuration {worst:.2} (8-bit units)");

    let lips = image::open(repo().join("assets/generic/masks/lips.png"))
        .unwrap()
        .to_luma8();
    let model = build_appearance(
        &AppearanceInput {
            skin,
            occluders: occluders.clone(),
            configurations,
            camera: Some(&camera),
            texture_size: size as u32,
            lip_mask: Some(&lips),
            remove_lighting: true,
            inside_mouth: None,
        },
        &mut |_, _| {},
    )
    .unwrap();
    let r = &model.report;
    eprintln!(
        "linear {:.2} (lips {:.2?}), blend {:.2} (lips {:.2?}), {:.2} s; B = {:?}",
        r.linear_rms, r.linear_lips_rms, r.blend_rms, r.blend_lips_rms, r.seconds, model.blend
    );
    // The weights the true speaker's B gives (the photos were rendered with them).
    let true_file =
        talkinghead::model::clone::read_speaker_file(&dir.join("truth/clone/speaker.ron")).unwrap();
    let (mut dw, mut sum): (f64, f64) = (0.0, 0.0);
    for (c, line) in r.configurations.iter().enumerate() {
        let want = talkinghead::model::clone::texture_weights(&true_file.texture_blend, &params[c]);
        for (w, t) in line.weights.iter().zip(&want) {
            dw = dw.max((w - t).abs());
            sum += (w - t).abs();
        }
    }
    let mean = sum / (3 * r.configurations.len()) as f64;
    eprintln!("weights against the true B's: mean |difference| {mean:.3}, largest {dw:.3}");
    // Measured 0.034 (reduced session) and 0.044 (stock f1): the photos' lighting changes with
    // the shape too, which the fitted blend partly absorbs, so B is not the true one exactly.
    assert!(
        mean < 0.1,
        "the blend's weights are {mean:.3} from the true ones on average"
    );
    // No black texel anywhere in the output textures (hidden and off-island texels filled).
    for img in model.textures.all() {
        assert!(img
            .pixels()
            .all(|p| p[0] as u32 + p[1] as u32 + p[2] as u32 > 30));
    }
    if generated {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
