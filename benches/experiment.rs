//! Frames per second of stimulus making at 640×480 and 1280×720: encoding alone (ffmpeg, one
//! thread, from frames already in memory), and rendered + encoded with the real renderer on the
//! default speaker. Throughput is in frames; at 50 fps, 50 frames/s is real time.
//!
//! cargo bench --bench experiment -- --quick

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use image::{Rgba, RgbaImage};
use talkinghead::experiment::stimulus::{render_stimulus, Conditions, Output};
use talkinghead::experiment::{ExperimentError, Fps, FrameSource, ParamSource};
use talkinghead::Params;

const FRAMES: u64 = 50;

/// Prepared frames replayed in turn: isolates the encoder's cost.
struct Replay {
    frames: Vec<RgbaImage>,
    k: usize,
}

impl FrameSource for Replay {
    fn size(&self) -> (u32, u32) {
        self.frames[0].dimensions()
    }
    fn frame(&mut self, _: &Params) -> Result<RgbaImage, ExperimentError> {
        self.k = (self.k + 1) % self.frames.len();
        Ok(self.frames[self.k].clone())
    }
}

struct Second;

impl ParamSource for Second {
    fn at(&self, t: f64) -> Params {
        [(t * 12.0).sin(), 0.0, 0.3 * (t * 7.0).sin(), 0.0, 0.0, 0.0]
    }
    fn duration(&self) -> f64 {
        1.0
    }
}

fn moving_frames(w: u32, h: u32) -> Vec<RgbaImage> {
    (0..10)
        .map(|i| {
            RgbaImage::from_fn(w, h, |x, y| {
                let d =
                    ((x as i64 - w as i64 / 2).pow(2) + (y as i64 - h as i64 / 2).pow(2)) as f64;
                let v = (128.0 + 100.0 * (d.sqrt() / 20.0 + i as f64 * 0.3).sin()) as u8;
                Rgba([v, v / 2, 255 - v, 255])
            })
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("th-bench-exp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut g = c.benchmark_group("experiment");
    g.sample_size(10);
    g.throughput(Throughput::Elements(FRAMES));
    for (w, h) in [(640u32, 480u32), (1280, 720)] {
        let mut src = Replay {
            frames: moving_frames(w, h),
            k: 0,
        };
        let out = Output::Mp4(dir.join(format!("enc-{w}x{h}.mp4")));
        g.bench_function(format!("encode {w}x{h}"), |b| {
            b.iter(|| {
                render_stimulus(
                    &mut src,
                    &Second,
                    None,
                    Fps::new(FRAMES as u32),
                    &Conditions {
                        modality: talkinghead::experiment::stimuli::Modality::VideoOnly,
                        ..Conditions::default()
                    },
                    &out,
                    &mut |_| {},
                )
                .unwrap()
            })
        });
    }
    // The real renderer on the default speaker (lavapipe here), rendered and encoded.
    let clone = talkinghead::model::resolve_speaker(None)
        .ok()
        .and_then(|d| talkinghead::model::clone::SpeakerClone::load(&d).ok());
    if let Some(clone) = clone {
        for (w, h) in [(640u32, 480u32), (1280, 720)] {
            let Ok(mut src) = talkinghead::experiment::backend::GpuSource::new(
                clone.clone(),
                talkinghead::render::View::Front,
                (w, h),
                talkinghead::experiment::stimuli::DEFAULT_BACKGROUND,
            ) else {
                eprintln!("no GPU adapter: skipping render+encode");
                break;
            };
            let out = Output::Mp4(dir.join(format!("real-{w}x{h}.mp4")));
            g.bench_function(format!("render+encode {w}x{h}"), |b| {
                b.iter(|| {
                    render_stimulus(
                        &mut src,
                        &Second,
                        None,
                        Fps::new(FRAMES as u32),
                        &Conditions {
                            modality: talkinghead::experiment::stimuli::Modality::VideoOnly,
                            ..Conditions::default()
                        },
                        &out,
                        &mut |_| {},
                    )
                    .unwrap()
                })
            });
        }
    }
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
