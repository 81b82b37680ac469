//! ARKit and viseme streams out and in, through the command line: `arkit`, `arkit import`,
//! `visemes`, and the ARKit targets that `rig` writes beside the clone.

use std::path::{Path, PathBuf};
use std::process::Command;

use talkinghead::interop::arkit::{self, Solver, NAMES};
use talkinghead::model::{assets_dir, SpeakerClone};
use talkinghead::phonetics::read_csv;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("th-interop-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs the program; (success, stdout + stderr).
fn talkinghead(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run talkinghead");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const SENTENCES: [&str; 4] = [
    "assets/demo/aba.ron",
    "tests/data/phonetics/bonjour.ron",
    "tests/data/phonetics/hello.lab",
    "tests/data/phonetics/papa.pho",
];

#[test]
fn arkit_out_is_live_link_face_csv_and_json() {
    let dir = scratch("out");
    let csv = dir.join("aba.csv");
    let (ok, text) = talkinghead(&["arkit", "assets/demo/aba.ron", "-o", s(&csv)]);
    assert!(ok, "{text}");
    assert!(text.contains("reconstruction on the lower face"), "{text}");
    let body = std::fs::read_to_string(&csv).unwrap();
    let mut lines = body.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..3],
        ["Timecode", "BlendShapeCount", "EyeBlinkLeft"]
    );
    assert_eq!(header.len(), 2 + 61);
    assert_eq!(header[2 + 51], "TongueOut");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // 0.318 s at 60 fps.
    assert_eq!(rows.len(), 20);
    assert_eq!(rows[1][0], "00:00:00:01.000");
    let jaw = header.iter().position(|h| *h == "JawOpen").unwrap();
    let jaw_open: Vec<f64> = rows.iter().map(|r| r[jaw].parse().unwrap()).collect();
    for r in &rows {
        assert_eq!(r.len(), header.len());
        for v in &r[2..] {
            let v: f64 = v.parse().unwrap();
            assert!((0.0..=1.0).contains(&v));
        }
    }
    // /a/ opens the jaw more than the /b/ closure (t = 0.12 s is frame 7).
    assert!(jaw_open[14] > jaw_open[7] + 0.02, "{jaw_open:?}");

    let json = dir.join("aba.json");
    let (ok, text) = talkinghead(&["arkit", "assets/demo/aba.ron", "--json", "-o", s(&json)]);
    assert!(ok, "{text}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["names"].as_array().unwrap().len(), 52);
    assert_eq!(doc["names"][17], "jawOpen");
    assert_eq!(doc["frames"].as_array().unwrap().len(), 20);
    assert_eq!(doc["frames"][3]["weights"].as_array().unwrap().len(), 52);
    assert!(doc["reconstruction"]["mean_mm"].as_f64().unwrap() >= 0.0);
}

/// Per parameter, RMS and max of `b − a` over the rows of two trajectory CSVs.
fn differences(a: &Path, b: &Path) -> Vec<(f64, f64)> {
    let (a, b) = (read_csv(a).unwrap(), read_csv(b).unwrap());
    assert_eq!(a.times.len(), b.times.len());
    (0..6)
        .map(|k| {
            let d: Vec<f64> = a
                .values
                .iter()
                .zip(&b.values)
                .map(|(x, y)| y[k] - x[k])
                .collect();
            let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
            (rms, d.iter().fold(0.0f64, |m, x| m.max(x.abs())))
        })
        .collect()
}

#[test]
fn arkit_round_trip_gives_the_trajectory_back() {
    let dir = scratch("round");
    for script in SENTENCES {
        let stem = Path::new(script).file_stem().unwrap().to_str().unwrap();
        let traj = dir.join(format!("{stem}-traj.csv"));
        let ark = dir.join(format!("{stem}-arkit.csv"));
        let back = dir.join(format!("{stem}-back.csv"));
        let (ok, text) = talkinghead(&[
            "trajectory",
            script,
            "--fps",
            "60",
            "--lenient",
            "-o",
            s(&traj),
        ]);
        assert!(ok, "{text}");
        let (ok, text) = talkinghead(&["arkit", script, "--lenient", "-o", s(&ark)]);
        assert!(ok, "{text}");
        let (ok, text) = talkinghead(&["arkit", "import", s(&ark), "-o", s(&back)]);
        assert!(ok, "{text}");
        let d = differences(&traj, &back);
        let line: Vec<String> = talkinghead::params::NAMES
            .iter()
            .zip(&d)
            .map(|(n, (rms, max))| format!("{n} RMS {rms:.3} max {max:.3}"))
            .collect();
        eprintln!("{script}: round trip (σ units): {}", line.join(", "));
        // Every parameter but the larynx (no blendshape moves the throat) comes back within a
        // fraction of a standard deviation.
        for (k, (rms, _)) in d.iter().enumerate().take(5) {
            assert!(
                // Measured after the refit with closed lips: jaw_advance 0.349 on aba.
                *rms < 0.4,
                "{script}: {} {:?}",
                talkinghead::params::NAMES[k],
                d[k]
            );
        }
    }
}

/// A Live Link Face CSV as another tool writes it: the app's header, a capture timecode that does
/// not start at 0, JawOpen going up and down, a little eye blinking, everything else 0.
fn foreign_csv(path: &Path) -> Vec<f64> {
    let mut text = String::from("Timecode,BlendShapeCount");
    for c in arkit::LIVE_LINK_COLUMNS {
        text.push(',');
        text.push_str(c);
    }
    text.push('\n');
    let mut jaw = Vec::new();
    for k in 0..90u32 {
        let x = k as f64 / 89.0;
        let open = 0.6 * (std::f64::consts::PI * x).sin().powi(2);
        jaw.push(open);
        let (s, f) = (10 + (k + 17) / 60, (k + 17) % 60);
        text.push_str(&format!("14:03:{s:02}:{f:02}.250,61"));
        for c in arkit::LIVE_LINK_COLUMNS {
            let v = match c {
                "JawOpen" => open,
                "EyeBlinkLeft" | "EyeBlinkRight" => 0.1 * (k % 7) as f64 / 6.0,
                "HeadYaw" => -0.05,
                _ => 0.0,
            };
            text.push_str(&format!(",{v:.5}"));
        }
        text.push('\n');
    }
    std::fs::write(path, text).unwrap();
    jaw
}

#[test]
fn a_foreign_live_link_face_capture_drives_the_jaw() {
    let dir = scratch("foreign");
    let take = dir.join("take.csv");
    let jaw = foreign_csv(&take);
    let out = dir.join("take-traj.csv");
    let (ok, text) = talkinghead(&["arkit", "import", s(&take), "-o", s(&out)]);
    assert!(ok, "{text}");
    let traj = read_csv(&out).unwrap();
    assert_eq!(traj.times.len(), 90);
    assert!(traj.times[0].abs() < 1e-9 && (traj.times[1] - 1.0 / 60.0).abs() < 1e-6);
    // jaw_open follows JawOpen: a correlation near 1, up at the peak, back at the ends.
    let a: Vec<f64> = traj.values.iter().map(|p| p[0]).collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (ma, mj) = (mean(&a), mean(&jaw));
    let cov: f64 = a.iter().zip(&jaw).map(|(x, y)| (x - ma) * (y - mj)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vj: f64 = jaw.iter().map(|y| (y - mj).powi(2)).sum();
    let r = cov / (va * vj).sqrt();
    eprintln!(
        "jaw_open peak {:.2} at JawOpen 0.6, correlation {r:.4}",
        a[45]
    );
    assert!(r > 0.99, "correlation {r}");
    assert!(a[45] > 1.0, "jaw_open at the peak: {}", a[45]);
    assert!(a[0].abs() < 0.05);
}

#[test]
fn bad_live_link_files_name_the_line() {
    let dir = scratch("bad");
    let take = dir.join("take.csv");
    foreign_csv(&take);
    let good = std::fs::read_to_string(&take).unwrap();
    let cases: [(&str, String, &str); 3] = [
        (
            "missing.csv",
            good.replacen(",MouthFunnel,", ",Mouth_Funnel,", 1),
            ":1: the header has no column MouthFunnel",
        ),
        (
            "nan.csv",
            good.replacen(",0.00000,", ",NaN,", 3),
            ":2: `NaN` in column",
        ),
        (
            "range.csv",
            good.replacen(",0.00000,", ",1.50000,", 1),
            ":2: the weight 1.5 in column",
        ),
    ];
    for (name, text, needle) in cases {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let (ok, out) = talkinghead(&["arkit", "import", s(&p), "-o", s(&dir.join("x.csv"))]);
        assert!(!ok, "{name}: {out}");
        assert!(
            out.contains(&format!("{}{needle}", p.display())),
            "{name}: {out}"
        );
        assert!(!out.contains("panicked"), "{out}");
    }
}

#[test]
fn visemes_out_as_json_and_csv() {
    let dir = scratch("visemes");
    let json = dir.join("bonjour.json");
    let (ok, text) = talkinghead(&[
        "visemes",
        "tests/data/phonetics/bonjour.ron",
        "-o",
        s(&json),
    ]);
    assert!(ok, "{text}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let events: Vec<&str> = doc["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["viseme"].as_str().unwrap())
        .collect();
    assert_eq!(events, ["sil", "PP", "oh", "CH", "ou", "kk", "sil"]);
    assert_eq!(doc["visemes"].as_array().unwrap().len(), 15);
    let frames = doc["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 45, "0.741 s at 60 fps");
    for f in frames {
        let sum: f64 = f["weights"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w.as_f64().unwrap())
            .sum();
        assert!((sum - 1.0).abs() < 1e-5);
    }
    let csv = dir.join("hello.csv");
    let (ok, text) = talkinghead(&[
        "visemes",
        "tests/data/phonetics/hello.lab",
        "--fps",
        "30",
        "-o",
        s(&csv),
    ]);
    assert!(ok, "{text}");
    let body = std::fs::read_to_string(&csv).unwrap();
    assert!(body.starts_with("time,viseme,sil,PP,FF,TH,DD,kk,CH,SS,nn,RR,aa,E,ih,oh,ou\n"));
    // hello.lab's "f v" are labiodentals, its "b", "p" and "m" bilabials, its "w" rounded.
    for v in [",FF,", ",PP,", ",ou,", ",sil,"] {
        assert!(body.contains(v), "{v}");
    }
}

#[test]
fn rig_writes_the_arkit_targets_under_apples_names() {
    let dir = scratch("rig");
    let out = dir.join("rigged");
    let (ok, text) = talkinghead(&["rig", "assets/speakers/rigged-recipe.ron", "-o", s(&out)]);
    assert!(ok, "{text}");
    let clone = SpeakerClone::load(&out).expect("the six-target clone loads as before");
    let rig = arkit::load(&clone, &assets_dir().join("generic")).unwrap();
    assert_eq!(rig.source, arkit::RigSource::File);
    assert_eq!(rig.names(), NAMES.to_vec());
    // The rigged clone's neutral is the generic head's: the Face Units come over unchanged.
    let generic =
        talkinghead::model::generic::GenericHead::load(&assets_dir().join("generic")).unwrap();
    let ours = rig.mesh.part("skin").unwrap().target("jawOpen").unwrap();
    let theirs = generic.skin().target("jawOpen").unwrap();
    let worst = ours
        .deltas
        .iter()
        .zip(&theirs.deltas)
        .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs()))
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-3, "{worst} mm");
    let solver = Solver::new(&clone, &rig).unwrap();
    assert!(solver.usable().contains(&"jawOpen") && !solver.usable().contains(&"browInnerUp"));
}
