//! Tests of the ARKit rig, solve and files.

use super::*;

#[test]
fn names_are_apples_52_and_live_link_has_them_all() {
    let mut sorted = NAMES.to_vec();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), 52);
    for n in NAMES {
        assert_eq!(
            LIVE_LINK_COLUMNS[..52]
                .iter()
                .filter(|c| index_of(c) == Some(index_of(n).unwrap()))
                .count(),
            1,
            "{n}"
        );
    }
    assert_eq!(index_of("JawOpen"), Some(17));
    assert_eq!(index_of("jawopen"), Some(17));
    assert_eq!(index_of("HeadYaw"), None);
}

#[test]
fn generic_head_has_all_52_under_apples_names() {
    let dir = crate::model::clone::assets_dir().join("generic");
    let g = GenericHead::load(&dir).unwrap();
    for n in NAMES {
        assert!(g.mesh.parts.iter().any(|p| p.target(n).is_some()), "{n}");
    }
}

#[test]
fn timecodes_round_trip() {
    for fps in [60.0, 30.0, 25.0, 29.97] {
        for k in [0u32, 1, 59, 60, 61, 3599, 3600 * 60 + 7] {
            let t = k as f64 / fps;
            let back = parse_timecode(&timecode(t, fps), fps).unwrap();
            assert!(
                (back - t).abs() < 2e-3 / fps,
                "{fps} {k}: {} → {back}",
                timecode(t, fps)
            );
        }
    }
    assert_eq!(timecode(1.5, 60.0), "00:00:01:30.000");
    assert!(parse_timecode("00:00:01:45.000", 30.0)
        .unwrap_err()
        .contains("--fps"));
}

#[test]
fn bounded_least_squares_matches_brute_force() {
    // Three columns in 4-space; the unbounded optimum is outside the box.
    let u = [
        [1.0, 0.2, 0.0],
        [0.0, 1.0, 0.5],
        [0.3, 0.0, 1.0],
        [0.1, 0.4, 0.2],
    ];
    let y = [2.0, -0.5, 0.4, 0.3];
    let n = 3;
    let mut g = vec![0.0; 9];
    let mut c = vec![0.0; 3];
    for r in 0..4 {
        for i in 0..n {
            c[i] += u[r][i] * y[r];
            for j in 0..n {
                g[i * n + j] += u[r][i] * u[r][j];
            }
        }
    }
    let w = bounded_least_squares(n, &g, &c, &[true; 3]);
    let cost = |w: &[f64]| -> f64 {
        (0..4)
            .map(|r| ((0..n).map(|i| u[r][i] * w[i]).sum::<f64>() - y[r]).powi(2))
            .sum()
    };
    let best = cost(&w);
    let steps = 50;
    for a in 0..=steps {
        for b in 0..=steps {
            for d in 0..=steps {
                let v = [
                    a as f64 / steps as f64,
                    b as f64 / steps as f64,
                    d as f64 / steps as f64,
                ];
                assert!(cost(&v) >= best - 1e-9, "{v:?} beats {w:?}");
            }
        }
    }
    assert!(w.iter().all(|x| (0.0..=1.0).contains(x)));
    assert_eq!(w[0], 1.0, "{w:?}");
}

#[test]
fn jacobians_of_a_similarity_are_exact() {
    // A tetrahedron rotated about z by 30°, scaled by 1.2 and moved.
    let src = [
        [0.0, 0.0, 0.0],
        [10.0, 0.0, 0.0],
        [0.0, 10.0, 0.0],
        [0.0, 0.0, 10.0f32],
    ];
    let idx = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3];
    let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
    let m = [
        [1.2 * c, -1.2 * s, 0.0],
        [1.2 * s, 1.2 * c, 0.0],
        [0.0, 0.0, 1.2],
    ];
    let dst: Vec<[f32; 3]> = src
        .iter()
        .map(|p| {
            std::array::from_fn(|r| {
                (m[r][0] * p[0] as f64 + m[r][1] * p[1] as f64 + m[r][2] * p[2] as f64) as f32 + 5.0
            })
        })
        .collect();
    for j in vertex_jacobians(&src, &dst, &idx) {
        for r in 0..3 {
            for k in 0..3 {
                assert!((j[r][k] - m[r][k]).abs() < 1e-5, "{j:?}");
            }
        }
    }
}

fn csv(text: &str, missing: bool) -> Result<ArkitFrames, ArkitError> {
    read_live_link_from(
        Path::new("take.csv"),
        text.as_bytes(),
        &ReadOptions {
            fps: 60.0,
            missing_as_zero: missing,
        },
    )
}

#[test]
fn live_link_csv_round_trips() {
    let mut w = [0.0; N_ARKIT];
    w[17] = 0.5;
    w[15] = 0.25;
    w[22] = 1.0;
    let frames = ArkitFrames {
        times: vec![0.0, 1.0 / 60.0, 2.0 / 60.0],
        weights: vec![[0.0; N_ARKIT], w, w],
    };
    let mut bytes = Vec::new();
    write_live_link_csv(&frames, 60.0, &mut bytes).unwrap();
    let text = String::from_utf8(bytes).unwrap();
    assert!(
        text.starts_with("Timecode,BlendShapeCount,EyeBlinkLeft,"),
        "{text}"
    );
    let back = csv(&text, false).unwrap();
    assert_eq!(back.weights.len(), 3);
    for (a, b) in back.times.iter().zip(&frames.times) {
        assert!((a - b).abs() < 1e-6);
    }
    assert_eq!(back.weights[1], w);
}

#[test]
fn bad_csvs_say_where_and_what() {
    let err = csv("Time,JawOpen\n0,0.5\n", true).unwrap_err().to_string();
    assert!(
        err.starts_with("take.csv:1:") && err.contains("Timecode"),
        "{err}"
    );
    let err = csv(
        "Timecode,BlendShapeCount,JawOpen\n00:00:00:00.000,61,0.5\n",
        false,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.starts_with("take.csv:1:") && err.contains("no column EyeBlinkLeft"),
        "{err}"
    );
    let good = "Timecode,BlendShapeCount,JawOpen\n00:00:00:00.000,61,0.5\n";
    assert_eq!(csv(good, true).unwrap().weights[0][17], 0.5);
    let err = csv(&format!("{good}00:00:00:01.000,61,NaN\n"), true)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("take.csv:3:") && err.contains("JawOpen") && err.contains("finite"),
        "{err}"
    );
    let err = csv(&format!("{good}00:00:00:01.000,61,1.7\n"), true)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("take.csv:3:") && err.contains("outside 0..1"),
        "{err}"
    );
    let err = csv(&format!("{good}00:00:00:01.000,61\n"), true)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("take.csv:3:") && err.contains("columns"),
        "{err}"
    );
    let err = csv(&format!("{good}00:00:00:00.000,61,0.2\n"), true)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("take.csv:3:") && err.contains("increase"),
        "{err}"
    );
    let err = csv(&format!("{good}yesterday,61,0.2\n"), true)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("take.csv:3:") && err.contains("timecode"),
        "{err}"
    );
}
