//! `talkinghead speakers` on two committed clones, and its errors.

use std::path::PathBuf;
use std::process::Command;

use talkinghead::fit::speakers::SpeakersReport;
use talkinghead::model::test_clone::write_test_clone;
use talkinghead::params::NAMES;

fn talkinghead(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .args(args)
        .output()
        .expect("run talkinghead");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("talkinghead-speakers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn two_committed_speakers() {
    let json = tmp("f1-m1.json");
    let png = tmp("f1-m1.png");
    let (ok, stdout, stderr) = talkinghead(&[
        "speakers",
        "default",
        "m1",
        "-o",
        json.to_str().unwrap(),
        "--figure",
        png.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    let report: SpeakersReport =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report.speakers, ["f1", "m1"]);
    for r in [&report.whole, &report.lower_face] {
        assert_eq!(r.parameters.len(), NAMES.len());
        for (p, name) in r.parameters.iter().zip(NAMES) {
            assert_eq!(p.parameter, name);
            let s = &p.shares;
            assert!(s.common_share <= s.rank1_share + 1e-12, "{name}: {s:?}");
            let sum = s.common_share + s.gain_share + s.specific_share;
            assert!((sum - 1.0).abs() < 1e-9, "{name}: shares sum to {sum}");
            // A 2×2 Gram matrix has λ₁ ≥ trace/2: the rank-1 share is at least one half.
            assert!(s.rank1_share >= 0.5 - 1e-9, "{name}: {s:?}");
            let rms: f64 = s.gains.iter().map(|g| g * g).sum::<f64>() / 2.0;
            assert!((rms - 1.0).abs() < 1e-9, "{name}: gains {:?}", s.gains);
            assert!((s.cosine[0][1] - s.cosine[1][0]).abs() < 1e-12);
        }
        assert_eq!(r.neutral.rms_mm.len(), 2);
        // Two speakers sit symmetrically about their mean.
        assert!((r.neutral.rms_mm[0] - r.neutral.rms_mm[1]).abs() < 1e-9);
        assert!(
            r.neutral.rms_mm[0] > 0.1,
            "the two neutral shapes are distinct"
        );
        let tw = &r.three_way;
        assert!((tw.speaker_mode_shares.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        assert!((tw.parameter_mode_shares.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        assert!((tw.coordinate_mode_shares.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    }
    assert!(report.lower_face.region.vertex_count < report.whole.region.vertex_count);
    assert!(report.lower_face.region.vertex_count > 100);
    // The jaw opens the same way on both speakers: mostly common.
    assert!(report.lower_face.parameters[0].shares.common_share > 0.8);
    assert!(report.lower_face.parameters[0].shares.cosine[0][1] > 0.9);
    for name in NAMES {
        assert!(stdout.contains(name), "summary lacks {name}: {stdout}");
    }
    let img = image::open(&png).expect("the figure is a PNG");
    assert!(img.width() > 800 && img.height() > 400);
}

#[test]
fn errors_are_one_clear_sentence() {
    let json = tmp("bad.json");
    let out = json.to_str().unwrap();
    let (ok, _, stderr) = talkinghead(&["speakers", "default", "-o", out]);
    assert!(!ok);
    assert!(stderr.contains("at least 2 speakers"), "{stderr}");

    let (ok, _, stderr) = talkinghead(&["speakers", "default", "nobody-here", "-o", out]);
    assert!(!ok);
    assert!(
        stderr.contains("nobody-here") && stderr.contains("bundled"),
        "{stderr}"
    );

    // The test clone is an ellipsoid, not the generic mesh.
    let other = tmp("ellipsoid");
    write_test_clone(&other).unwrap();
    let (ok, _, stderr) = talkinghead(&["speakers", "default", other.to_str().unwrap(), "-o", out]);
    assert!(!ok);
    assert!(
        stderr.contains("vertices") && stderr.contains("same generic mesh"),
        "{stderr}"
    );
    assert!(!json.exists(), "no report is written on error");
}
