//! MPEG-4 FAP streams in and out : export then import recovers the trajectory;
//! a second speaker's stream drives the default speaker by the amount FAPU normalisation
//! predicts; a foreign file with other FAPs is read, those ignored; bad files are clear errors.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use talkinghead::model::clone::{default_speaker_dir, read_speaker_file, SKIN};
use talkinghead::model::glb::{read_glb, write_glb};
use talkinghead::mpeg4::{FapFile, FapMap};
use talkinghead::phonetics::{self, read_csv, LoadOptions, ParamSource};
use talkinghead::Params;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("th-fap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/phonetics/bonjour.ron")
}

fn fap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .arg("fap")
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The script's trajectory on the default speaker, sampled at `fps`.
fn trajectory(fps: f64) -> Vec<Params> {
    let speaker = phonetics::SpeakerModel::load(&default_speaker_dir()).unwrap();
    let src = phonetics::open(&script(), &LoadOptions::default(), Some(&speaker), false).unwrap();
    src.params.sample(fps).into_iter().map(|(_, a)| a).collect()
}

#[test]
fn export_then_import_recovers_the_trajectory() {
    let out = tmp("bonjour.fap");
    let csv = tmp("bonjour.csv");
    let o = fap(&[
        "export",
        script().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--fps",
        "25",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let want = trajectory(25.0);
    assert!(
        text.starts_with(&format!("2.1 bonjour 25 {}\n", want.len())),
        "{text}"
    );
    let o = fap(&["import", out.to_str().unwrap(), "-o", csv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("larynx has no MPEG-4 FAP"),
        "{}",
        stderr(&o)
    );
    let back = read_csv(&csv).unwrap();
    assert_eq!(back.values.len(), want.len());
    for (k, t) in back.times.iter().enumerate() {
        assert!((t - k as f64 / 25.0).abs() < 1e-9);
    }
    let names = talkinghead::params::NAMES;
    // FAP values are integers, so each is off by up to half a unit. The import is linear in the
    // values (a = S v, least squares over the map's FAPs), so rounding moves parameter p by at
    // most half of Σ_j |S_pj|: the columns of S are the solutions for one FAP at 1, the rest 0.
    let map = FapMap::load(&default_speaker_dir()).unwrap();
    let numbers: Vec<u8> = map.faps(&[0.0; 6]).iter().map(|&(n, _)| n).collect();
    let mut bound = [0.0f64; 6];
    for &j in &numbers {
        let unit: BTreeMap<u8, f64> = numbers
            .iter()
            .map(|&n| (n, if n == j { 1.0 } else { 0.0 }))
            .collect();
        let (column, _, _) = map.solve(&unit);
        for (b, c) in bound.iter_mut().zip(column) {
            *b += 0.5 * c.abs();
        }
    }
    // What the import gives for the unrounded values of each frame: the trajectory but for what
    // the larynx, which no FAP carries, moves in the other parameters' FAPs.
    let unrounded: Vec<Params> = want
        .iter()
        .map(|a| map.solve(&map.faps(a).into_iter().collect()).0)
        .collect();
    for p in 0..5 {
        let errs: Vec<f64> = unrounded
            .iter()
            .zip(&back.values)
            .map(|(a, b)| (a[p] - b[p]).abs())
            .collect();
        let leak = want
            .iter()
            .zip(&unrounded)
            .map(|(a, b)| (a[p] - b[p]).abs())
            .fold(0.0, f64::max);
        let max = errs.iter().cloned().fold(0.0, f64::max);
        let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
        let range = want.iter().map(|a| a[p].abs()).fold(0.0, f64::max);
        println!(
            "{:>15}: max |error| {max:.4}, RMS {rms:.4} (largest |value| {range:.3}; rounding \
             bound {:.4}; the larynx's share {leak:.4})",
            names[p], bound[p]
        );
        assert!(
            max <= bound[p] + 1e-9,
            "{}: max error {max}, more than the FAPs' rounding can make ({})",
            names[p],
            bound[p]
        );
        // No FAP carries the larynx: on the fitted default speaker its share in the other
        // parameters is at most 0.039 (lip_raise), 0.011 elsewhere.
        assert!(leak < 0.05, "{}: the larynx's share {leak}", names[p]);
    }
    assert!(back.values.iter().all(|a| a[5] == 0.0), "larynx at rest");
}

/// A second speaker made from the default one: its skin stretched by (1.08, 1.2, 1.2) about the
/// bite-plane origin (deltas too) and its jaw opening 1.4 times wider per unit, with no `fapu`
/// in its speaker.ron (measured from the FDPs).
fn second_speaker(dir: &Path) {
    let a = default_speaker_dir();
    std::fs::create_dir_all(dir).unwrap();
    let mut mesh = read_glb(&a.join("clone.glb")).unwrap();
    let s = [1.08f32, 1.2, 1.2];
    let skin = mesh.part_mut(SKIN).unwrap();
    for p in &mut skin.positions {
        for i in 0..3 {
            p[i] *= s[i];
        }
    }
    for (k, t) in skin.targets.iter_mut().enumerate() {
        let gain = if k == 0 { 1.4 } else { 1.0 };
        for d in &mut t.deltas {
            for i in 0..3 {
                d[i] *= s[i] * gain;
            }
        }
    }
    write_glb(&mesh, &dir.join("clone.glb")).unwrap();
    let mut file = read_speaker_file(&a.join("speaker.ron")).unwrap();
    file.name = "stretched".into();
    file.fapu = None;
    std::fs::write(
        dir.join("speaker.ron"),
        ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::default()).unwrap(),
    )
    .unwrap();
}

#[test]
fn another_speakers_jaw_opens_ours_by_the_fapu_ratio() {
    let b_dir = tmp("speaker-b");
    second_speaker(&b_dir);
    let a = FapMap::load(&default_speaker_dir()).unwrap();
    let b = FapMap::load(&b_dir).unwrap();
    assert!(b.fapu_measured && !a.fapu_measured);
    // By hand: MNS0 = y(9.15) − y(2.2) and MW0 = x(8.3) − x(8.4) stretch with the face.
    assert!(
        (b.fapu.mns0 / a.fapu.mns0 - 1.2).abs() < 1e-3,
        "{:?}",
        b.fapu
    );
    assert!(
        (b.fapu.mw0 / a.fapu.mw0 - 1.08).abs() < 1e-3,
        "{:?}",
        b.fapu
    );

    // Speaker B opens its jaw (1 unit of B's jaw_open); the stream goes through the file format.
    let stream = b.export(&[[0.0; 6], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]], 25.0, "b");
    let path = tmp("b.fap");
    stream.write(&path).unwrap();
    let stream = FapFile::read(&path).unwrap();
    let open_jaw_b = stream.frames[1].values[&3];

    // B's chin (FDP 2.1) drops d_B mm: open_jaw = d_B / (MNS0_B / 1024).
    let chin = |m: &FapMap| m.rows.iter().find(|r| r.def.number == 3).unwrap().gains[0];
    let mm_per_unit = |m: &FapMap| m.fapu.mns0 / 1024.0;
    let drop_b = chin(&b) * mm_per_unit(&b);
    assert!((open_jaw_b - drop_b / mm_per_unit(&b)).abs() <= 0.5);

    // On A the same open_jaw means a chin drop of open_jaw · MNS0_A / 1024 mm.
    let imported = a.import(&stream);
    let (_, a_params) = imported.rows[1];
    let drop_a = a_params[0] * chin(&a) * mm_per_unit(&a);
    let predicted = open_jaw_b * mm_per_unit(&a);
    println!(
        "B: chin drop {drop_b:.3} mm, open_jaw {open_jaw_b} (MNS0_B {:.3} mm); \
         A: jaw_open {:.4}, chin drop {drop_a:.3} mm, predicted {predicted:.3} mm \
         (MNS0_A {:.3} mm); residual RMS {:.3} FAP units",
        b.fapu.mns0, a_params[0], a.fapu.mns0, imported.residual_rms
    );
    assert!(
        (drop_a - predicted).abs() < 0.01 * predicted.abs(),
        "{drop_a} vs {predicted}"
    );
    // B's jaw moves 1.4 times as far per unit, in its own FAPU: A's jaw_open is 1.4.
    assert!((a_params[0] - 1.4).abs() < 0.02, "{a_params:?}");
    // The fitted speaker's parameters are not orthogonal in FAP space: a little leaks (0.026
    // into lip_raise measured).
    assert!(a_params[1..].iter().all(|v| v.abs() < 0.05), "{a_params:?}");
    // The mm the chin moves differ by MNS0_A / MNS0_B, not 1:1.
    assert!((drop_a / drop_b - a.fapu.mns0 / b.fapu.mns0).abs() < 0.01);
    assert_eq!(imported.rows[0].1, [0.0; 6]);
}

#[test]
fn a_foreign_file_with_other_faps_is_read_and_those_ignored() {
    let a = FapMap::load(&default_speaker_dir()).unwrap();
    // A stream from another source: viseme (1), eyelids (19–22), eyebrows (31–36), head
    // rotation (48–50), and open_jaw (3) with the outer lip corners (53, 54) in between.
    let set = [
        1usize, 3, 19, 20, 21, 22, 31, 32, 33, 34, 35, 36, 48, 49, 50, 53, 54,
    ];
    let mask: Vec<&str> = (1..=68)
        .map(|i| if set.contains(&i) { "1" } else { "0" })
        .collect();
    let mut text = String::from("# from another encoder\n2.1 foreign.fap 30 3\n");
    let jaw = [0.0, 1.0, 0.5];
    for (k, j) in jaw.iter().enumerate() {
        let f = a.faps(&[*j, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let v: BTreeMap<u8, f64> = f.into_iter().collect();
        text.push_str(&mask.join(" "));
        text.push('\n');
        text.push_str(&format!(
            "{k} 3 7 50 0 {} -80 -80 40 40 120 110 130 120 100 90 300 -200 150 {} {}\n",
            v[&3].round(),
            v[&53].round(),
            v[&54].round()
        ));
    }
    let path = tmp("foreign.fap");
    std::fs::write(&path, &text).unwrap();
    let file = FapFile::read(&path).unwrap();
    assert_eq!(file.frames.len(), 3);
    assert_eq!(file.frames[1].viseme, Some([3.0, 7.0, 50.0, 0.0]));
    let imp = a.import(&file);
    assert_eq!(
        imp.used.iter().copied().collect::<Vec<_>>(),
        vec![3, 53, 54]
    );
    let ignored: Vec<u8> = imp.ignored.iter().copied().collect();
    assert_eq!(
        ignored,
        vec![1, 19, 20, 21, 22, 31, 32, 33, 34, 35, 36, 48, 49, 50]
    );
    for (k, j) in jaw.iter().enumerate() {
        let jaw_open = imp.rows[k].1[0];
        assert!((jaw_open - j).abs() < 0.1, "frame {k}: {:?}", imp.rows[k].1);
        assert!((imp.rows[k].0 - k as f64 / 30.0).abs() < 1e-12);
    }
    // And through the CLI: the ignored FAPs are named.
    let csv = tmp("foreign.csv");
    let o = fap(&[
        "import",
        path.to_str().unwrap(),
        "-o",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("FAPs ignored: 1 viseme, 19,"),
        "{}",
        stderr(&o)
    );
    assert_eq!(read_csv(&csv).unwrap().values.len(), 3);
}

#[test]
fn bad_files_are_one_sentence_errors() {
    let mask = (1..=68)
        .map(|i| if i == 3 || i == 4 { "1" } else { "0" })
        .collect::<Vec<_>>()
        .join(" ");
    let cases = [
        (
            "header.fap",
            "3.0 x 25 1\n".to_string(),
            "header.fap:1: the header is `3.0 x 25 1`; expected `2.1 NAME FRAMERATE NFRAMES`",
        ),
        (
            "mask.fap",
            "2.1 x 25 1\n1 1 0\n0 1 2\n".to_string(),
            "mask.fap:2: the frame mask has 3 fields; expected 68 bits",
        ),
        (
            "count.fap",
            format!("2.1 x 25 1\n{mask}\n0 1 2 3\n"),
            "count.fap:3: frame 0 has 3 values but its mask (line 2) asks for 2",
        ),
        (
            "number.fap",
            format!("2.1 x 25 1\n{mask}\n0 1 two\n"),
            "number.fap:3: `two` is not a number",
        ),
        (
            "order.fap",
            format!("2.1 x 25 9\n{mask}\n4 1 2\n{mask}\n3 1 2\n"),
            "order.fap:5: frame 3 comes after frame 4; frame numbers must increase",
        ),
    ];
    for (name, text, want) in cases {
        let path = tmp(name);
        std::fs::write(&path, text).unwrap();
        let o = fap(&[
            "import",
            path.to_str().unwrap(),
            "-o",
            tmp("x.csv").to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(1), "{name}");
        let e = stderr(&o);
        assert!(e.contains(want), "{name}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{name}: {e}");
    }
}

/// The synthetic truth clone of `assets/synth/m1.ron` (another anatomy and recruitment) as
/// speaker B, with its FAPU measured on its own mesh: B's jaw opening drives the default
/// speaker's jaw so that A's open_jaw, in A's MNS units, is close to B's (the least squares
/// weighs all the lip FAPs too, and B's lips do not move as A's do, so not exactly).
#[test]
fn the_synthetic_speakers_jaw_opens_the_default_one() {
    let dir = tmp("synth-m1");
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/synth/m1.ron");
    let o = Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .args(["synth", spec.to_str().unwrap(), "-o", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let clone = dir.join("truth/clone");
    let ron_path = clone.join("speaker.ron");
    let mut file = read_speaker_file(&ron_path).unwrap();
    file.fapu = None;
    std::fs::write(
        &ron_path,
        ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::default()).unwrap(),
    )
    .unwrap();
    let a = FapMap::load(&default_speaker_dir()).unwrap();
    let b = FapMap::load(&clone).unwrap();
    let stream = b.export(&[[0.0; 6], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]], 25.0, "m1");
    let open_jaw_b = stream.frames[1].values[&3];
    let imported = a.import(&stream);
    let a_params = imported.rows[1].1;
    let open_jaw_a = a.faps(&a_params)[0].1;
    let chin_mm = |m: &FapMap, v: f64| v * m.fapu.mns0 / 1024.0;
    println!(
        "m1: MNS0 {:.3} mm (measured), open_jaw {open_jaw_b} = chin drop {:.3} mm; \
         default: jaw_open {:.3}, open_jaw {open_jaw_a:.1} = chin drop {:.3} mm \
         (predicted {:.3} mm); {a_params:.3?}",
        b.fapu.mns0,
        chin_mm(&b, open_jaw_b),
        a_params[0],
        chin_mm(&a, open_jaw_a),
        chin_mm(&a, open_jaw_b),
    );
    assert!(open_jaw_b > 100.0 && a_params[0] > 0.0);
    assert!(
        (open_jaw_a / open_jaw_b - 1.0).abs() < 0.05,
        "{open_jaw_a} vs {open_jaw_b}"
    );
}
