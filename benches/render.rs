//! Rendering speed: frames per second offscreen (render + readback) at 640×480, 512² and
//! 1280×720, one frame at a time and pipelined, each with its time per stage (FXAA, the default;
//! `TH_BENCH_AA=msaa4,off` adds those cases), by the default renderer (the CPU renderer on a
//! software GPU, the GPU's passes on a real one: the plain case names) and by the other one
//! (named `gpu` or `cpu` after the size); the
//! deformation pass alone for the clone and for the clone subdivided on the CPU (4× and 16× the
//! triangles), and the time from process start to the first frame of `talkinghead frame`.
//!
//! The clone is the default speaker when `assets/speakers/default` exists, else the synthetic
//! test clone. `TALKINGHEAD_ADAPTER=cpu` (scripts/env.sh) picks lavapipe.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use talkinghead::model::test_clone::write_test_clone;
use talkinghead::model::{default_speaker_dir, MeshSet, Part, SpeakerClone};
use talkinghead::render::blend::TextureBlend;
use talkinghead::render::offscreen::StageTimes;
use talkinghead::render::{
    Antialias, DeformData, FrameRenderer, GpuContext, GpuDeform, Raster, View,
};

fn clone() -> SpeakerClone {
    let dir = default_speaker_dir();
    if dir.join("speaker.ron").is_file() {
        eprintln!("bench clone: the default speaker ({})", dir.display());
        return SpeakerClone::load(&dir).expect("the default speaker loads");
    }
    let dir = std::env::temp_dir().join(format!("th-bench-clone-{}", std::process::id()));
    write_test_clone(&dir).expect("write the test clone");
    eprintln!("bench clone: the synthetic test clone (no default speaker yet)");
    SpeakerClone::load(&dir).expect("the test clone loads")
}

/// Splits every triangle into four at its edge midpoints (attributes and targets interpolated).
fn subdivide(part: &Part) -> Part {
    let mut out = part.clone();
    out.normals.clear();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
    let avg3 = |a: [f32; 3], b: [f32; 3]| {
        [
            (a[0] + b[0]) / 2.0,
            (a[1] + b[1]) / 2.0,
            (a[2] + b[2]) / 2.0,
        ]
    };
    let mut indices = Vec::with_capacity(part.indices.len() * 4);
    for t in part.indices.chunks_exact(3) {
        let mut m = [0u32; 3];
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            let key = (a.min(b), a.max(b));
            m[e] = *mid.entry(key).or_insert_with(|| {
                let (a, b) = (a as usize, b as usize);
                out.positions.push(avg3(out.positions[a], out.positions[b]));
                if !out.uvs.is_empty() {
                    let (ua, ub) = (out.uvs[a], out.uvs[b]);
                    out.uvs.push([(ua[0] + ub[0]) / 2.0, (ua[1] + ub[1]) / 2.0]);
                }
                for target in &mut out.targets {
                    let d = avg3(target.deltas[a], target.deltas[b]);
                    target.deltas.push(d);
                }
                (out.positions.len() - 1) as u32
            });
        }
        indices.extend([
            t[0], m[0], m[2], m[0], t[1], m[1], m[2], m[1], t[2], m[0], m[1], m[2],
        ]);
    }
    out.indices = indices;
    out
}

fn subdivided(mesh: &MeshSet, levels: usize) -> MeshSet {
    let mut m = mesh.clone();
    for _ in 0..levels {
        m.parts = m.parts.iter().map(subdivide).collect();
    }
    m
}

fn params_at(i: u64) -> [f64; 6] {
    let t = i as f64 * 0.04;
    [
        1.2 * (t * 3.0).sin().abs(),
        0.3 * t.sin(),
        (t * 1.3).sin(),
        (t * 2.1).cos(),
        0.5 * (t * 0.7).sin(),
        0.8 * (t * 0.5).sin(),
    ]
}

/// The sizes of the offscreen cases: `TH_BENCH_SIZES=640x480,1280x720` narrows them.
fn sizes() -> Vec<(u32, u32)> {
    let all = vec![(640, 480), (512, 512), (1280, 720)];
    let Ok(list) = std::env::var("TH_BENCH_SIZES") else {
        return all;
    };
    list.split(',')
        .filter_map(|s| {
            let (w, h) = s.trim().split_once('x')?;
            Some((w.parse().ok()?, h.parse().ok()?))
        })
        .collect()
}

/// The antialiasing of the offscreen cases: the default (FXAA), and the others named in
/// `TH_BENCH_AA` (`TH_BENCH_AA=msaa4,off`), each a case of its own at every size.
fn antialiasing() -> Vec<Antialias> {
    let mut list = vec![Antialias::Fxaa];
    for name in std::env::var("TH_BENCH_AA").unwrap_or_default().split(',') {
        if let Ok(aa) = <Antialias as clap::ValueEnum>::from_str(name.trim(), true) {
            if !list.contains(&aa) {
                list.push(aa);
            }
        }
    }
    list
}

/// Prints where a case's time went, per frame.
fn report_stages(label: &str, r: &FrameRenderer, since: StageTimes) {
    println!(
        "stages {label}: {}",
        r.stage_times().since(&since).per_frame_ms()
    );
}

fn bench_frames(c: &mut Criterion) {
    let clone = clone();
    let mut group = c.benchmark_group("offscreen frame (render + readback)");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(4));
    // The default renderer (the CPU one on a software GPU), then the other one, named.
    let cases = sizes().into_iter().flat_map(|s| {
        antialiasing().into_iter().flat_map(move |aa| {
            [
                (s, aa, Raster::Auto),
                (s, aa, Raster::Gpu),
                (s, aa, Raster::Cpu),
            ]
        })
    });
    for ((w, h), aa, raster) in cases {
        let ctx = GpuContext::new_headless().unwrap();
        let resolved = Raster::Auto.resolve(&ctx);
        if raster == resolved {
            // Auto has run it under the plain name.
            continue;
        }
        let bg = [0.05, 0.05, 0.06, 1.0];
        let mut r =
            FrameRenderer::with_raster(ctx, &clone, None, View::Front, (w, h), bg, raster).unwrap();
        r.set_antialias(aa);
        eprintln!(
            "adapter: {}; renderer: {}",
            r.ctx.adapter_description(),
            r.raster().name()
        );
        if r.raster() == Raster::Gpu {
            let (tiles, texels) = r.gpu().blend_extent();
            eprintln!("texture blend: {tiles} tiles, {texels} texels over all mip levels");
        }
        // The default keeps the plain size as its name.
        let mut name = match aa {
            Antialias::Fxaa => format!("{w}x{h}"),
            Antialias::Msaa4 => format!("{w}x{h} msaa4"),
            Antialias::Off => format!("{w}x{h} no antialiasing"),
        };
        if raster != Raster::Auto {
            name = format!("{name} {}", raster.name());
        }
        let mut i = 0;
        // One frame at a time: draw, wait, read back.
        let since = r.stage_times();
        group.bench_function(name.clone(), |b| {
            b.iter(|| {
                i += 1;
                r.frame(&params_at(i))
            })
        });
        report_stages(&name, &r, since);
        // Pipelined: frame k+1 is drawn while frame k is read back (each iteration pushes one
        // frame and takes the oldest one out).
        let since = r.stage_times();
        group.bench_function(format!("{name} pipelined"), |b| {
            b.iter(|| {
                i += 1;
                r.push(&params_at(i))
            })
        });
        while r.pop().is_some() {}
        report_stages(&format!("{name} pipelined"), &r, since);
    }
    group.finish();
}

fn bench_deform(c: &mut Criterion) {
    let clone = clone();
    let ctx = GpuContext::new_headless().unwrap();
    let mut group = c.benchmark_group("deformation pass");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(3));
    for levels in [0, 1, 2] {
        let mesh = subdivided(&clone.mesh, levels);
        let data = DeformData::from_mesh(&mesh);
        let tris = data.indices.len() / 3;
        let gpu = GpuDeform::new(&ctx.device, &data);
        let label = format!("{} vertices, {tris} triangles", data.vertex_count());
        let mut i = 0;
        group.bench_function(label, |b| {
            b.iter(|| {
                i += 1;
                gpu.set_params(&ctx.queue, &params_at(i));
                let mut encoder = ctx.device.create_command_encoder(&Default::default());
                gpu.encode(&mut encoder);
                ctx.queue.submit([encoder.finish()]);
                ctx.device
                    .poll(wgpu::PollType::wait_indefinitely())
                    .unwrap();
            })
        });
    }
    group.finish();
}

/// Wall time of `talkinghead frame -o x.png` (process start to PNG written), a few runs.
fn bench_first_frame(_c: &mut Criterion) {
    let speaker = clone().dir;
    let out = std::env::temp_dir().join(format!("th-bench-first-{}.png", std::process::id()));
    let mut times = Vec::new();
    for _ in 0..5 {
        let t0 = Instant::now();
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_talkinghead"))
            .args(["frame", "--size", "512x512", "--speaker"])
            .arg(&speaker)
            .arg("-o")
            .arg(&out)
            .status()
            .unwrap();
        times.push(t0.elapsed().as_secs_f64());
        if !status.success() {
            eprintln!("talkinghead frame failed; no start-up time");
            return;
        }
    }
    times.sort_by(f64::total_cmp);
    println!(
        "process start to first frame (talkinghead frame, 512x512 PNG written): median {:.3} s, min {:.3} s, max {:.3} s over {} runs",
        times[times.len() / 2],
        times[0],
        times[times.len() - 1],
        times.len()
    );
    let _ = std::fs::remove_file(out);
}

/// The texture blend alone (CPU), with its upload, for weights that change every frame.
fn bench_blend(c: &mut Criterion) {
    let clone = clone();
    let ctx = GpuContext::new_headless().unwrap();
    let triangles = talkinghead::render::scene::textured_triangles(&clone);
    let mut blend = TextureBlend::new(&ctx.device, &ctx.queue, &clone.textures, &triangles);
    let (tiles, texels) = blend.extent();
    let mut group = c.benchmark_group("texture blend");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(3));
    let mut i = 0;
    group.bench_function(format!("{tiles} tiles, {texels} texels, uploaded"), |b| {
        b.iter(|| {
            i += 1;
            let t = i as f32 * 0.04;
            blend.update(&ctx.queue, [t.sin().abs(), (1.3 * t).cos().abs(), 0.5]);
            ctx.queue.submit([]);
            ctx.device
                .poll(wgpu::PollType::wait_indefinitely())
                .unwrap();
        })
    });
    group.finish();
    let (t, x) = blend.blended();
    println!(
        "texture blend: {:.0} tiles, {:.0} texels blended per update on average over {i} updates",
        t as f64 / i as f64,
        x as f64 / i as f64
    );
}

criterion_group!(
    benches,
    bench_frames,
    bench_deform,
    bench_blend,
    bench_first_frame
);
criterion_main!(benches);
