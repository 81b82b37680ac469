//! Image quality of the antialiasing: frames of the default speaker without antialiasing, with
//! FXAA (the default) and with 4× MSAA, each compared by FLIP with a supersampled reference (the
//! same frame rendered at twice the width and height with 4× MSAA, then averaged over 2×2 pixels
//! in linear light: 16 samples a pixel).
//!
//! FLIP is pooled twice: over the whole frame, where the texture's finer mip level in the
//! reference dominates, and over the edge pixels (those where 4× MSAA changes the unsmoothed
//! frame), where the antialiasing shows. Every case prints all six figures.

mod common;

use image::RgbaImage;
use talkinghead::channels::Pose;
use talkinghead::model::{default_speaker_dir, SpeakerClone};
use talkinghead::params::Params;
use talkinghead::render::{AdapterChoice, Antialias, FrameRenderer, GpuContext, Raster, View};

const SIZE: (u32, u32) = (640, 480);
const BACKGROUND: [f32; 4] = [0.05, 0.05, 0.06, 1.0];

/// On the edge pixels, FXAA removes at least this share of the unsmoothed frame's FLIP above
/// MSAA's.
const FXAA_EDGE_GAIN: f32 = 0.2;
/// Over the whole frame FXAA's FLIP stays within this factor of MSAA's.
const FXAA_OVER_MSAA: f32 = 1.3;

fn renderer(clone: &SpeakerClone, view: View, size: (u32, u32), aa: Antialias) -> FrameRenderer {
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).expect("a software adapter (lavapipe)");
    let mut r =
        FrameRenderer::with_raster(ctx, clone, None, view, size, BACKGROUND, Raster::Gpu).unwrap();
    r.set_antialias(aa);
    r
}

/// FLIP of `test` against `reference`: the mean over the frame and over the `edges`.
fn flip_means(reference: &RgbaImage, test: &RgbaImage, edges: &[bool]) -> (f32, f32) {
    let rgb = |img: &RgbaImage| {
        let data = image::DynamicImage::ImageRgba8(img.clone()).into_rgb8();
        nv_flip::FlipImageRgb8::with_data(img.width(), img.height(), &data)
    };
    let error = nv_flip::flip(
        rgb(reference),
        rgb(test),
        nv_flip::DEFAULT_PIXELS_PER_DEGREE,
    );
    let values = error.to_vec();
    let (sum, count) = values
        .iter()
        .zip(edges)
        .filter(|(_, &e)| e)
        .fold((0.0, 0), |(s, n), (v, _)| (s + v, n + 1));
    let mean = values.iter().sum::<f32>() / values.len() as f32;
    (mean, sum / count.max(1) as f32)
}

/// Pixels where two renders of the same frame differ by more than two levels in a channel.
fn differing(a: &RgbaImage, b: &RgbaImage) -> Vec<bool> {
    a.pixels()
        .zip(b.pixels())
        .map(|(p, q)| (0..3).any(|c| p.0[c].abs_diff(q.0[c]) > 2))
        .collect()
}

#[test]
fn fxaa_stays_close_to_a_supersampled_reference() {
    let clone = SpeakerClone::load(&default_speaker_dir()).unwrap();
    let cases: [(&str, View, Params); 3] = [
        ("front, [a]", View::Front, [1.5, 0.0, 0.0, 1.2, 0.0, 0.0]),
        ("three-quarter, rest", View::ThreeQuarter, [0.0; 6]),
        (
            "profile, [u]",
            View::Profile,
            [0.3, 0.0, 1.5, -0.8, 0.0, 0.0],
        ),
    ];
    let mut failures = Vec::new();
    for (name, view, params) in cases {
        let big = (2 * SIZE.0, 2 * SIZE.1);
        let reference =
            common::downsample(&renderer(&clone, view, big, Antialias::Msaa4).frame(&params));
        let render = |aa| renderer(&clone, view, SIZE, aa).frame(&params);
        let (off, fxaa, msaa) = (
            render(Antialias::Off),
            render(Antialias::Fxaa),
            render(Antialias::Msaa4),
        );
        let edges = differing(&off, &msaa);
        let count = edges.iter().filter(|&&e| e).count();
        let (o, oe) = flip_means(&reference, &off, &edges);
        let (f, fe) = flip_means(&reference, &fxaa, &edges);
        let (m, me) = flip_means(&reference, &msaa, &edges);
        println!(
            "{name}: FLIP mean against the reference, frame / {count} edge pixels: \
             none {o:.4} / {oe:.4}, FXAA {f:.4} / {fe:.4}, MSAA 4x {m:.4} / {me:.4}"
        );
        if fe > oe - FXAA_EDGE_GAIN * (oe - me) || f > FXAA_OVER_MSAA * m {
            failures.push(format!(
                "{name}: FXAA {f:.4} / {fe:.4}, none {o:.4} / {oe:.4}, MSAA {m:.4} / {me:.4}"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// FXAA runs only in the bands of rows and columns the head can reach; elsewhere the target is
/// cleared to the background. The frame must be the same, pixel for pixel, as FXAA over the
/// whole target: at the parameters' extremes, with the head turned, the eyes closed and turned.
#[test]
fn fxaa_in_the_head_bands_equals_fxaa_everywhere() {
    let clone = SpeakerClone::load(&default_speaker_dir()).unwrap();
    let units = talkinghead::utterance::face_units(&clone).ok();
    let ctx = || GpuContext::with_choice(AdapterChoice::Cpu).expect("a software adapter");
    let cases: [(View, Params, Pose); 4] = [
        (View::Front, [3.0, 0.0, 2.0, 2.5, 0.0, 0.0], Pose::REST),
        (View::Profile, [-1.0, 2.0, -2.0, -1.0, 2.0, 1.0], Pose::REST),
        (
            View::ThreeQuarter,
            [1.5, -1.0, 1.0, 1.0, -1.0, -1.0],
            Pose {
                head_deg: [8.0, -12.0, 5.0],
                ..Pose::REST
            },
        ),
        (
            View::Front,
            [0.5; 6],
            Pose {
                blink: [1.0, 0.6],
                gaze_deg: [15.0, -10.0],
                head_deg: [-6.0, 10.0, -4.0],
            },
        ),
    ];
    for (k, (view, params, pose)) in cases.into_iter().enumerate() {
        let mut r = FrameRenderer::with_raster(
            ctx(),
            &clone,
            units.as_ref(),
            view,
            SIZE,
            BACKGROUND,
            Raster::Gpu,
        )
        .unwrap();
        let banded = r.frame_posed(&params, &pose);
        r.gpu().set_fxaa_whole_target(true);
        let whole = r.frame_posed(&params, &pose);
        let differing = banded
            .pixels()
            .zip(whole.pixels())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differing, 0, "case {k}: {differing} pixels differ");
    }
}
