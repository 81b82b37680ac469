//! `talkinghead trajectory` end to end: the CSV's rows and times, the plot, the
//! options, and bad input giving one sentence with file and line and exit code 1.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/phonetics")
        .join(name)
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("th-traj-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .arg("trajectory")
        .args(args)
        .output()
        .unwrap()
}

fn rows(csv: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("time,jaw_open,jaw_advance,lip_protrusion,lip_opening,lip_raise,larynx")
    );
    lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn csv_has_one_row_per_frame_from_zero() {
    let out = tmp("hello.csv");
    let png = tmp("hello.png");
    let o = run(&[
        data("hello.lab").to_str().unwrap(),
        "--fps",
        "30",
        "-o",
        out.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
        "--plot-size",
        "800x450",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // hello.lab ends at its last label's end
    let last = std::fs::read_to_string(data("hello.lab")).unwrap();
    let end: f64 = last
        .lines()
        .last()
        .unwrap()
        .split_whitespace()
        .nth(1)
        .unwrap()
        .parse::<f64>()
        .unwrap()
        / 1e7;
    let r = rows(&out);
    assert_eq!(r.len(), (end * 30.0 - 1e-9).ceil() as usize);
    for (k, row) in r.iter().enumerate() {
        assert_eq!(row.len(), 7);
        assert!(
            (row[0] - k as f64 / 30.0).abs() < 1e-9,
            "row {k}: {}",
            row[0]
        );
    }
    assert_eq!(image::image_dimensions(&png).unwrap(), (800, 450));
}

#[test]
fn options_tier_alphabet_lenient() {
    let out = tmp("words.csv");
    // the words tier holds words, not phones: unknown symbols unless --lenient
    let o = run(&[
        data("bonjour_long.TextGrid").to_str().unwrap(),
        "--tier",
        "words",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("unknown phoneme `bonjour`"), "{err}");
    let o = run(&[
        data("bonjour_long.TextGrid").to_str().unwrap(),
        "--tier",
        "words",
        "--lenient",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.matches("warning:").count(), 5, "{err}");
    let o = run(&[
        data("bonjour_long.TextGrid").to_str().unwrap(),
        "--tier",
        "syllables",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("\"phones\""));
    // forcing SAMPA on IPA labels: `ɔ̃` is no SAMPA symbol
    let o = run(&[
        data("bonjour_utf16.TextGrid").to_str().unwrap(),
        "--alphabet",
        "sampa",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown phoneme `ɔ̃`"));
    let o = run(&[
        data("bonjour_utf16.TextGrid").to_str().unwrap(),
        "--alphabet",
        "ipa",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success());
}

#[test]
fn bad_input_is_one_sentence_with_file_and_line() {
    let out = tmp("bad.csv");
    for (file, line) in [
        ("bad_overlap.lab", 3),
        ("bad_number.pho", 2),
        ("bad_number.TextGrid", 17),
        ("bad_not_textgrid.TextGrid", 1),
    ] {
        let o = run(&[data(file).to_str().unwrap(), "-o", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(1), "{file}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.starts_with("error: "), "{err}");
        assert!(err.contains(&format!("{file}:{line}:")), "{err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
    let o = run(&["nothing.txt", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let o = run(&[
        data("papa.pho").to_str().unwrap(),
        "--fps",
        "0",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
}

#[test]
fn speaker_targets_and_overrides_are_used() {
    use std::collections::BTreeMap;
    use talkinghead::model::speaker::{PhonemeTarget, Provenance, SpeakerFile};
    // A speaker whose session had only [a] and [p], with a wide-open [a].
    let mut targets = BTreeMap::new();
    targets.insert(
        "a".to_string(),
        PhonemeTarget {
            params: [2.5, 0.0, 0.0, 1.2, 0.0, 0.0],
            derived: false,
        },
    );
    targets.insert(
        "p".to_string(),
        PhonemeTarget {
            params: [0.1, 0.0, 0.0, -1.0, 0.0, 0.0],
            derived: false,
        },
    );
    let speaker = SpeakerFile {
        name: "two-phonemes".into(),
        ranges: BTreeMap::new(),
        texture_blend: [[0.0; 7]; 3],
        targets,
        coarticulation: Some(ron::from_str("(enforce_reach: Some(0.03))").unwrap()),
        feature_points: BTreeMap::new(),
        fapu: None,
        provenance: Provenance::HandRigged {
            recipe: "test".into(),
        },
    };
    let dir = tmp("speaker");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("speaker.ron"), ron::to_string(&speaker).unwrap()).unwrap();
    let script = tmp("aba.ron");
    std::fs::write(
        &script,
        r#"PhonemeScript(language: "fr", alphabet: Sampa, audio: None, phones: [
            (phone: "a", start: 0.0, end: 0.2), (phone: "b", start: 0.2, end: 0.28),
            (phone: "a", start: 0.28, end: 0.5)])"#,
    )
    .unwrap();
    let out = tmp("aba.csv");
    let o = run(&[
        script.to_str().unwrap(),
        "--speaker",
        dir.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r = rows(&out);
    // [a] held on its plateau at the speaker's value; [b] derived from the speaker's [p]
    assert!((r[10][1] - 2.5).abs() < 0.1, "{:?}", r[10]);
    assert!((r[24][4] + 1.0).abs() < 1e-6, "{:?}", r[24]);
    std::fs::write(dir.join("speaker.ron"), "Speaker(name: 3)").unwrap();
    let o = run(&[
        script.to_str().unwrap(),
        "--speaker",
        dir.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("speaker.ron") && (err.contains("speaker.ron:1:") || err.contains("line 1")),
        "{err}"
    );
}
