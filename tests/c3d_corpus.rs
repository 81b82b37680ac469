//! The C3D reader on files another writer made: `scripts/c3d-corpus.py` writes them with the
//! Python `c3d` package (Intel, float and integer points, analog channels, residuals, camera masks,
//! 70,000 frames) and transcodes each into the DEC and SGI layouts, checked by that package's own
//! reader. Every file must read here to what the package's reader saw. The test needs python3 with
//! the `c3d` package (`scripts/setup` installs it) and fails without it.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use talkinghead::session::c3d::{read_c3d_file, Processor};

struct Expected {
    labels: Vec<String>,
    rate: f64,
    units: String,
    scale: f64,
    first: u64,
    frames: usize,
    analog: usize,
    /// (frame, marker, x, y, z, residual, cameras)
    points: Vec<(usize, usize, [f64; 3], f64, u8)>,
}

fn parse_expect(path: &Path) -> Expected {
    let text = std::fs::read_to_string(path).unwrap();
    let mut e = Expected {
        labels: vec![],
        rate: 0.0,
        units: String::new(),
        scale: 0.0,
        first: 0,
        frames: 0,
        analog: 0,
        points: vec![],
    };
    for line in text.lines() {
        let (key, rest) = line.split_once(' ').unwrap_or((line, ""));
        let num = |s: &str| -> f64 { s.parse().unwrap_or_else(|_| panic!("{line}")) };
        match key {
            "labels" => e.labels = rest.split(' ').map(String::from).collect(),
            "rate" => e.rate = num(rest),
            "units" => e.units = rest.into(),
            "scale" => e.scale = num(rest),
            "first" => e.first = num(rest) as u64,
            "frames" => e.frames = num(rest) as usize,
            "analog" => e.analog = num(rest) as usize,
            "point" => {
                let v: Vec<&str> = rest.split(' ').collect();
                e.points.push((
                    num(v[0]) as usize,
                    num(v[1]) as usize,
                    [num(v[2]), num(v[3]), num(v[4])],
                    num(v[5]),
                    num(v[6]) as u8,
                ));
            }
            _ => panic!("{}: unknown line {line}", path.display()),
        }
    }
    e
}

fn corpus() -> PathBuf {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("c3d-corpus");
    let _ = std::fs::remove_dir_all(&out);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/c3d-corpus.py");
    let run = Command::new("python3").arg(&script).arg(&out).output();
    match run {
        Ok(o) if o.status.success() => {
            eprintln!("{}", String::from_utf8_lossy(&o.stdout));
            out
        }
        Ok(o) => panic!(
            "{} failed (it needs python3 with the `c3d` package from PyPI; scripts/setup installs it):\n{}",
            script.display(),
            String::from_utf8_lossy(&o.stderr)
        ),
        Err(e) => panic!(
            "cannot run python3 for {} ({e}); scripts/setup installs python3's `c3d` package",
            script.display()
        ),
    }
}

#[test]
fn reads_every_layout_another_writer_wrote() {
    let dir = corpus();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "c3d"))
        .collect();
    files.sort();
    let mut layouts = BTreeSet::new();
    for file in &files {
        let e = parse_expect(&file.with_extension("expect"));
        let bytes = std::fs::read(file).unwrap();
        let f = read_c3d_file(&bytes, file).unwrap_or_else(|err| panic!("{err}"));
        let name = file.file_name().unwrap().to_string_lossy().to_string();
        let m = &f.markers;
        assert_eq!(m.labels, e.labels, "{name}");
        assert_eq!(m.rate, e.rate, "{name}");
        assert_eq!(m.units, e.units, "{name}");
        assert_eq!(m.frames.len(), e.frames, "{name}");
        assert_eq!(f.first_frame, e.first, "{name}");
        assert_eq!(f.analog_per_frame, e.analog, "{name}");
        match f.integer_scale {
            None => assert!(e.scale < 0.0, "{name}"),
            Some(s) => assert_eq!(s as f64, e.scale, "{name}"),
        }
        let tag = name.split('-').next().unwrap().to_string();
        let expected_proc = match tag.as_str() {
            "intel" => Processor::Intel,
            "dec" => Processor::Dec,
            "sgi" => Processor::Sgi,
            t => panic!("{t}"),
        };
        assert_eq!(f.processor, expected_proc, "{name}");
        layouts.insert((tag, f.integer_scale.is_some(), m.frames.len() > 65_535));
        let mut invalid = 0;
        let mut masked = 0;
        for &(fr, mk, xyz, res, cam) in &e.points {
            let p = m.frames[fr][mk];
            if res < 0.0 {
                invalid += 1;
                assert!(p.iter().all(|c| c.is_nan()), "{name} {fr} {mk}: {p:?}");
                assert_eq!(f.residuals[fr][mk], -1.0);
                continue;
            }
            for k in 0..3 {
                assert!(
                    (p[k] - xyz[k]).abs() <= 1e-3,
                    "{name} frame {fr} marker {mk}: {p:?} vs {xyz:?}"
                );
            }
            assert!(
                (f.residuals[fr][mk] as f64 - res).abs() <= 1e-4,
                "{name} {fr} {mk}: residual {} vs {res}",
                f.residuals[fr][mk]
            );
            assert_eq!(f.cameras[fr][mk], cam, "{name} {fr} {mk}: camera mask");
            masked += (cam != 0) as usize;
        }
        assert!(masked > 0, "{name}: the corpus has camera masks");
        if m.frames.len() < 1000 {
            assert!(invalid > 0, "{name}: the corpus has gaps");
        }
        eprintln!(
            "{name}: {:?}, {} frames × {} points, scale {:?}, {} analog/frame, {} points checked ({invalid} invalid)",
            f.processor,
            m.frames.len(),
            m.labels.len(),
            f.integer_scale,
            f.analog_per_frame,
            e.points.len()
        );
    }
    // Intel, DEC and SGI, each with float and integer points, and a file past 65,535 frames.
    for tag in ["intel", "dec", "sgi"] {
        for int in [false, true] {
            assert!(
                layouts.iter().any(|(t, i, _)| t == tag && *i == int),
                "{tag} int={int} missing from {layouts:?}"
            );
        }
        assert!(layouts.iter().any(|(t, _, long)| t == tag && *long));
    }
}
