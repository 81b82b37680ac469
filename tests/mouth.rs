//! An open mouth reads as one: the dark area of the mouth grows with jaw_open (test clone, and
//! the default speaker when it is there).

mod common;
use common::dark_pixels;
use talkinghead::model::test_clone::write_test_clone;
use talkinghead::model::{default_speaker_dir, SpeakerClone};
use talkinghead::render::{AdapterChoice, FrameRenderer, GpuContext, View};

/// Dark mouth pixels at the three `jaw_open` values (the others at 0) must grow, by at least 15
/// from the first to the last.
fn check(clone: &SpeakerClone, who: &str, jaw_open: [f64; 3]) {
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).unwrap();
    // A background bright enough not to count as dark, and exactly representable.
    let mut r =
        FrameRenderer::with_context(ctx, clone, View::Front, (192, 192), [1.0, 1.0, 1.0, 1.0])
            .unwrap();
    let counts: Vec<usize> = jaw_open
        .iter()
        .map(|&a| dark_pixels(&r.frame(&[a, 0.0, 0.0, 0.0, 0.0, 0.0]), [255, 255, 255]))
        .collect();
    println!("{who}: dark mouth pixels at jaw_open {jaw_open:?}: {counts:?}");
    assert!(
        counts[0] < counts[1] && counts[1] < counts[2],
        "{who}: {counts:?}"
    );
    assert!(
        counts[2] >= counts[0] + 15,
        "{who}: the mouth hardly darkens: {counts:?}"
    );
}

#[test]
fn the_dark_mouth_grows_with_jaw_open() {
    let dir = std::env::temp_dir().join(format!("th-mouth-{}", std::process::id()));
    write_test_clone(&dir).unwrap();
    check(
        &SpeakerClone::load(&dir).unwrap(),
        "test clone",
        [0.0, 0.75, 1.5],
    );
    let _ = std::fs::remove_dir_all(&dir);
    if common::require_default_speaker() {
        // At 192×192 the default speaker's parted lips show its teeth more than the dark mouth
        // behind them, so it is checked further open, within its range (up to 4.67): 1, 6, 49
        // dark pixels at jaw_open 0, 2.25, 3.5 (and 1, 0, 25 at 0, 1.5, 3, once its session's
        // lips met along the whole seam).
        check(
            &SpeakerClone::load(&default_speaker_dir()).unwrap(),
            "default speaker",
            [0.0, 2.25, 3.5],
        );
    }
}
