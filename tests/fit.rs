//! The clone builder on a stock synthetic session, scored against its truth, and on broken
//! sessions.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use talkinghead::fit::align::align;
use talkinghead::fit::pipeline::{fit, FitOptions};
use talkinghead::fit::report::ParameterRecovery;
use talkinghead::fit::truth::parameter_recovery;
use talkinghead::model::{assets_dir, SpeakerClone};
use talkinghead::params::NAMES;
use talkinghead::session::c3d::{c3d_bytes_as, Layout, Processor};
use talkinghead::session::TruthFile;
use talkinghead::session::{read_c3d, write_trc, Session};

/// The stock session of f1, generated once per test run.
fn session() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| common::synth_session("f1", "fit", |_| {}))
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
        // The targets' 3.0 mm maximum (the paper's is 3.5): 2.58 mm with the anatomy prior, 3.43
        // without it.
        t.neutral_skin.mean_mm <= 0.5 && t.neutral_skin.max_mm <= 3.0,
        "{:?}",
        t.neutral_skin
    );
    assert!(
        t.neutral_feature_points.mean_mm <= 1.3,
        "{:?}",
        t.neutral_feature_points
    );
    // The report says where each maximum lies: the vertex whose error it is, on the true skin,
    // and for the articulated skin the configuration.
    let (n, a) = (
        t.neutral_skin_worst.as_ref().expect("the neutral's worst"),
        t.articulated_skin_worst
            .as_ref()
            .expect("the articulated worst"),
    );
    assert_eq!(
        (n.error_mm, a.error_mm),
        (t.neutral_skin.max_mm, t.articulated_skin.max_mm)
    );
    assert!(n.configuration.is_none(), "{n:?}");
    let label = a.configuration.as_deref().expect("a configuration");
    assert!(r.configurations.contains_key(label), "{a:?}");
    for w in [n, a] {
        assert!(
            t.feature_point_errors_mm
                .contains_key(&w.nearest_feature_point),
            "{w:?}"
        );
        assert!(w.feature_point_distance_mm < 150.0, "{w:?}");
    }
    assert!(
        t.articulated_skin.mean_mm <= 1.0,
        "{:?}",
        t.articulated_skin
    );
    // The six parameters against the true ones: R² of the best linear map (fitted → true).
    let p = &t.parameters;
    assert_eq!(p.configurations, 50);
    for name in [
        "jaw_open",
        "jaw_advance",
        "lip_protrusion",
        "lip_raise",
        "larynx",
    ] {
        assert!(p.r2[name] >= 0.95, "{name}: R² {}", p.r2[name]);
    }
    // Lip opening keeps the looser acceptance bound it had when the generator's lips saturated
    // in contact (0.914 then; 0.981 measured since the contacts are made as geometry).
    assert!(
        p.r2["lip_opening"] >= 0.90,
        "lip_opening: R² {}",
        p.r2["lip_opening"]
    );
    for name in ["jaw_open", "lip_protrusion"] {
        assert!(
            p.correlation[name] >= 0.97,
            "{name}: correlation {}",
            p.correlation[name]
        );
    }
    // Regression bounds, about 1.3 times what this session measures (errors; for R² and
    // correlations, 1.3 times the shortfall from 1), so that a change that loses accuracy fails
    // here long before the acceptance bounds above. Measured on 2026-12-23 (x86-64), with the
    // anatomy prior: variance explained 0.9668; neutral skin mean 0.375 mm; paired feature
    // points mean 0.333 mm; articulated skin mean 0.371 mm; R² jaw_open 0.9986, jaw_advance
    // 0.9846, lip_protrusion 0.9985, lip_opening 0.9797, lip_raise 0.9906, larynx 0.9651;
    // correlation jaw_open 0.9860, lip_protrusion 0.9907.
    assert!(1.0 - r.variance_explained[5] <= 1.3 * (1.0 - 0.9668));
    // The textures against the true ones, as the report gives them (mean |Δ| 8.8–10.3 levels
    // on every texel of the UV islands, with the photos' lighting taken out).
    let names: Vec<&str> = t.textures.iter().map(|x| x.texture.as_str()).collect();
    assert_eq!(names, ["neutral", "u", "a", "i"]);
    for x in &t.textures {
        assert!(x.texels > 50_000, "{x:?}");
        assert!(x.mean_abs > 0.0 && x.mean_abs <= 1.3 * 10.35, "{x:?}");
    }
    assert!(
        t.neutral_skin.mean_mm <= 1.3 * 0.375,
        "{:?}",
        t.neutral_skin
    );
    assert!(
        t.neutral_feature_points.mean_mm <= 1.3 * 0.333,
        "{:?}",
        t.neutral_feature_points
    );
    assert!(
        t.articulated_skin.mean_mm <= 1.3 * 0.371,
        "{:?}",
        t.articulated_skin
    );
    recovers_as_measured(
        p,
        [0.9986, 0.9846, 0.9986, 0.9735, 0.9917, 0.9651],
        [0.9860, 0.9907],
    );
    // The same scores catch a pipeline that swapped jaw_open and lip_protrusion.
    let truth: TruthFile =
        ron::from_str(&std::fs::read_to_string(s.join("truth/truth.ron")).unwrap()).unwrap();
    let swapped: Vec<_> = truth
        .configurations
        .iter()
        .map(|c| {
            let mut f = r.configurations[&c.label].params;
            f.swap(0, 2);
            (f, c.params)
        })
        .collect();
    let sw = parameter_recovery(&swapped);
    assert!(
        sw.correlation["jaw_open"] < 0.5 && sw.correlation["lip_protrusion"] < 0.5,
        "{:?}",
        sw.correlation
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

/// The stock session relabelled as a Vicon lab would: `Sub01:` before every label, the first four
/// skull markers a `Head1..Head4` cluster, the lip markers `LUL`, `RUL`…; written as a DEC C3D
/// file with an unlabelled trajectory `*17`. Returns the directory and the session (our names).
fn vicon_session() -> (PathBuf, Session) {
    let s = session();
    let dir = s.with_file_name(format!(
        "{}-vicon",
        s.file_name().unwrap().to_string_lossy()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let original = Session::load(&s.join("session.ron")).unwrap();
    let mut data = read_c3d(&s.join("markers.c3d")).unwrap();
    let lab_lips = ["LUL", "RUL", "LLL", "RLL", "LMOUTH", "RMOUTH"];
    let mut session = original.clone();
    for c in session.configurations.iter_mut() {
        c.texture = None;
    }
    session.camera = None;
    let rename = |name: &str| -> Option<String> {
        if let Some(k) = original.skull.iter().take(4).position(|m| m == name) {
            return Some(format!("Head{}", k + 1));
        }
        None
    };
    // The skull cluster is renamed in session.ron too; the lips keep our names through aliases.
    for m in session.skull.iter_mut() {
        if let Some(r) = rename(m) {
            *m = r;
        }
    }
    for (_, m) in session.feature_points.iter_mut() {
        if let Some(r) = rename(m) {
            *m = r;
        }
    }
    for (k, lip) in original.lips.iter().take(lab_lips.len()).enumerate() {
        session
            .aliases
            .push((lip.clone(), format!("Sub01:{}", lab_lips[k])));
    }
    for l in data.labels.iter_mut() {
        let lab = if let Some(r) = rename(l) {
            r
        } else if let Some(k) = original
            .lips
            .iter()
            .take(lab_lips.len())
            .position(|m| m == l)
        {
            lab_lips[k].to_string()
        } else {
            l.clone()
        };
        *l = format!("Sub01:{lab}");
    }
    data.labels.push("*17".into());
    for f in data.frames.iter_mut() {
        f.push([1.0, 2.0, 3.0]);
    }
    let layout = Layout {
        processor: Processor::Dec,
        integer_scale: None,
    };
    std::fs::write(
        dir.join("markers.c3d"),
        c3d_bytes_as(&data, layout).unwrap(),
    )
    .unwrap();
    std::fs::write(dir.join("session.ron"), session.to_ron().unwrap()).unwrap();
    (dir, session)
}

#[test]
fn a_labs_own_names_map_onto_the_roles() {
    let (dir, lab) = vicon_session();
    let path = dir.join("session.ron");
    let loaded = Session::load(&path).unwrap();
    assert_eq!(loaded, lab);
    let data = loaded.load_markers(&path).unwrap();
    let ours = align(&loaded, &data, &path).unwrap();
    let s = session().join("session.ron");
    let original = Session::load(&s).unwrap();
    let theirs = align(&original, &original.load_markers(&s).unwrap(), &s).unwrap();
    assert_eq!(ours.labels.len(), theirs.labels.len());
    assert!(ours.labels.iter().any(|l| l == "Head1"));
    for (a, b) in ours.configurations.iter().zip(&theirs.configurations) {
        for (p, q) in a.markers.iter().zip(&b.markers) {
            for k in 0..3 {
                assert!((p[k] - q[k]).abs() < 1e-6, "{}: {p:?} vs {q:?}", a.label);
            }
        }
    }
    let (ok, text) = talkinghead(&["fit", "--check", dir.to_str().unwrap()]);
    assert!(ok, "{text}");
    assert!(text.contains("ready to fit"), "{text}");
    assert!(
        text.contains("unlabelled") && text.contains("*17"),
        "{text}"
    );
    assert!(text.contains("LP01 = Sub01:LUL"), "{text}");
    // Two subjects' `LUL`: the name is ambiguous without an alias.
    let mut two = lab.clone();
    two.aliases.remove(0);
    two.lips[0] = "LUL".into();
    two.feature_points.retain(|(_, m)| m != &lab.lips[0]);
    two.markers = "two.trc".into();
    let mut d2 = read_c3d(&dir.join("markers.c3d")).unwrap();
    let last = d2.labels.len() - 1;
    d2.labels[last] = "Sub02:LUL".into();
    write_trc(&d2, &dir.join("two.trc")).unwrap();
    std::fs::write(dir.join("session.ron"), two.to_ron().unwrap()).unwrap();
    let (ok, text) = talkinghead(&["fit", "--check", dir.to_str().unwrap()]);
    assert!(!ok, "{text}");
    assert!(
        text.contains("ambiguous")
            && text.contains("Sub01:LUL, Sub02:LUL")
            && text.contains("`lips`"),
        "{text}"
    );
}

#[test]
fn check_lists_what_is_missing_before_fitting() {
    let (ok, text) = talkinghead(&["fit", "--check", session().to_str().unwrap()]);
    assert!(ok && text.contains("ready to fit"), "{text}");
    // No lower-teeth marker seen everywhere; the skull cut to the three bite-plane markers and
    // one more, with gaps on that one and on a bite-plane marker; a bead with a gap; an FDP the
    // generic head lacks.
    let dir = broken("check", &|s| {
        s.markers = "check.trc".into();
        let keep: Vec<String> = s
            .skull
            .iter()
            .filter(|m| m.starts_with("UT") || *m == &s.skull[0])
            .cloned()
            .collect();
        s.skull = keep;
        s.feature_points.push(("99.9".into(), s.beads[0].clone()));
    });
    let original = Session::load(&session().join("session.ron")).unwrap();
    let mut data = read_c3d(&session().join("markers.c3d")).unwrap();
    for t in &original.teeth {
        let c = data.index(t).unwrap();
        data.frames[2][c] = [f64::NAN; 3];
    }
    let sk = data.index(&original.skull[0]).unwrap();
    data.frames[3][sk] = [f64::NAN; 3];
    let ut2 = data.index("UT2").unwrap();
    data.frames[5][ut2] = [f64::NAN; 3];
    let b = data.index(&original.beads[5]).unwrap();
    data.frames[1][b] = [f64::NAN; 3];
    write_trc(&data, &dir.join("check.trc")).unwrap();
    let (ok, text) = talkinghead(&["fit", "--check", dir.to_str().unwrap()]);
    assert!(!ok, "{text}");
    for needle in [
        "error: `teeth`: none of its markers",
        "error: `skull`: only 2 skull markers",
        "error: `skull`: `UT2` is not seen in 1 of",
        &format!("warning: `skull`: `{}` is not seen", original.skull[0]),
        &format!(
            "warning: `beads`: `{}` is not seen in 1 of",
            original.beads[5]
        ),
        "no FDP 99.9",
        "the fit cannot run",
    ] {
        assert!(text.contains(needle), "`{needle}` missing in:\n{text}");
    }
}

#[test]
fn check_warns_when_the_lower_teeth_markers_cannot_give_the_jaws_turn() {
    // In this session LT02 and LT03 sit on either side of the lower teeth, 46 mm apart across
    // the mouth and within 0.4 mm of each other seen from the side.
    let dir = broken("check-teeth", &|s| {
        s.teeth = vec!["LT02".into(), "LT03".into()];
    });
    let (ok, text) = talkinghead(&["fit", "--check", dir.to_str().unwrap()]);
    assert!(ok, "{text}");
    assert!(
        text.contains("warning: `teeth`: the lower-teeth markers spread")
            && text.contains("the jaw's turn cannot be told from their noise"),
        "{text}"
    );
    // The stock session's six spread enough.
    let (_, text) = talkinghead(&["fit", "--check", session().to_str().unwrap()]);
    assert!(!text.contains("`teeth`"), "{text}");
}

/// A lab's file has trajectories that jump: a lip marker swapped with a ghost in two
/// configurations, a head-band marker that slipped in one. `--check` names both and the fit
/// leaves them out, and still recovers the six parameters; the jumps kept, the guided PCA would
/// spend a component on the ghost.
#[test]
fn trajectories_that_jump_are_left_out() {
    let original = Session::load(&session().join("session.ron")).unwrap();
    let slipped = original.skull[2].clone();
    let dir = broken("ghost", &|s| s.markers = "ghost.trc".into());
    let mut data = read_c3d(&session().join("markers.c3d")).unwrap();
    let lp = data.index("LP05").unwrap();
    for frame in [4, 11] {
        data.frames[frame][lp][0] += 250.0;
    }
    let sk = data.index(&slipped).unwrap();
    data.frames[7][sk][1] += 6.0;
    write_trc(&data, &dir.join("ghost.trc")).unwrap();
    let (ok, text) = talkinghead(&["fit", "--check", dir.to_str().unwrap()]);
    assert!(ok && text.contains("ready to fit"), "{text}");
    for needle in [
        "warning: `lips`: `LP05` is 251 mm from its rest in a, p_a (over 45 mm",
        "a swapped or ghost trajectory; the fit leaves it out",
        &format!("warning: `skull`: `{slipped}` is off the other skull markers by"),
    ] {
        assert!(text.contains(needle), "`{needle}` missing in:\n{text}");
    }
    let opts = FitOptions {
        truth: Some(session().join("truth")),
        texture_size: 64,
        ..FitOptions::default()
    };
    let fitted = fit(&dir, &dir.join("fitted"), &opts, &mut |_| {}).expect("fit");
    let dropped: Vec<&str> = fitted
        .report
        .dropped_markers
        .iter()
        .map(|(m, _)| m.as_str())
        .collect();
    assert_eq!(dropped, [slipped.as_str(), "LP05"]);
    let p = fitted.report.truth.expect("truth scores").parameters;
    for name in NAMES {
        assert!(p.r2[name] >= 0.95, "{name}: R² {}", p.r2[name]);
    }
}

#[test]
fn the_skin_lies_one_bead_radius_behind_the_centres() {
    // f1 with 1.5 mm beads (centres off the skin along the normal) and feature-point markers
    // stuck 1–2 mm off their landmarks; no photos.
    let dir = common::synth_session("f1", "fit-beads", |spec| {
        spec.markers.radius_mm = 1.5;
        spec.markers.landmark_offset_mm = (1.0, 2.0);
        spec.appearance.photos = false;
    });
    let session = Session::load(&dir.join("session.ron")).unwrap();
    assert_eq!(
        session.marker_radius,
        Some(talkinghead::session::MarkerRadius::All(1.5))
    );
    let score = |dir: &Path| {
        let opts = FitOptions {
            truth: Some(dir.join("truth")),
            rw: vec![1.0],
            texture_size: 64,
            ..FitOptions::default()
        };
        let f = fit(dir, &dir.join("fitted"), &opts, &mut |_| {}).expect("fit");
        f.report.truth.unwrap()
    };
    let with = score(&dir);
    // The same session without the declared radius: the skin goes through the bead centres.
    let bare = dir.with_file_name(format!(
        "{}-bare",
        dir.file_name().unwrap().to_string_lossy()
    ));
    std::fs::create_dir_all(&bare).unwrap();
    std::fs::copy(dir.join("markers.c3d"), bare.join("markers.c3d")).unwrap();
    let mut s2 = session.clone();
    s2.marker_radius = None;
    std::fs::write(bare.join("session.ron"), s2.to_ron().unwrap()).unwrap();
    let _ = std::fs::remove_file(bare.join("truth"));
    #[cfg(unix)]
    std::os::unix::fs::symlink(dir.join("truth"), bare.join("truth")).unwrap();
    let without = score(&bare);
    eprintln!(
        "neutral skin near beads: {:.2} / {:.2} mm with the radius, {:.2} / {:.2} without; articulated {:.2} vs {:.2}",
        with.neutral_skin.mean_mm,
        with.neutral_skin.max_mm,
        without.neutral_skin.mean_mm,
        without.neutral_skin.max_mm,
        with.articulated_skin.mean_mm,
        without.articulated_skin.mean_mm
    );
    assert!(with.neutral_skin.mean_mm <= 0.5, "{:?}", with.neutral_skin);
    assert!(
        with.articulated_skin.mean_mm <= 1.0,
        "{:?}",
        with.articulated_skin
    );
    assert!(
        without.neutral_skin.mean_mm > with.neutral_skin.mean_mm + 0.5,
        "{:?} vs {:?}",
        without.neutral_skin,
        with.neutral_skin
    );
}

/// The anatomy prior (on unless `fit --no-shape-prior`) is what carries the feature points that no marker
/// names: without it the stock session's FDPs are off about twice as far (measured on
/// 2026-12-22: 0.87 mm mean with it, 1.78 without; the worst without are the hairline, the eye
/// corners and the brows), while the skin near the beads stays within the paper's figures.
#[test]
fn the_shape_prior_carries_the_unpaired_feature_points() {
    let s = session();
    let score = |shape_prior: bool, name: &str| {
        let opts = FitOptions {
            truth: Some(s.join("truth")),
            texture_size: 64,
            shape_prior,
            ..FitOptions::default()
        };
        let fitted = fit(s, &s.join(name), &opts, &mut |_| {}).expect("fit");
        let prior = fitted.report.shape_prior.clone();
        assert_eq!(prior.is_some(), shape_prior);
        (fitted.report.truth.expect("truth scores"), prior)
    };
    let (with, prior) = score(true, "fitted-prior");
    let (without, _) = score(false, "fitted-no-prior");
    eprintln!(
        "all feature points: {:.2} mm with the prior, {:.2} without; neutral skin {:.3} / {:.2} and {:.3} / {:.2}",
        with.neutral_all_feature_points.mean_mm,
        without.neutral_all_feature_points.mean_mm,
        with.neutral_skin.mean_mm,
        with.neutral_skin.max_mm,
        without.neutral_skin.mean_mm,
        without.neutral_skin.max_mm
    );
    // The issue's targets, met with the prior on this session (measured 0.87 and 0.375 / 2.58).
    assert!(
        with.neutral_all_feature_points.mean_mm <= 1.5,
        "{:?}",
        with.neutral_all_feature_points
    );
    assert!(
        with.neutral_skin.mean_mm <= 0.5 && with.neutral_skin.max_mm <= 3.0,
        "{:?}",
        with.neutral_skin
    );
    assert!(
        with.neutral_all_feature_points.mean_mm <= 0.6 * without.neutral_all_feature_points.mean_mm,
        "{:?} vs {:?}",
        with.neutral_all_feature_points,
        without.neutral_all_feature_points
    );
    // The prior itself: the markers much nearer the shaped head than the generic one, and a
    // ridge chosen by cross-validation (the smallest held-out error of those tried).
    let prior = prior.expect("the prior's report");
    assert!(prior.after_mm < 0.5 * prior.before_mm, "{prior:?}");
    let best = prior
        .cross_validation
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("a cross-validation table");
    assert_eq!(best.0, prior.ridge, "{prior:?}");
}

/// With the prior, the lips of m2's shaped head nearly meet, and the inside of the upper lip lies
/// nearer in space to the lower lip's edge than to its own. A lower-lip marker moved onto its own
/// lip must not land there: anchored on the upper lip's inside, it dragged the middle of the upper
/// lip down with the jaw, a dip of 7 mm at [a] (measured on 2026-12-23: articulated skin 7.91 mm
/// at worst with the lip told by distance in space, 3.35 mm with the lip told along the surface;
/// 4.30 mm without the prior).
#[test]
fn the_shape_prior_keeps_the_upper_lip_off_the_jaw() {
    let s = common::synth_session("m2", "fit-m2-prior", |_| {});
    let opts = FitOptions {
        truth: Some(s.join("truth")),
        texture_size: 64,
        shape_prior: true,
        ..FitOptions::default()
    };
    let fitted = fit(&s, &s.join("fitted"), &opts, &mut |_| {}).expect("fit");
    let truth = fitted.report.truth.expect("truth scores");
    eprintln!(
        "m2 with the prior: articulated skin {:?}",
        truth.articulated_skin
    );
    assert!(
        truth.articulated_skin.max_mm <= 5.0,
        "the articulated skin is {:.2} mm off the truth at worst",
        truth.articulated_skin.max_mm
    );
}

/// The harder setting held out from the stock specs and from tuning, on one stock speaker's
/// anatomy and another seed: sparser beads (160 instead of 245) of 1.5 mm radius, feature-point
/// markers 1–2 mm off their landmarks, larger individual shape fields (10 bumps of 2–5 mm
/// instead of 7 of 1–3; `edit` may change them) and more head motion (3 mm, 2.5° per axis),
/// no photos. Prints the fit's scores against the truth and holds them near `measured`.
fn held_out(
    stock: &str,
    tag: &str,
    seed: u64,
    edit: impl FnOnce(&mut talkinghead::synth::SynthSpec),
    measured: Measured,
) {
    let dir = common::synth_session(stock, tag, |spec| {
        spec.name = tag.into();
        spec.seed = seed;
        spec.markers.beads = 160;
        spec.markers.radius_mm = 1.5;
        spec.markers.landmark_offset_mm = (1.0, 2.0);
        spec.bumps.count = 10;
        spec.bumps.amplitude_mm = (2.0, 5.0);
        spec.bumps.radius_mm = (10.0, 25.0);
        spec.head_motion.mm = 3.0;
        spec.head_motion.degrees = 2.5;
        spec.appearance.photos = false;
        edit(spec);
    });
    let opts = FitOptions {
        truth: Some(dir.join("truth")),
        texture_size: 64,
        ..FitOptions::default()
    };
    let fitted = fit(&dir, &dir.join("fitted"), &opts, &mut |_| {}).expect("fit");
    let t = fitted.report.truth.expect("truth scores");
    let p = &t.parameters;
    eprintln!(
        "{tag}: neutral skin {:.3} / {:.2} mm, feature points {:.2} (all {:.2}) mm, articulated skin {:.3} / {:.2} mm (mean / p99); R² {:?}; correlation {:?}",
        t.neutral_skin.mean_mm,
        t.neutral_skin.max_mm,
        t.neutral_feature_points.mean_mm,
        t.neutral_all_feature_points.mean_mm,
        t.articulated_skin.mean_mm,
        t.articulated_skin.p99_mm,
        p.r2,
        p.correlation
    );
    stays_near(&t, measured);
}

/// What a held-out session measured, in the units of [`TruthScores`]: neutral skin mean and
/// max, all feature points' mean, articulated skin mean and 99th percentile (mm), each
/// parameter's R² under the best linear map (in the order of `params::NAMES`) and the
/// correlations of jaw_open and lip_protrusion.
struct Measured {
    neutral: (f64, f64),
    all_feature_points: f64,
    articulated: (f64, f64),
    r2: [f64; 6],
    correlation: [f64; 2],
}

/// Regression bounds at 1.3 times what was measured: several of these miss the accuracy
/// targets, as the held-out tests' comments say.
fn stays_near(t: &talkinghead::fit::report::TruthScores, m: Measured) {
    recovers_as_measured(&t.parameters, m.r2, m.correlation);
    let checks = [
        ("neutral skin mean", t.neutral_skin.mean_mm, m.neutral.0),
        ("neutral skin max", t.neutral_skin.max_mm, m.neutral.1),
        (
            "all feature points",
            t.neutral_all_feature_points.mean_mm,
            m.all_feature_points,
        ),
        (
            "articulated skin mean",
            t.articulated_skin.mean_mm,
            m.articulated.0,
        ),
        (
            "articulated skin p99",
            t.articulated_skin.p99_mm,
            m.articulated.1,
        ),
    ];
    for (what, value, measured) in checks {
        assert!(
            value <= 1.3 * measured,
            "{what}: {value:.3} mm (measured {measured})"
        );
    }
}

/// The held-out setting on m1's anatomy with seed 7 (measured on 2026-12-24 with the anatomy
/// prior: neutral skin near beads 0.480 / 2.93 mm mean / max against the targets 0.5 / 3.0; all
/// feature points 2.18 mm mean against 1.5, paired ones 2.01, with the markers stuck 1–2 mm
/// off their landmarks; articulated skin 0.517 mm mean, 2.68 mm at the 99th percentile against
/// 2.5; R² jaw_open 0.9994, jaw_advance 0.9448 against 0.95, lip_protrusion 0.9987,
/// lip_opening 0.9951, lip_raise 0.9964, larynx 0.9956; correlation jaw_open 0.9976,
/// lip_protrusion 0.9726).
#[test]
fn a_held_out_harder_session_stays_near_its_measured_accuracy() {
    held_out(
        "m1",
        "held-out",
        7,
        |_| {},
        Measured {
            neutral: (0.480, 2.93),
            all_feature_points: 2.18,
            articulated: (0.517, 2.68),
            r2: [0.999, 0.943, 0.998, 0.990, 0.991, 0.996],
            // lip_protrusion's correlation measured 0.9726 once the jaw's arc was taken out
            // of the lower-teeth markers (0.981 before): a purer jaw_advance takes less of the
            // lips' forward motion with it; its R² stays 0.9987.
            correlation: [0.997, 0.9726],
        },
    );
}

/// The held-out setting on f1's anatomy with seed 21, whose bumps move the mouth's corners
/// (the session on which the generator's lip contacts once threw lip markers 300–800 mm
/// away). Measured on 2026-12-24: neutral skin 0.564 / 3.08 mm, all feature points 1.97 mm
/// (paired 1.99), articulated skin 0.569 / 2.67 mm; R² jaw_open 0.9985, jaw_advance 0.9765,
/// lip_protrusion 0.998, lip_opening 0.9493 against 0.95, lip_raise 0.9895, larynx 0.967;
/// correlation jaw_open 0.9885, lip_protrusion 0.9951.
#[test]
fn a_held_out_session_on_another_anatomy_stays_near_its_measured_accuracy() {
    held_out(
        "f1",
        "held-out-f1",
        21,
        |_| {},
        Measured {
            neutral: (0.564, 3.08),
            all_feature_points: 1.97,
            articulated: (0.569, 2.67),
            r2: [0.9985, 0.9765, 0.998, 0.9493, 0.9895, 0.967],
            correlation: [0.9885, 0.9951],
        },
    );
}

/// The held-out setting on f2's anatomy with seed 13, the worst for the feature points that no
/// marker names: the prior puts the eyes and brows 5–7 mm too low, between the beads (below
/// y = 42 mm) and the skull markers (above 85 mm), where the targets that move the whole head
/// trade with the pose unseen. Measured on 2026-12-24: neutral skin 0.764 /
/// 4.62 mm, all feature points 4.06 mm (paired 2.48; 2.60 without the prior), articulated skin
/// 0.757 / 3.25 mm; R² jaw_open 0.9982, jaw_advance 0.9843, lip_protrusion 0.9992, lip_opening
/// 0.9927, lip_raise 0.9833, larynx 0.9775; correlation jaw_open 0.985, lip_protrusion 0.9938.
#[test]
fn a_held_out_session_on_a_third_anatomy_stays_near_its_measured_accuracy() {
    held_out(
        "f2",
        "held-out-f2",
        13,
        |_| {},
        Measured {
            neutral: (0.764, 4.62),
            all_feature_points: 4.06,
            articulated: (0.757, 3.25),
            r2: [0.9982, 0.9843, 0.9992, 0.9927, 0.9833, 0.9775],
            correlation: [0.985, 0.9938],
        },
    );
}

/// The held-out setting on a face that the anatomy targets do not span: no anatomy, 14 bumps of
/// 2–6 mm, seed 5. Measured on 2026-12-24: neutral skin 0.694 / 6.46 mm, all feature points
/// 2.55 mm (paired 2.48), articulated skin 0.696 / 3.92 mm; R² jaw_open 0.9983, jaw_advance
/// 0.9806, lip_protrusion 0.9976, lip_opening 0.9828, lip_raise 0.9893, larynx 0.9803;
/// correlation jaw_open 0.9885, lip_protrusion 0.9975. The surface between beads misses the
/// bumps by up to 6.5 mm here: this is where the fit is weakest.
#[test]
fn a_held_out_session_the_anatomy_cannot_span_stays_near_its_measured_accuracy() {
    held_out(
        "f1",
        "held-out-bumps",
        5,
        |spec| {
            spec.anatomy.clear();
            spec.bumps.count = 14;
            spec.bumps.amplitude_mm = (2.0, 6.0);
        },
        Measured {
            neutral: (0.694, 6.46),
            all_feature_points: 2.55,
            articulated: (0.696, 3.92),
            r2: [0.9983, 0.9806, 0.9976, 0.9828, 0.9893, 0.9803],
            correlation: [0.9885, 0.9975],
        },
    );
}

/// Regression bounds on parameter recovery: each R² of the best linear map (in the order of
/// `params::NAMES`) and the correlations of jaw_open and lip_protrusion fall short of 1 by at
/// most 1.3 times what was measured.
fn recovers_as_measured(p: &ParameterRecovery, r2: [f64; 6], correlation: [f64; 2]) {
    for (name, measured) in NAMES.iter().zip(r2) {
        assert!(
            1.0 - p.r2[*name] <= 1.3 * (1.0 - measured),
            "{name}: R² {} (measured {measured})",
            p.r2[*name]
        );
    }
    for (name, measured) in ["jaw_open", "lip_protrusion"].iter().zip(correlation) {
        assert!(
            1.0 - p.correlation[*name] <= 1.3 * (1.0 - measured),
            "{name}: correlation {} (measured {measured})",
            p.correlation[*name]
        );
    }
}
