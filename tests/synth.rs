//! `talkinghead synth` on small specs (a reduced corpus and marker layout, tiny photos): the
//! session reads back, C3D and TRC agree, noise and head motion have the asked statistics, two
//! speakers differ by millimetres, bad specs are clear errors.

use std::path::{Path, PathBuf};

use talkinghead::model::read_glb;
use talkinghead::session::TruthFile;
use talkinghead::session::{read_c3d, read_trc, Session};
use talkinghead::synth::{generate, SynthSpec};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("th-synth-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A stock spec made small: few markers, a short corpus (or the full one), tiny images.
fn small(stock: &str, corpus: Option<&[&str]>, photos: bool) -> SynthSpec {
    let path = repo().join("assets/synth").join(stock);
    let mut spec = SynthSpec::load(&path).unwrap();
    spec.corpus = corpus.map(|c| c.iter().map(|s| s.to_string()).collect());
    spec.markers.beads = 40;
    spec.markers.lips = 12;
    spec.markers.lower_teeth = 4;
    spec.markers.skull = 8;
    spec.appearance.texture_size = 32;
    spec.appearance.photo_size = (128, 128);
    spec.appearance.photos = photos;
    spec
}

fn run(spec: &SynthSpec, out: &Path) -> talkinghead::synth::Summary {
    generate(
        spec,
        Path::new("test.ron"),
        &repo().join("assets/generic"),
        out,
        &mut |_, _, _| {},
    )
    .unwrap()
}

const SHORT: &[&str] = &["neutral", "a", "i", "u", "p_a", "f_i"];

#[test]
fn session_reads_back_and_trc_agrees_with_c3d() {
    let out = tmp("small");
    let spec = small("f1.ron", Some(SHORT), true);
    let s = run(&spec, &out);
    assert_eq!((s.markers, s.frames), (8 + 3 + 4 + 12 + 40, 6));
    let session = Session::load(&out.join("session.ron")).unwrap();
    let c3d = session.load_markers(&out.join("session.ron")).unwrap();
    let trc = read_trc(&out.join("markers.trc")).unwrap();
    assert_eq!(c3d.labels, trc.labels);
    let mut worst: f64 = 0.0;
    for (a, b) in c3d.frames.iter().zip(&trc.frames) {
        for (p, q) in a.iter().zip(b) {
            (0..3).for_each(|k| worst = worst.max((p[k] - q[k]).abs()));
        }
    }
    assert!(worst < 1e-4, "C3D (float32) and TRC differ by {worst} mm");
    assert!(!session.throat.is_empty() && session.feature_points.len() >= 8);
    assert_eq!(session.configurations[4].label, "p_a");
    // The truth clone loads as a speaker clone; the true model explains most but not all.
    talkinghead::model::SpeakerClone::load(&out.join("truth/clone")).unwrap();
    assert!(
        s.variance_explained_markers > 0.9 && s.variance_explained_markers < 0.99999,
        "{}",
        s.variance_explained_markers
    );
    // The photo: the nose tip projects onto the face, the corner is background.
    let cam = session.camera.as_ref().unwrap();
    let photo = image::open(out.join(session.configurations[0].texture.as_ref().unwrap()))
        .unwrap()
        .to_rgba8();
    let nose = c3d.frames[0][c3d
        .index(
            &session
                .feature_points
                .iter()
                .find(|(f, _)| f == "9.3")
                .unwrap()
                .1,
        )
        .unwrap()];
    let ([u, v], depth) = cam.project(nose);
    assert!(
        depth > 0.0 && (0.0..128.0).contains(&u) && (0.0..128.0).contains(&v),
        "{u} {v}"
    );
    let px = photo.get_pixel(u as u32, v as u32);
    let bg = photo.get_pixel(0, 0);
    assert!(
        px[0] as i32 - bg[0] as i32 > 60,
        "nose pixel {px:?} vs background {bg:?}"
    );
    // Same spec, same bytes.
    let again = tmp("again");
    run(&spec, &again);
    assert_eq!(
        std::fs::read(out.join("markers.c3d")).unwrap(),
        std::fs::read(again.join("markers.c3d")).unwrap()
    );
}

#[test]
fn noise_and_head_motion_have_the_asked_statistics() {
    let out = tmp("stats");
    let mut spec = small("m1.ron", None, false);
    spec.noise_mm = 0.3;
    spec.head_motion.mm = 2.0;
    spec.head_motion.degrees = 1.5;
    let s = run(&spec, &out);
    assert_eq!(s.frames, 50, "the default corpus");
    let truth: TruthFile =
        ron::from_str(&std::fs::read_to_string(out.join("truth/truth.ron")).unwrap()).unwrap();
    let observed = read_c3d(&out.join("markers.c3d")).unwrap();
    let clean = read_trc(&out.join("truth/markers.trc")).unwrap();
    let sd = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (
            m,
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt(),
        )
    };
    let t: Vec<f64> = truth
        .configurations
        .iter()
        .flat_map(|c| c.head_translation_mm)
        .collect();
    let r: Vec<f64> = truth
        .configurations
        .iter()
        .flat_map(|c| c.head_rotation_deg)
        .collect();
    let (tm, ts) = sd(&t);
    let (rm, rs) = sd(&r);
    println!("translation {tm:.3} ± {ts:.3} mm, rotation {rm:.3} ± {rs:.3}°");
    assert!((ts / 2.0 - 1.0).abs() < 0.25 && tm.abs() < 0.6, "{tm} {ts}");
    assert!((rs / 1.5 - 1.0).abs() < 0.25 && rm.abs() < 0.5, "{rm} {rs}");
    // The markers are the true ones moved by that motion, plus noise of σ = 0.3 mm.
    let mut resid = Vec::new();
    let mut moved: f64 = 0.0;
    for (c, tc) in truth.configurations.iter().enumerate() {
        let [a, b, g] = tc.head_rotation_deg.map(f64::to_radians);
        let rx = glam::DMat3::from_rotation_x(a);
        let rot = glam::DMat3::from_rotation_z(g) * glam::DMat3::from_rotation_y(b) * rx;
        for (p, q) in clean.frames[c].iter().zip(&observed.frames[c]) {
            let m = rot * glam::DVec3::from(*p) + glam::DVec3::from(tc.head_translation_mm);
            let d = glam::DVec3::from(*q) - m;
            resid.extend([d.x, d.y, d.z]);
            moved = moved.max((glam::DVec3::from(*q) - glam::DVec3::from(*p)).length());
        }
    }
    let (nm, ns) = sd(&resid);
    println!(
        "noise {nm:.4} ± {ns:.4} mm over {} samples; largest head displacement {moved:.1} mm",
        resid.len()
    );
    assert!(
        (ns / 0.3 - 1.0).abs() < 0.05 && nm.abs() < 0.02,
        "{nm} {ns}"
    );
    assert!(
        moved > 3.0,
        "head motion should move markers by millimetres"
    );
}

#[test]
fn two_specs_give_anatomies_millimetres_apart() {
    let (a, b) = (tmp("f1"), tmp("m1"));
    run(&small("f1.ron", Some(&["neutral", "a"]), false), &a);
    run(&small("m1.ron", Some(&["neutral", "a"]), false), &b);
    let skin = |d: &Path| {
        read_glb(&d.join("truth/clone/clone.glb"))
            .unwrap()
            .part("skin")
            .unwrap()
            .positions
            .clone()
    };
    let (pa, pb) = (skin(&a), skin(&b));
    let d: Vec<f32> = pa
        .iter()
        .zip(&pb)
        .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f32>().sqrt())
        .collect();
    let max = d.iter().cloned().fold(0.0, f32::max);
    let far = d.iter().filter(|&&x| x > 2.0).count();
    println!("f1 vs m1 neutral skin: max {max:.1} mm, {far} vertices more than 2 mm apart");
    assert!(max > 5.0 && far > 200, "{max} {far}");
}

/// Bad specs through the library (the CLI prints the same message as one line and exits 1;
/// the shared target directory makes a CLI test race with other branches' builds here).
fn synth_error(spec_text: &str, name: &str) -> String {
    let dir = tmp(name);
    let path = dir.join("bad.ron");
    let spec = match SynthSpec::parse(spec_text, &path) {
        Ok(s) => s,
        Err(e) => return e.to_string(),
    };
    match generate(
        &spec,
        &path,
        &repo().join("assets/generic"),
        &dir.join("out"),
        &mut |_, _, _| {},
    ) {
        Ok(_) => panic!("{name}: a bad spec was accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_specs_are_clear_errors() {
    let stock = std::fs::read_to_string(repo().join("assets/synth/f1.ron")).unwrap();
    let cases = [
        (
            "unknown-target",
            stock.replace("chin/chin-width-decr", "chin/chin-wobble"),
            "chin/chin-wobble",
        ),
        (
            "weight",
            stock.replace(
                "\"chin/chin-width-decr\": 0.6",
                "\"chin/chin-width-decr\": 1.6",
            ),
            "0..=1",
        ),
        (
            "unit",
            stock.replace("\"jawForward\"", "\"jawSideways\""),
            "jawSideways",
        ),
        (
            "phoneme",
            stock.replace(
                "seed: 1,",
                "seed: 1, corpus: Some([\"neutral\", \"a\", \"q_a\"]),",
            ),
            "q_a",
        ),
        (
            "neutral",
            stock.replace("seed: 1,", "seed: 1, corpus: Some([\"a\", \"i\"]),"),
            "neutral",
        ),
        ("syntax", stock.replace("seed: 1,", "seed: one,"), "line"),
    ];
    for (name, text, needle) in cases {
        assert_ne!(text, stock, "{name}: the replacement applied");
        let err = synth_error(&text, name);
        println!("{name}: {err}");
        assert!(
            err.contains("bad.ron") && err.contains(needle),
            "{name}: {err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{name}: one line: {err}");
    }
}

/// The generic head and its anatomy targets, as `synth` reads them.
fn generic_and_anatomy() -> (
    talkinghead::model::generic::GenericHead,
    talkinghead::model::mesh::MeshSet,
) {
    let dir = repo().join("assets/generic");
    let generic = talkinghead::model::generic::GenericHead::load(&dir).unwrap();
    let anatomy = read_glb(&dir.join("anatomy.glb")).unwrap();
    (generic, anatomy)
}

/// The true configurations do what their labels say, on every stock speaker: the neutral rests
/// with the lips lightly closed, bilabials close in contact, labiodentals put the lower lip on
/// the upper incisors, open vowels open as people do, nothing of the teeth shows through a lip.
#[test]
fn true_configurations_make_their_contacts() {
    use talkinghead::synth::generate::{articulate, contact_of};
    use talkinghead::synth::truth::TrueSpeaker;
    let (generic, anatomy) = generic_and_anatomy();
    let table = talkinghead::phonetics::default_table();
    let mut failures = Vec::new();
    for stock in ["f1.ron", "f2.ron", "m1.ron", "m2.ron"] {
        let spec = small(stock, None, false);
        let speaker = TrueSpeaker::build(&spec, &generic, &anatomy);
        let idx = |n: &str| speaker.neutral.parts.iter().position(|p| p.name == n);
        for label in [
            "neutral", "p_a", "m_i", "b_u", "f_a", "v_i", "a", "u", "o", "y",
        ] {
            let a = match label.split_once('_') {
                Some((c, v)) => {
                    let (c, v) = (table[c].params, table[v].params);
                    std::array::from_fn(|k| v[k] + 0.8 * (c[k] - v[k]))
                }
                None if label == "neutral" => [0.0; 6],
                None => table[label].params,
            };
            let a = articulate(&speaker, &spec.nonlinear, label, a);
            let c = speaker.configure_as(&a, contact_of(label));
            let m = speaker.measure(&c);
            let skin = &c.positions[idx("skin").unwrap()];
            let mut teeth = c.positions[idx("upper_teeth").unwrap()].clone();
            teeth.extend(&c.positions[idx("lower_teeth").unwrap()]);
            let hits = speaker.lips.rig.intrusions(skin, &teeth);
            let out = hits.len();
            if let Some(&i) = hits.first() {
                println!("  first tooth point out: {:?}", teeth[i]);
            }
            println!(
                "{stock} {label}: inner gap {:.2}, pair min {:.2} max {:.2}, lip-incisor {:.2}, teeth out {out}",
                m.inner_gap, m.min_pair_gap, m.max_pair_gap, m.lip_to_incisor
            );
            let bad = match label {
                "neutral" => m.inner_gap.abs() > 0.3,
                // Closed at the middle and across the whole mouth.
                "p_a" | "m_i" | "b_u" => m.inner_gap.abs() > 0.3 || m.max_pair_gap > 0.3,
                "f_a" | "v_i" => m.lip_to_incisor > 1.0,
                "a" => m.inner_gap < 12.0,
                _ => false,
            };
            if bad || m.min_pair_gap < -0.3 || out > 0 {
                failures.push(format!(
                    "{stock} {label}: inner gap {:.2}, pair min {:.2}, lip-incisor {:.2}, {out} teeth vertices out",
                    m.inner_gap, m.min_pair_gap, m.lip_to_incisor
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Bilabials stay bounded on speakers whose bumps move the mouth's corners: on these two
/// (seeds 21 and 13, ten bumps of 2–5 mm) a seam pair near a corner fell outside its station's
/// span and did not follow its correction, and the passes that close the lips pushed the skin
/// around it 100–2,300 mm away.
#[test]
fn bilabials_stay_bounded_when_bumps_move_the_mouths_corners() {
    use talkinghead::synth::generate::{articulate, contact_of};
    use talkinghead::synth::truth::TrueSpeaker;
    let (generic, anatomy) = generic_and_anatomy();
    let table = talkinghead::phonetics::default_table();
    let mut failures = Vec::new();
    for (stock, seed) in [("f1.ron", 21), ("f2.ron", 13)] {
        let mut spec = small(stock, None, false);
        spec.seed = seed;
        spec.bumps.count = 10;
        spec.bumps.amplitude_mm = (2.0, 5.0);
        spec.bumps.radius_mm = (10.0, 25.0);
        let speaker = TrueSpeaker::build(&spec, &generic, &anatomy);
        let si = speaker.skin_index();
        let rest = &speaker.neutral.parts[si].positions;
        for label in ["p_a", "p_i", "m_u", "b_a"] {
            let (c, v) = label.split_once('_').unwrap();
            let (c, v) = (table[c].params, table[v].params);
            let a = std::array::from_fn(|k| v[k] + 0.8 * (c[k] - v[k]));
            let a = articulate(&speaker, &spec.nonlinear, label, a);
            let conf = speaker.configure_as(&a, contact_of(label));
            let moved = conf.positions[si]
                .iter()
                .zip(rest)
                .map(|(p, r)| (0..3).map(|k| (p[k] - r[k]).powi(2)).sum::<f32>().sqrt())
                .fold(0.0f32, f32::max);
            let m = speaker.measure(&conf);
            println!(
                "{stock} seed {seed} {label}: skin moved {moved:.1} mm at most, inner gap {:.2}",
                m.inner_gap
            );
            if moved > 40.0 || m.inner_gap.abs() > 0.3 {
                failures.push(format!(
                    "{stock} seed {seed} {label}: skin moved {moved:.1} mm, inner gap {:.2}",
                    m.inner_gap
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A generic head (`synth --generic`) without teeth is an error naming head.glb and the part,
/// not a panic: the markers go on both rows of teeth and the lips close on them.
#[test]
fn a_generic_head_without_teeth_is_an_error() {
    use talkinghead::model::generic::GenericHead;
    use talkinghead::model::glb::write_glb;
    let dir = tmp("no-teeth");
    let generic = dir.join("generic");
    std::fs::create_dir_all(generic.join("masks")).unwrap();
    let stock = repo().join("assets/generic");
    let mut head = GenericHead::load(&stock).unwrap();
    head.mesh.parts.retain(|p| !p.name.ends_with("_teeth"));
    head.file
        .source_vertices
        .retain(|name, _| !name.ends_with("_teeth"));
    write_glb(&head.mesh, &generic.join("head.glb")).unwrap();
    std::fs::write(generic.join("head.ron"), head.file.to_ron().unwrap()).unwrap();
    for f in ["anatomy.glb", "masks/lips.png"] {
        std::fs::copy(stock.join(f), generic.join(f)).unwrap();
    }
    GenericHead::load(&generic).expect("the toothless head itself loads");
    let spec_path = repo().join("assets/synth/f1.ron");
    let spec = SynthSpec::load(&spec_path).unwrap();
    let err = generate(
        &spec,
        &spec_path,
        &generic,
        &dir.join("out"),
        &mut |_, _, _| {},
    )
    .map(|_| ())
    .expect_err("a head without teeth makes no session")
    .to_string();
    println!("{err}");
    assert!(err.contains("head.glb") && err.contains("teeth"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
