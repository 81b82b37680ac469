//! The neutral match on a synthetic session (step 3 of the fit): the generic head matched onto f1's
//! neutral markers (noise 0.1 mm) lies within 0.5 mm mean, 3 mm max of the true skin near the
//! markers, its feature points within 1.3 mm mean of the true ones; with Rw > 0 the feature points
//! come closer than with Rw = 0.

use std::path::{Path, PathBuf};

// Each includer uses a part of the shared scaffolding.
#[allow(dead_code)]
#[path = "common/synthetic_neutral.rs"]
mod synthetic_neutral;
use synthetic_neutral::SyntheticNeutral;
use talkinghead::fit::matching::{match_mesh, MatchOptions};
use talkinghead::synth::{generate, SynthSpec};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn neutral_match_of_f1_meets_the_issue_bounds() {
    let out = std::env::temp_dir().join(format!("th-match-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let mut spec = SynthSpec::load(&repo().join("assets/synth/f1.ron")).unwrap();
    // The stock marker layout; a short corpus and no photos keep the generation quick.
    spec.corpus = Some(vec!["neutral".into(), "a".into(), "i".into(), "u".into()]);
    spec.appearance.texture_size = 32;
    spec.appearance.photos = false;
    generate(
        &spec,
        Path::new("f1.ron"),
        &repo().join("assets/generic"),
        &out,
        &mut |_, _, _| {},
    )
    .unwrap();
    let data = SyntheticNeutral::load(&out, &repo().join("assets/generic"), 0.1, 3).unwrap();
    let input = data.input();
    let mut feature = Vec::new();
    for rw in [0.0, 1.0] {
        let options = MatchOptions {
            rw,
            ..MatchOptions::default()
        };
        let mut seen = 0;
        let r = match_mesh(&input, &options, &mut |_| seen += 1).unwrap();
        assert_eq!(seen, r.history.len());
        let last = r.history.last().unwrap();
        let first = r.history[0];
        assert!(
            last.all_mean_mm < first.all_mean_mm / 2.0,
            "{first:?} → {last:?}"
        );
        assert!(last.levels > 1 && last.cubes > last.levels);
        let s = data.score(&r.positions, false);
        eprintln!("rw {rw}: {last:?}\n  {s:?}");
        if rw > 0.0 {
            assert!(s.skin_mean_mm < 0.5, "{s:?}");
            assert!(s.skin_max_mm < 3.0, "{s:?}");
            assert!(s.markers_mean_mm < 0.5, "{s:?}");
            assert!(s.markers_max_mm < 3.0, "{s:?}");
            assert!(s.feature_mean_mm < 1.3, "{s:?}");
        }
        feature.push((last.feature_mean_mm, s.feature_mean_mm));
    }
    assert!(feature[1].0 < feature[0].0, "{feature:?}");
    assert!(feature[1].1 < feature[0].1, "{feature:?}");
    let _ = std::fs::remove_dir_all(&out);
}
