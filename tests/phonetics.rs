//! The phonetics checks on hand-made scripts in every format (tests/data/phonetics/, written by
//! make_fixtures.py in the tools' own layouts): closures at bilabials, lip raise at [f v], jaw
//! for [a] against [i], protrusion for [u o y] against [i], closure in a 40 ms [p], rounding
//! anticipated in [istry]; the errors with file and line; and properties of every trajectory.

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use talkinghead::params::{Param, Params};
use talkinghead::phonetics::alphabet::to_sampa;
use talkinghead::phonetics::inventory::{self, Class};
use talkinghead::phonetics::{
    load_script, ron_script, Alphabet, BuildOptions, CoarticulationModel, LoadOptions, ParamSource,
    Phone, PhonemeScript, ScriptError, TargetTable, Trajectory,
};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/phonetics")
        .join(name)
}

fn load(name: &str) -> PhonemeScript {
    load_script(&data(name), &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn build(script: &PhonemeScript) -> Trajectory {
    Trajectory::new(
        script,
        &TargetTable::default_speaker(),
        &CoarticulationModel::default(),
        &BuildOptions::default(),
    )
    .unwrap()
}

fn class_of(script: &PhonemeScript, p: &Phone) -> Class {
    let s = to_sampa(&p.phone, script.alphabet, &script.language);
    if p.is_pause() {
        return Class::Pause;
    }
    inventory::info(&s)
        .map(|i| i.class)
        .unwrap_or_else(|| panic!("unknown {s}"))
}

fn value(traj: &Trajectory, t: f64, p: Param) -> f64 {
    traj.at(t)[p.index()]
}

/// For each phone of `classes`, its centre value of `param` against the nearest vowel on each
/// side (within the same stretch of speech): (phone, value, neighbour values).
fn against_neighbours(
    script: &PhonemeScript,
    traj: &Trajectory,
    classes: &[Class],
    param: Param,
) -> Vec<(String, f64, Vec<f64>)> {
    let ph = &script.phones;
    let mut out = Vec::new();
    for (i, p) in ph.iter().enumerate() {
        if !classes.contains(&class_of(script, p)) {
            continue;
        }
        let mut neighbours = Vec::new();
        for dir in [-1i64, 1] {
            let mut j = i as i64 + dir;
            while j >= 0 && (j as usize) < ph.len() {
                let q = &ph[j as usize];
                let c = class_of(script, q);
                if c == Class::Pause {
                    break;
                }
                if c.is_vowel() {
                    neighbours.push(value(traj, q.centre(), param));
                    break;
                }
                j += dir;
            }
        }
        out.push((p.phone.clone(), value(traj, p.centre(), param), neighbours));
    }
    out
}

const FIXTURES: &[&str] = &[
    "bonjour_long.TextGrid",
    "bonjour_utf16.TextGrid",
    "istry.TextGrid",
    "istri.TextGrid",
    "papa.pho",
    "hello.lab",
    "short_p.lab",
    "bonjour.ron",
];

#[test]
fn every_format_reads() {
    let long = load("bonjour_long.TextGrid");
    let utf16 = load("bonjour_utf16.TextGrid");
    assert_eq!(long.alphabet, Alphabet::Sampa);
    assert_eq!(utf16.alphabet, Alphabet::Ipa);
    assert_eq!(long.language, "fr");
    assert_eq!(long.phones.len(), utf16.phones.len());
    for (a, b) in long.phones.iter().zip(&utf16.phones) {
        assert_eq!(to_sampa(&b.phone, Alphabet::Ipa, &utf16.language), a.phone);
        assert_eq!((a.start, a.end), (b.start, b.end));
    }
    let hello = load("hello.lab");
    assert_eq!(hello.language, "en");
    assert_eq!(hello.phones[2].phone, "@");
    assert!((hello.phones[1].start - 0.095).abs() < 1e-9);
    let hts = load("short_p.lab");
    assert_eq!(hts.phones[2].phone, "p");
    assert!((hts.phones[2].duration() - 0.04).abs() < 1e-9);
    let ron = load("bonjour.ron");
    assert_eq!(ron.audio, Some(data("bonjour.wav")));
    let pho = load("papa.pho");
    assert_eq!(pho.phones[1].phone, "p");
    for f in FIXTURES {
        let s = load(f);
        assert!(s.duration() > 0.5, "{f}");
        build(&s);
    }
}

#[test]
fn ron_round_trip_of_every_fixture() {
    let dir = std::env::temp_dir().join(format!("th-phon-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for f in FIXTURES {
        let s = load(f);
        let out = dir.join("script.ron");
        ron_script::write(&s, &out).unwrap();
        let back = load_script(&out, &LoadOptions::default()).unwrap();
        assert_eq!(back.phones, s.phones, "{f}");
        assert_eq!(back.alphabet, s.alphabet, "{f}");
        assert_eq!(back.language, s.language, "{f}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn lips_close_at_every_bilabial() {
    for f in FIXTURES {
        let s = load(f);
        let t = build(&s);
        for (ph, v, ns) in against_neighbours(&s, &t, &[Class::Bilabial], Param::LipOpening) {
            for n in ns {
                assert!(
                    v <= n - 0.3,
                    "{f}: [{ph}] lip_opening {v:.2} vs vowel {n:.2}"
                );
            }
        }
    }
}

#[test]
fn lower_lip_rises_at_labiodentals() {
    let mut seen = 0;
    for f in FIXTURES {
        let s = load(f);
        let t = build(&s);
        for (ph, v, ns) in against_neighbours(&s, &t, &[Class::Labiodental], Param::LipRaise) {
            seen += 1;
            assert!(v >= 1.0, "{f}: [{ph}] lip_raise {v:.2}");
            for n in ns {
                assert!(v >= n + 0.5, "{f}: [{ph}] lip_raise {v:.2} vs vowel {n:.2}");
            }
        }
    }
    assert!(seen >= 5);
}

fn centres_of(s: &PhonemeScript, t: &Trajectory, sampa: &[&str], p: Param) -> Vec<f64> {
    s.phones
        .iter()
        .filter(|ph| sampa.contains(&to_sampa(&ph.phone, s.alphabet, &s.language).as_str()))
        .map(|ph| value(t, ph.centre(), p))
        .collect()
}

#[test]
fn jaw_for_a_and_protrusion_for_rounded_vowels_against_i() {
    let mut compared = 0;
    for f in FIXTURES {
        let s = load(f);
        let t = build(&s);
        let i = centres_of(&s, &t, &["i", "i:"], Param::JawOpen);
        let a = centres_of(&s, &t, &["a"], Param::JawOpen);
        let i_max = i.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        for v in &a {
            assert!(*v >= i_max + 0.3, "{f}: [a] jaw {v:.2} vs [i] {i_max:.2}");
            compared += 1;
        }
        let ip = centres_of(&s, &t, &["i", "i:"], Param::LipProtrusion);
        let ip_max = ip.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        for v in centres_of(&s, &t, &["u", "o", "y", "u:"], Param::LipProtrusion) {
            assert!(v >= ip_max + 0.5, "{f}: rounded {v:.2} vs [i] {ip_max:.2}");
            compared += 1;
        }
    }
    assert!(compared >= 10);
}

#[test]
fn closure_is_reached_in_a_40_ms_p() {
    let s = load("short_p.lab");
    let t = build(&s);
    let target = TargetTable::default_speaker().map["p"].params[Param::LipOpening.index()];
    let mut n = 0;
    for ph in s.phones.iter().filter(|p| p.phone == "p") {
        assert!((ph.duration() - 0.04).abs() < 1e-9);
        let v = value(&t, ph.centre(), Param::LipOpening);
        assert!((v - target).abs() < 1e-9, "closure {v} != {target}");
        n += 1;
    }
    assert_eq!(n, 3);
}

#[test]
fn rounding_is_anticipated_across_consonants() {
    let y = load("istry.TextGrid");
    let i = load("istri.TextGrid");
    assert_eq!(y.alphabet, Alphabet::Ipa);
    let s_centre = |sc: &PhonemeScript| sc.phones.iter().find(|p| p.phone == "s").unwrap().centre();
    let py = value(&build(&y), s_centre(&y), Param::LipProtrusion);
    let pi = value(&build(&i), s_centre(&i), Param::LipProtrusion);
    assert!(
        py >= pi + 0.3,
        "protrusion at [s]: istry {py:.2}, istri {pi:.2}"
    );
}

#[test]
fn pauses_relax_to_rest() {
    let s = PhonemeScript {
        language: "fr".into(),
        alphabet: Alphabet::Sampa,
        audio: None,
        phones: vec![
            Phone {
                phone: "a".into(),
                start: 0.0,
                end: 0.2,
            },
            Phone {
                phone: "_".into(),
                start: 0.2,
                end: 1.2,
            },
            Phone {
                phone: "u".into(),
                start: 1.2,
                end: 1.4,
            },
        ],
    };
    let t = build(&s);
    for v in t.at(0.7) {
        assert!(v.abs() < 0.01, "{:?}", t.at(0.7));
    }
}

fn expect_error(name: &str, line: usize, check: fn(&ScriptError) -> bool) {
    let e = load_script(&data(name), &LoadOptions::default()).unwrap_err();
    assert!(check(&e), "{name}: {e}");
    let msg = e.to_string();
    if line > 0 {
        assert!(msg.contains(&format!("{name}:{line}:")), "{name}: {msg}");
    } else {
        assert!(msg.contains(name), "{name}: {msg}");
    }
}

#[test]
fn bad_files_give_file_and_line() {
    expect_error("bad_overlap.lab", 3, |e| {
        matches!(e, ScriptError::Overlap { .. })
    });
    expect_error("bad_unsorted.lab", 3, |e| {
        matches!(e, ScriptError::Unsorted { .. })
    });
    expect_error("bad_number.pho", 2, |e| {
        matches!(e, ScriptError::BadNumber { .. })
    });
    expect_error("bad_zero.pho", 3, |e| {
        matches!(e, ScriptError::NonPositiveDuration { .. })
    });
    expect_error("bad_overlap.TextGrid", 24, |e| {
        matches!(e, ScriptError::Overlap { .. })
    });
    expect_error("bad_number.TextGrid", 17, |e| {
        matches!(e, ScriptError::BadNumber { .. })
    });
    expect_error("bad_empty_tier.TextGrid", 8, |e| {
        matches!(e, ScriptError::EmptyTier { .. })
    });
    expect_error("bad_points_only.TextGrid", 0, |e| {
        matches!(e, ScriptError::NoIntervalTier { .. })
    });
    expect_error("bad_not_textgrid.TextGrid", 1, |e| {
        matches!(e, ScriptError::NotFormat { .. })
    });
}

#[test]
fn unknown_phonemes_fail_unless_lenient() {
    let mut s = load("papa.pho");
    s.phones[1].phone = "p_h".into();
    s.phones[3].phone = "p_h".into();
    s.phones[4].phone = "G".into();
    let table = TargetTable::default_speaker();
    let model = CoarticulationModel::default();
    let e = Trajectory::new(&s, &table, &model, &BuildOptions::default()).unwrap_err();
    assert!(e.to_string().contains("p_h"), "{e}");
    assert!(e.to_string().contains("known phonemes are"), "{e}");
    let t = Trajectory::new(&s, &table, &model, &BuildOptions { lenient: true }).unwrap();
    assert_eq!(t.warnings().len(), 2, "{:?}", t.warnings());
    // mapped by class: the aspirated [p] still closes the lips
    let v = value(&t, s.phones[1].centre(), Param::LipOpening);
    assert!(v < -1.4, "{v}");
}

#[test]
fn the_smoothness_check_sees_a_kink() {
    // Negative control for `trajectories_are_c1`: Cohen–Massaro's own exponent c = 1 has a cusp
    // at each core, which the second-difference measure must catch (the model refuses c = 1).
    let s = load("papa.pho");
    let mut model = CoarticulationModel::default();
    for d in model.classes.values_mut() {
        d.exponent = 1.0;
    }
    assert!(model.check().is_err());
    let t = Trajectory::new(
        &s,
        &TargetTable::default_speaker(),
        &model,
        &BuildOptions::default(),
    )
    .unwrap();
    let h = 1e-6;
    let worst = s
        .phones
        .iter()
        .map(|p| {
            let c = p.centre();
            let (a, b, d) = (t.at(c - h), t.at(c), t.at(c + h));
            (0..6)
                .map(|i| ((a[i] - 2.0 * b[i] + d[i]) / h).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    assert!(worst > 0.2, "largest slope jump {worst}");
}

// ---- properties ----

const SYMBOLS: &[&str] = &[
    "_", "a", "i", "u", "y", "o", "e", "E", "O", "2", "9", "@", "o~", "a~", "p", "b", "m", "f",
    "v", "t", "d", "n", "s", "z", "S", "Z", "k", "g", "l", "R", "j", "w", "H", "aI", "T", "r",
];

fn arb_script() -> impl Strategy<Value = PhonemeScript> {
    prop::collection::vec(
        (
            0..SYMBOLS.len(),
            0.01f64..0.4,
            prop::bool::weighted(0.1),
            0.0f64..0.3,
        ),
        1..25,
    )
    .prop_map(|items| {
        let mut t = 0.0;
        let mut phones = Vec::new();
        for (k, d, gap, g) in items {
            if gap {
                t += g;
            }
            phones.push(Phone {
                phone: SYMBOLS[k].to_string(),
                start: t,
                end: t + d,
            });
            t += d;
        }
        PhonemeScript {
            language: "fr".into(),
            alphabet: Alphabet::Sampa,
            audio: None,
            phones,
        }
    })
}

fn target_range() -> (Params, Params) {
    let table = TargetTable::default_speaker();
    let mut lo = [0.0; 6];
    let mut hi = [0.0; 6];
    for t in table.map.values() {
        for i in 0..6 {
            lo[i] = f64::min(lo[i], t.params[i]);
            hi[i] = f64::max(hi[i], t.params[i]);
        }
    }
    (lo, hi)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn trajectories_are_finite_in_range_and_sampling_independent(script in arb_script(), fps in 10.0f64..400.0) {
        let t = build(&script);
        let (lo, hi) = target_range();
        let rows = t.sample(fps);
        prop_assert_eq!(rows.len(), talkinghead::phonetics::frame_count(script.duration(), fps));
        for (k, (time, p)) in rows.iter().enumerate() {
            prop_assert_eq!(*time, k as f64 / fps);
            for i in 0..6 {
                prop_assert!(p[i].is_finite());
                prop_assert!(p[i] >= lo[i] - 1e-9 && p[i] <= hi[i] + 1e-9, "{} = {} outside [{}, {}]", i, p[i], lo[i], hi[i]);
            }
        }
        // Sampling at another rate gives the same values at the shared instants.
        let fine = t.sample(fps * 3.0);
        for (k, (time, p)) in rows.iter().enumerate().step_by(7) {
            let (tf, pf) = fine[3 * k];
            prop_assert!((tf - time).abs() < 1e-9);
            for i in 0..6 {
                prop_assert!((pf[i] - p[i]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn trajectories_are_c1(script in arb_script(), u in prop::collection::vec(0.0f64..1.0, 20)) {
        // A jump in the first derivative shows as a second difference of order h (not h²).
        let t = build(&script);
        let d = script.duration();
        let h = 1e-6;
        let mut times: Vec<f64> = u.iter().map(|u| u * d).collect();
        // the boundaries, cores' edges and window ends are where a kink would be
        for p in &script.phones {
            times.push(p.start);
            times.push(p.centre());
            times.push(p.end - 0.05);
        }
        for time in times {
            let (a, b, c) = (t.at(time - h), t.at(time), t.at(time + h));
            for i in 0..6 {
                let jump = (a[i] - 2.0 * b[i] + c[i]) / h;
                prop_assert!(jump.abs() < 0.2, "param {} at t = {}: slope jump {}", i, time, jump);
            }
        }
    }
}
