//! Loading a speaker clone: the synthetic test clone loads, and every kind of bad input gets an
//! error naming the file and what was expected.

use std::path::{Path, PathBuf};

use talkinghead::model::test_clone::{test_clone_mesh, write_test_clone};
use talkinghead::model::{write_glb, CloneError, SpeakerClone};

/// A fresh directory holding the test clone.
fn fresh_clone(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("th-clone-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    write_test_clone(&dir).unwrap();
    dir
}

fn load_err(dir: &Path) -> (CloneError, String) {
    let e = SpeakerClone::load(dir).expect_err("this clone is broken and must not load");
    let msg = e.to_string();
    (e, msg)
}

#[test]
fn test_clone_loads() {
    let dir = fresh_clone("ok");
    let clone = SpeakerClone::load(&dir).unwrap();
    assert_eq!(clone.skin().targets.len(), 6);
    assert_eq!(clone.textures.neutral.dimensions(), (64, 64));
    clone.check_range(&[0.0; 6]).unwrap();
    let e = clone
        .check_range(&[0.0, 0.0, 3.5, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(
        matches!(
            e,
            CloneError::OutOfRange {
                name: "lip_protrusion",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("speaker.ron"));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn misnamed_or_missing_target_is_named() {
    let dir = fresh_clone("target");
    let mut mesh = test_clone_mesh();
    mesh.part_mut("skin").unwrap().targets[2].name = "lip_pout".into();
    write_glb(&mesh, &dir.join("clone.glb")).unwrap();
    let (e, msg) = load_err(&dir);
    assert!(matches!(e, CloneError::SkinTargets { .. }), "{msg}");
    assert!(
        msg.contains("clone.glb")
            && msg.contains("lip_pout")
            && msg.contains("jaw_open, jaw_advance"),
        "{msg}"
    );

    mesh.part_mut("skin").unwrap().targets.remove(2);
    write_glb(&mesh, &dir.join("clone.glb")).unwrap();
    assert!(matches!(load_err(&dir).0, CloneError::SkinTargets { .. }));

    let mut mesh = test_clone_mesh();
    mesh.part_mut("lower_teeth").unwrap().targets[0].name = "chew".into();
    write_glb(&mesh, &dir.join("clone.glb")).unwrap();
    let (e, msg) = load_err(&dir);
    assert!(
        matches!(e, CloneError::UnknownTarget { .. }) && msg.contains("chew"),
        "{msg}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn disagreeing_counts_and_nan_are_named() {
    let dir = fresh_clone("count");
    // Counts cannot disagree inside a valid glTF file, so check the mesh validation directly.
    let path = dir.join("clone.glb");
    let mut mesh = test_clone_mesh();
    mesh.part_mut("skin").unwrap().targets[0].deltas.pop();
    let e = talkinghead::model::clone::validate_mesh(&mesh, &path).unwrap_err();
    assert!(matches!(e, CloneError::Count { .. }), "{e}");
    assert!(e.to_string().contains("jaw_open") && e.to_string().contains("clone.glb"));

    let mut mesh = test_clone_mesh();
    mesh.part_mut("tongue").unwrap().positions[3][1] = f32::NAN;
    write_glb(&mesh, &path).unwrap();
    let (e, msg) = load_err(&dir);
    assert!(
        matches!(e, CloneError::NotFinite { .. }) && msg.contains("tongue"),
        "{msg}"
    );

    let mut mesh = test_clone_mesh();
    mesh.part_mut("skin").unwrap().indices[7] = 1_000_000;
    let e = talkinghead::model::clone::validate_mesh(&mesh, &path).unwrap_err();
    assert!(matches!(e, CloneError::BadIndices { .. }), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn texture_problems_are_named() {
    let dir = fresh_clone("tex");
    std::fs::remove_file(dir.join("textures/u.png")).unwrap();
    let (e, msg) = load_err(&dir);
    assert!(
        matches!(e, CloneError::Missing { .. }) && msg.contains("u.png"),
        "{msg}"
    );

    std::fs::write(dir.join("textures/u.png"), b"not a png").unwrap();
    let (e, msg) = load_err(&dir);
    assert!(
        matches!(e, CloneError::Texture { .. }) && msg.contains("u.png"),
        "{msg}"
    );

    image::RgbaImage::new(32, 32)
        .save(dir.join("textures/u.png"))
        .unwrap();
    let (e, msg) = load_err(&dir);
    assert!(matches!(e, CloneError::TextureSize { .. }), "{msg}");
    assert!(msg.contains("32x32") && msg.contains("64x64"), "{msg}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn speaker_ron_problems_are_named() {
    let dir = fresh_clone("ron");
    let ron_path = dir.join("speaker.ron");
    let good = std::fs::read_to_string(&ron_path).unwrap();

    let line = 1 + good.lines().position(|l| l.contains("ranges:")).unwrap();
    std::fs::write(&ron_path, good.replacen("ranges:", "ranges: 5,", 1)).unwrap();
    let (e, msg) = load_err(&dir);
    assert!(matches!(e, CloneError::Ron { .. }), "{msg}");
    assert!(msg.contains(&format!("speaker.ron, line {line},")), "{msg}");

    let mut file = talkinghead::model::test_clone::test_speaker_file();
    file.ranges.remove("larynx");
    let text = ron::ser::to_string(&file).unwrap();
    std::fs::write(&ron_path, text).unwrap();
    let (e, msg) = load_err(&dir);
    assert!(
        matches!(e, CloneError::Ranges { .. }) && msg.contains("larynx"),
        "{msg}"
    );

    let mut file = talkinghead::model::test_clone::test_speaker_file();
    file.texture_blend[1][3] = f64::NAN;
    let text = ron::ser::to_string(&file).unwrap();
    std::fs::write(&ron_path, text).unwrap();
    let (e, msg) = load_err(&dir);
    assert!(
        matches!(e, CloneError::NotFinite { .. }) && msg.contains("texture_blend"),
        "{msg}"
    );

    let mut file = talkinghead::model::test_clone::test_speaker_file();
    file.feature_points.insert("2.1".into(), 999_999);
    std::fs::write(&ron_path, ron::ser::to_string(&file).unwrap()).unwrap();
    let (e, msg) = load_err(&dir);
    assert!(
        matches!(e, CloneError::FeaturePoint { .. }) && msg.contains("2.1"),
        "{msg}"
    );

    std::fs::remove_file(&ron_path).unwrap();
    let (e, msg) = load_err(&dir);
    assert!(
        matches!(e, CloneError::Missing { .. }) && msg.contains("speaker.ron"),
        "{msg}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn unknown_speaker_is_named() {
    let e = talkinghead::model::resolve_speaker(Some("no-such-speaker-xyz")).unwrap_err();
    assert!(e.to_string().contains("no-such-speaker-xyz"), "{e}");
    let e = SpeakerClone::load(Path::new("/no/such/dir")).unwrap_err();
    assert!(matches!(e, CloneError::NotADirectory(_)));
}
