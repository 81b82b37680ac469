//! The clone builder on a stock synthetic session, scored against its truth, and on broken
//! sessions (issue 8).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use talkinghead::fit::pipeline::{fit, FitOptions};
use talkinghead::model::{assets_dir, SpeakerClone};
use talkinghead::session::{read_c3d, write_trc, Session};
use talkinghead::synth::{generate, SynthSpec};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The stock session of f1, generated once per test run.
fn session() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("talkinghead-fit-{}", std::process::id()));
        let spec_path = root().join("assets/synth/f1.ron");
        let spec = SynthSpec::load(&spec_path).expect("spec");
        generate(
            &spec,
            &spec_path,
            &assets_dir().join("generic"),
            &dir,
            &mut |_, _, _| {},
        )
        .expect("synthetic session");
        dir
    })
}

fn talkinghead(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .args(args)
        .output()
        .expect("run talkinghead");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

#[test]
fn fits_the_stock_session_within_the_issue_bounds() {
    let s = session();
    let out = s.join("fitted");
    let opts = FitOptions {
        truth: Some(s.join("truth")),
        ..FitOptions::default()
    };
    let fitted = fit(s, &out, &opts, &mut |_| {}).expect("fit");
    let r = &fitted.report;
    let t = r.truth.as_ref().expect("truth scores");
    eprintln!("{}", serde_json::to_string_pretty(r).unwrap());
    assert!(
        r.variance_explained[5] >= 0.95,
        "{:?}",
        r.variance_explained
    );
    assert!(
        t.neutral_skin.mean_mm <= 0.5 && t.neutral_skin.max_mm <= 3.0,
        "{:?}",
        t.neutral_skin
    );
    assert!(
        t.neutral_feature_points.mean_mm <= 1.3,
        "{:?}",
        t.neutral_feature_points
    );
    assert!(
        t.articulated_skin.mean_mm <= 1.0,
        "{:?}",
        t.articulated_skin
    );
    // Table 1: the paired feature points come closer with rw > 0 than without.
    let by_rw = |rw: f64| {
        r.table1
            .iter()
            .find(|m| m.rw == rw)
            .expect("rw entry")
            .feature_mean_mm
    };
    assert!(by_rw(1.0) < by_rw(0.0) && by_rw(10.0) < by_rw(0.0));
    assert_eq!(
        r.neutral_match.last().map(|m| m.rw),
        Some(1.0),
        "the last match is the one used"
    );
    // Each configuration's markers sit near the clone driven by its parameters.
    assert!(r.configurations.values().all(|c| c.rms_mm < 2.0));
    assert_eq!(r.configurations["neutral"].params, [0.0; 6]);
    // The clone loads and articulates: jaw_open moves the chin down.
    let clone = SpeakerClone::load(&out).expect("the fitted clone loads");
    let skin = clone.skin();
    let chin = clone.file.feature_points["2.1"] as usize;
    let dy = skin.targets[0].deltas[chin][1];
    assert!(dy < -1.0, "jaw_open +1 lowers the chin by {dy} mm");
    assert!(matches!(
        clone.file.provenance,
        talkinghead::model::speaker::Provenance::Fitted { .. }
    ));
    // Beside it, the generic head's Face Units carried over as ARKit's 52, under Apple's names;
    // the speaker's jawOpen lowers the speaker's chin.
    use talkinghead::interop::arkit;
    let rig = arkit::load(&clone, &assets_dir().join("generic")).expect("arkit.glb loads");
    assert_eq!(rig.source, arkit::RigSource::File);
    assert_eq!(rig.names(), arkit::NAMES.to_vec());
    let jaw = rig.mesh.part("skin").unwrap().target("jawOpen").unwrap();
    assert!(
        jaw.deltas[chin][1] < -5.0,
        "jawOpen: {:?}",
        jaw.deltas[chin]
    );
}

/// Writes a copy of the session with `edit` applied to session.ron.
fn broken(name: &str, edit: &dyn Fn(&mut Session)) -> PathBuf {
    let s = session();
    let dir = s.with_file_name(format!(
        "{}-{name}",
        s.file_name().unwrap().to_string_lossy()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(s.join("markers.c3d"), dir.join("markers.c3d")).unwrap();
    let mut session = Session::load(&s.join("session.ron")).unwrap();
    for c in session.configurations.iter_mut() {
        c.texture = None;
    }
    edit(&mut session);
    std::fs::write(dir.join("session.ron"), session.to_ron().unwrap()).unwrap();
    dir
}

fn fails_with(dir: &Path, needles: &[&str]) {
    let out = dir.join("out");
    let (ok, text) = talkinghead(&["fit", dir.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!ok, "{text}");
    assert!(text.starts_with("error: "), "{text}");
    assert_eq!(text.trim().lines().count(), 1, "one sentence: {text}");
    for n in needles {
        assert!(text.contains(n), "`{n}` missing in: {text}");
    }
}

#[test]
fn bad_sessions_are_clear_errors() {
    fails_with(
        &broken("noneutral", &|s| {
            s.configurations.retain(|c| c.label != "neutral")
        }),
        &["session.ron", "neutral"],
    );
    fails_with(
        &broken("unknown", &|s| s.configurations[3].label = "qq_a".into()),
        &["session.ron", "qq_a"],
    );
    fails_with(
        &broken("few", &|s| s.configurations.truncate(5)),
        &["5 configurations", "at least 7"],
    );
    fails_with(
        &broken("nofdp", &|s| s.feature_points.clear()),
        &["feature point", "at least 3"],
    );
    // Degenerate: every frame is the neutral's.
    let dir = broken("still", &|s| s.markers = "still.trc".into());
    let mut data = read_c3d(&session().join("markers.c3d")).unwrap();
    let first = data.frames[0].clone();
    data.frames.iter_mut().for_each(|f| *f = first.clone());
    write_trc(&data, &dir.join("still.trc")).unwrap();
    fails_with(&dir, &["do not differ"]);
    // A marker with a gap is left out with a warning; a bite-plane marker with one is an error.
    let dir = broken("gap", &|s| s.markers = "gap.trc".into());
    let mut data = read_c3d(&session().join("markers.c3d")).unwrap();
    let ut1 = data.index("UT1").unwrap();
    data.frames[4][ut1] = [f64::NAN; 3];
    write_trc(&data, &dir.join("gap.trc")).unwrap();
    fails_with(&dir, &["UT1", "bite-plane"]);
}
