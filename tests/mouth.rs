//! An open mouth reads as one: the dark area of the mouth grows with jaw_open (test clone, and
//! the default speaker when it is there).

mod common;
use common::dark_pixels;
use talkinghead::model::test_clone::write_test_clone;
use talkinghead::model::{default_speaker_dir, SpeakerClone};
use talkinghead::render::{AdapterChoice, FrameRenderer, GpuContext, View};

fn check(clone: &SpeakerClone, who: &str) {
    let ctx = GpuContext::with_choice(AdapterChoice::Cpu).unwrap();
    // A background bright enough not to count as dark, and exactly representable.
    let mut r =
        FrameRenderer::with_context(ctx, clone, View::Front, (192, 192), [1.0, 1.0, 1.0, 1.0])
            .unwrap();
    let counts: Vec<usize> = [0.0, 0.75, 1.5]
        .iter()
        .map(|&a| dark_pixels(&r.frame(&[a, 0.0, 0.0, 0.0, 0.0, 0.0]), [255, 255, 255]))
        .collect();
    println!("{who}: dark mouth pixels at jaw_open 0, 0.75, 1.5: {counts:?}");
    assert!(
        counts[0] < counts[1] && counts[1] < counts[2],
        "{who}: {counts:?}"
    );
    // At 192×192 the default speaker's mouth at jaw_open 1.5 is a slit with dark corners: 21
    // dark pixels with the textures that kept the photos' shading, 19 once the lighting is taken
    // out of them (the frames look the same; the face's median luminance, against which dark
    // is measured, moved). The test clone opens far wider.
    assert!(
        counts[2] >= counts[0] + 15,
        "{who}: the mouth hardly darkens: {counts:?}"
    );
}

#[test]
fn the_dark_mouth_grows_with_jaw_open() {
    let dir = std::env::temp_dir().join(format!("th-mouth-{}", std::process::id()));
    write_test_clone(&dir).unwrap();
    check(&SpeakerClone::load(&dir).unwrap(), "test clone");
    let _ = std::fs::remove_dir_all(&dir);
    if common::require_default_speaker() {
        check(
            &SpeakerClone::load(&default_speaker_dir()).unwrap(),
            "default speaker",
        );
    }
}
