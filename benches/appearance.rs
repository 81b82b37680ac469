//! The appearance model of a 50-configuration session (the stock f1: 480×480 photos, the true
//! meshes and parameters as stand-ins for the matched ones): shape-free textures, linear model
//! and blend at 256² and 512² texels. Generates the session once (lavapipe: `source
//! scripts/env.sh`) unless `TH_BENCH_SESSION=DIR` names one.
//!
//! cargo bench --bench appearance -- --quick

use std::path::Path;

mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use image::RgbaImage;
use talkinghead::fit::appearance::{build_appearance, AppearanceInput, ConfigurationImage};
use talkinghead::model::read_glb;
use talkinghead::session::Session;
use talkinghead::Params;

fn bench(c: &mut Criterion) {
    let dir = common::stock_session();
    let session = Session::load(&dir.join("session.ron")).unwrap();
    let camera = session.camera.clone().unwrap();
    let truth = read_glb(&dir.join("truth/configurations.glb")).unwrap();
    let si = truth.parts.iter().position(|p| p.name == "skin").unwrap();
    let positions: Vec<Vec<Vec<[f64; 3]>>> = (0..session.configurations.len())
        .map(|c| {
            truth
                .parts
                .iter()
                .map(|p| {
                    p.positions
                        .iter()
                        .zip(&p.targets[c].deltas)
                        .map(|(q, d)| [0, 1, 2].map(|k| (q[k] + d[k]) as f64))
                        .collect()
                })
                .collect()
        })
        .collect();
    let csv = std::fs::read_to_string(dir.join("truth/params.csv")).unwrap();
    let params: Vec<Params> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').skip(2).map(|x| x.parse().unwrap()).collect();
            std::array::from_fn(|k| v[k])
        })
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
    let lips =
        image::open(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/generic/masks/lips.png"))
            .unwrap()
            .to_luma8();
    let others: Vec<usize> = (0..truth.parts.len()).filter(|&i| i != si).collect();
    let input = |size: u32| AppearanceInput {
        skin: &truth.parts[si],
        occluders: others
            .iter()
            .map(|&i| (truth.parts[i].indices.as_slice(), i))
            .collect(),
        configurations: session
            .configurations
            .iter()
            .enumerate()
            .map(|(c, conf)| ConfigurationImage {
                label: &conf.label,
                params: params[c],
                skin_positions: &positions[c][si],
                other_positions: others.iter().map(|&i| positions[c][i].as_slice()).collect(),
                image: &photos[c],
            })
            .collect(),
        camera: Some(&camera),
        texture_size: size,
        lip_mask: Some(&lips),
        remove_lighting: true,
        inside_mouth: None,
    };
    let mut g = c.benchmark_group("appearance");
    g.sample_size(10);
    for size in [256u32, 512] {
        let inp = input(size);
        let r = build_appearance(&inp, &mut |_, _| {}).unwrap().report;
        eprintln!(
            "{size}²: {} configurations, linear {:.2} (lips {:.2?}), blend {:.2} (lips {:.2?}), {:.2} s",
            r.configurations.len(),
            r.linear_rms,
            r.linear_lips_rms,
            r.blend_rms,
            r.blend_lips_rms,
            r.seconds
        );
        g.bench_function(format!("50_configurations_{size}"), |b| {
            b.iter(|| build_appearance(&inp, &mut |_, _| {}).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
