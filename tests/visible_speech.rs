//! Visible speech on every shipped speaker, measured on the geometry that `say`, `play` and
//! `render` deform (each clone's own mesh, driven by the trajectory its speaker model builds):
//! bilabials close, labiodentals meet the incisors, open vowels open, nasal vowels open nearly
//! as much as their oral counterparts, the lips never cross, no tooth comes out through the
//! lips, and running speech at a normal rate keeps its closures and most of its openings.

mod common;
#[cfg(feature = "espeak")]
use common::dark_pixels;
use std::path::PathBuf;

use talkinghead::model::clone::assets_dir;
use talkinghead::model::mesh::deform;
use talkinghead::model::mouth::{COMPRESSION_MM, SEAM_STATIONS};
use talkinghead::model::{read_glb, MeshSet};
use talkinghead::params::{Params, NAMES, N_PARAMS};
use talkinghead::phonetics::articulation::{measure, realise};
use talkinghead::phonetics::script::{Phone, PhonemeScript};
use talkinghead::phonetics::{Alphabet, ParamSource, SpeakerModel};

const SPEAKERS: [&str; 4] = ["default", "f2", "m1", "m2"];

/// Largest inner-lip gap (mm) of a closure, at the midline and at every pair of the lips' seam
/// across the mouth, and the largest lower-lip-to-incisor distance of a labiodental, said alone
/// and at 5.5 syllables a second: the goals. Measured on the shipped speakers: closures −0.20 mm
/// at the midline and at most −0.20 mm across the mouth (the lip seal presses them together),
/// alone and in running speech; labiodentals up to 0.04 mm alone and 0.10 mm in running speech.
const CLOSED_MM: f64 = 0.3;
const LABIODENTAL_MM: f64 = 1.0;

/// Smallest gap (mm) between the inner lips across the middle of the mouth (the seam's stations
/// within 0.3 of the half-width) at a labiodental said alone: wide enough that the lip seal
/// leaves it open. Measured on the shipped speakers: 2.2 to 3.4 mm.
const TEETH_SHOW_MM: f64 = 1.5;

fn speaker(
    name: &str,
) -> (
    SpeakerModel,
    MeshSet,
    talkinghead::model::speaker::SpeakerFile,
) {
    let dir: PathBuf = assets_dir().join("speakers").join(name);
    let model = SpeakerModel::load(&dir).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mesh = read_glb(&dir.join("clone.glb")).unwrap();
    let file = talkinghead::model::clone::read_speaker_file(&dir.join("speaker.ron")).unwrap();
    (model, mesh, file)
}

fn script(phones: &[(&str, f64)], language: &str) -> PhonemeScript {
    let mut t = 0.0;
    let phones = phones
        .iter()
        .map(|&(p, d)| {
            let ph = Phone {
                phone: p.to_string(),
                start: t,
                end: t + d,
            };
            t += d;
            ph
        })
        .collect();
    PhonemeScript {
        language: language.into(),
        alphabet: Alphabet::Sampa,
        audio: None,
        phones,
    }
}

#[test]
fn phonemes_said_alone_make_their_contacts() {
    let mut failures = Vec::new();
    for name in SPEAKERS {
        let (model, mesh, _) = speaker(name);
        let contacts = model.contacts.as_deref().unwrap();
        let m = |ph: &str| measure(&mesh, contacts, &realise(&model, ph).unwrap());
        for ph in ["p", "b", "m"] {
            let mm = m(ph);
            let (g, widest) = (mm.inner_gap, mm.max_pair_gap);
            println!("{name} [{ph}] inner gap {g:.2} mm, widest pair {widest:.2} mm");
            if g.abs() > CLOSED_MM {
                failures.push(format!(
                    "{name} [{ph}]: inner gap {g:.2} mm, expected |gap| ≤ {CLOSED_MM}"
                ));
            }
            // Closed across the whole mouth, not only at the middle (the lip seal).
            if widest > CLOSED_MM {
                failures.push(format!(
                    "{name} [{ph}]: an inner-lip pair {widest:.2} mm apart, expected ≤ {CLOSED_MM}"
                ));
            }
        }
        for ph in ["f", "v"] {
            let d = m(ph).lip_to_incisor;
            println!("{name} [{ph}] lower lip to incisors {d:.2} mm");
            if d > LABIODENTAL_MM {
                failures.push(format!(
                    "{name} [{ph}]: lower lip {d:.2} mm from the incisors"
                ));
            }
            // The lower lip meets the upper incisors, not the upper lip: across the middle of
            // the mouth the teeth show between the lips (a lower lip curled up against the
            // upper one hides the contact that tells [f] from [p]).
            let gaps = contacts.pair_gaps(&realise(&model, ph).unwrap());
            let middle = SEAM_STATIONS
                .iter()
                .zip(&gaps)
                .filter(|(s, _)| s.abs() <= 0.3)
                .map(|(_, &g)| g)
                .fold(f64::INFINITY, f64::min);
            println!("{name} [{ph}] inner lips across the middle at least {middle:.2} mm apart");
            if middle < TEETH_SHOW_MM {
                failures.push(format!(
                    "{name} [{ph}]: the inner lips are {middle:.2} mm apart at their closest \
                     across the middle of the mouth (negative: pressed together), expected ≥ \
                     {TEETH_SHOW_MM}"
                ));
            }
        }
        let a = m("a").inner_gap;
        println!("{name} [a] inner gap {a:.2} mm");
        if a < 12.0 {
            failures.push(format!("{name} [a]: inner gap {a:.2} mm < 12"));
        }
        for (nasal, oral) in [("a~", "a"), ("o~", "o"), ("e~", "E"), ("9~", "9")] {
            let (n, o) = (m(nasal).inner_gap, m(oral).inner_gap);
            println!("{name} [{nasal}] {n:.2} mm against [{oral}] {o:.2} mm");
            if n < 0.7 * o {
                failures.push(format!(
                    "{name} [{nasal}] opens {n:.2} mm, under 70 % of [{oral}]'s {o:.2}"
                ));
            }
        }
        for (ph, _) in model.table.map.iter() {
            let g = m(ph).min_pair_gap;
            if g < -COMPRESSION_MM - 1e-6 {
                failures.push(format!("{name} [{ph}]: inner lips cross by {:.2} mm", -g));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Corners and random points of a speaker's ranges.
fn range_samples(file: &talkinghead::model::speaker::SpeakerFile, n: usize) -> Vec<Params> {
    let r: Vec<(f64, f64)> = NAMES.iter().map(|k| file.ranges[*k]).collect();
    let mut out = Vec::new();
    for corner in 0..(1 << N_PARAMS) {
        out.push(std::array::from_fn(|k| {
            if corner >> k & 1 == 1 {
                r[k].1
            } else {
                r[k].0
            }
        }));
    }
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..n {
        out.push(std::array::from_fn(|k| r[k].0 + next() * (r[k].1 - r[k].0)));
    }
    out
}

#[test]
fn the_ranges_keep_lips_apart_and_teeth_inside() {
    let mut failures = Vec::new();
    for name in SPEAKERS {
        let (model, mesh, file) = speaker(name);
        let contacts = model.contacts.as_ref().unwrap();
        let rig = &contacts.rig;
        let part = |n: &str| mesh.part(n).unwrap();
        let mut worst_cross = f64::INFINITY;
        let mut intruding = 0;
        let samples = range_samples(&file, 200);
        for a in &samples {
            let a = contacts.guard(a);
            let g = contacts.pair_gaps(&a);
            worst_cross = g.iter().copied().fold(worst_cross, f64::min);
            let skin = deform(part("skin"), &a);
            let mut inside: Vec<[f32; 3]> = deform(part("lower_teeth"), &a);
            inside.extend(deform(part("upper_teeth"), &a));
            if let Some(t) = mesh.part("tongue") {
                inside.extend(deform(t, &a));
            }
            let hits = rig.intrusions(&skin, &inside);
            if !hits.is_empty() {
                intruding += 1;
            }
        }
        println!(
            "{name}: {} samples of the ranges; worst pair gap {worst_cross:.2} mm; {intruding} with a tooth out",
            samples.len()
        );
        if worst_cross < -COMPRESSION_MM - 0.01 {
            failures.push(format!(
                "{name}: inner lips cross by {:.2} mm",
                -worst_cross
            ));
        }
        if intruding > 0 {
            failures.push(format!(
                "{name}: {intruding} of {} samples show a tooth through the lips",
                samples.len()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn running_speech_closes_and_opens() {
    // About 5.5 syllables a second: 70 ms consonants, 110 ms vowels.
    let (c, v) = (0.07, 0.11);
    let french = script(
        &[
            ("_", 0.3),
            ("p", c),
            ("a", v),
            ("p", c),
            ("a", v),
            ("m", c),
            ("a", v),
            ("b", c),
            ("a", v),
            ("f", c),
            ("a", v),
            ("v", c),
            ("a", v),
            ("_", 0.3),
        ],
        "fr",
    );
    let english = script(
        &[
            ("_", 0.3),
            ("b", c),
            ("{", v),
            ("m", c),
            ("V", v),
            ("p", c),
            ("I", v),
            ("f", c),
            ("aU", v + 0.04),
            ("_", 0.3),
        ],
        "en",
    );
    let mut failures = Vec::new();
    for name in SPEAKERS {
        let (model, mesh, _) = speaker(name);
        let contacts = model.contacts.as_deref().unwrap();
        for s in [&french, &english] {
            let traj = model.trajectory(s, false).unwrap();
            for ph in &s.phones {
                let t = ph.centre();
                let m = measure(&mesh, contacts, &traj.at(t));
                match ph.phone.as_str() {
                    "p" | "b" | "m" | "f" | "v" => println!(
                        "{name} {} [{}] at {t:.3} s: inner gap {:.2} mm, widest pair {:.2} mm, lower lip {:.2} mm from the incisors",
                        s.language, ph.phone, m.inner_gap, m.max_pair_gap, m.lip_to_incisor
                    ),
                    _ => {}
                }
                match ph.phone.as_str() {
                    "p" | "b" | "m"
                        if m.inner_gap.abs() > CLOSED_MM || m.max_pair_gap > CLOSED_MM =>
                    {
                        failures.push(format!(
                            "{name} {} [{}] at {t:.3} s: inner gap {:.2} mm, widest pair {:.2} mm",
                            s.language, ph.phone, m.inner_gap, m.max_pair_gap
                        ))
                    }
                    "f" | "v" if m.lip_to_incisor > LABIODENTAL_MM => failures.push(format!(
                        "{name} {} [{}] at {t:.3} s: lower lip {:.2} mm from the incisors",
                        s.language, ph.phone, m.lip_to_incisor
                    )),
                    "a" | "{" | "V" => {
                        let alone = measure(&mesh, contacts, &realise(&model, &ph.phone).unwrap());
                        println!(
                            "{name} [{}] at {t:.3} s: {:.2} mm of {:.2} alone",
                            ph.phone, m.inner_gap, alone.inner_gap
                        );
                        if m.inner_gap < 0.7 * alone.inner_gap {
                            failures.push(format!(
                                "{name} {} [{}] at {t:.3} s opens {:.2} mm, under 70 % of its {:.2} alone",
                                s.language, ph.phone, m.inner_gap, alone.inner_gap
                            ));
                        }
                    }
                    _ => {}
                }
            }
            // Rest: the lips lightly closed in the pauses at both ends.
            let m = measure(&mesh, contacts, &traj.at(0.15));
            if m.inner_gap > 1.0 {
                failures.push(format!(
                    "{name}: lips {:.2} mm apart in the opening pause",
                    m.inner_gap
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn every_phone_espeak_emits_has_a_target_on_every_speaker() {
    use talkinghead::phonetics::inventory::INVENTORY;
    for name in SPEAKERS {
        let (model, _, _) = speaker(name);
        for p in INVENTORY {
            if p.parts.is_none() && p.sampa != "_" {
                assert!(
                    model.table.map.contains_key(p.sampa),
                    "{name} has no target for [{}]",
                    p.sampa
                );
            }
        }
    }
}

/// `say` in French and English, rendered: the open mouth's area vanishes at every bilabial's
/// centre, and at every open vowel it is nearly as large as on the true clone of the session the
/// default speaker was fitted from (made again here by `synth`), saying the same sentence.
#[cfg(feature = "espeak")]
#[test]
fn said_sentences_close_at_bilabials_in_the_rendered_frames() {
    use talkinghead::model::SpeakerClone;
    use talkinghead::player::espeak::synthesize;
    use talkinghead::render::{AdapterChoice, FrameRenderer, GpuContext, View};
    let session = common::stock_session("f1");
    let mut speakers = Vec::new();
    for dir in [
        assets_dir().join("speakers/default"),
        session.join("truth/clone"),
    ] {
        let clone = SpeakerClone::load(&dir).unwrap();
        let model = SpeakerModel::of_clone(&clone.file, &clone.mesh).unwrap();
        let r = FrameRenderer::with_context(
            GpuContext::with_choice(AdapterChoice::Cpu).unwrap(),
            &clone,
            View::Front,
            (192, 192),
            [1.0, 1.0, 1.0, 1.0],
        )
        .unwrap();
        speakers.push((model, r));
    }
    let mut failures = Vec::new();
    for (text, voice) in [
        ("Papa a mangé la pomme de Babette.", "fr"),
        ("Bob may pay for a map of Baltimore.", "en"),
    ] {
        let speech = synthesize(text, voice).unwrap();
        let script = speech.script(voice, None);
        let trajectories: Vec<_> = speakers
            .iter()
            .map(|(model, _)| model.trajectory(&script, true).unwrap())
            .collect();
        // Dark mouth pixels at the centre of each closure and each open vowel, for the shipped
        // speaker and for the truth.
        let mut closed = Vec::new();
        let mut open = Vec::new();
        for ph in &script.phones {
            let kind = match ph.phone.as_str() {
                "p" | "b" | "m" => &mut closed,
                "a" | "{" | "A:" | "aI" | "aU" | "V" => &mut open,
                _ => continue,
            };
            let mut areas = [0; 2];
            for ((area, (_, r)), traj) in areas.iter_mut().zip(&mut speakers).zip(&trajectories) {
                *area = dark_pixels(&r.frame(&traj.at(ph.centre())), [255, 255, 255]);
            }
            kind.push((ph.phone.clone(), ph.centre(), areas[0], areas[1]));
        }
        println!("{voice}: (phone, s, shipped, truth) closures {closed:?}; open vowels {open:?}");
        assert!(
            !closed.is_empty() && !open.is_empty(),
            "{voice}: {:?}",
            script.phones
        );
        let narrowest = open.iter().map(|o| o.2).min().unwrap_or(0);
        // Closed lips may leave a few dark pixels: the lip line and the shaded corners.
        // Measured 0 against the narrowest open vowel's 53 since the seal closes the lips along
        // their whole seam; up to 6 when it closed the rig's nine pairs, 20 before the seal.
        for (ph, t, n, _) in &closed {
            if 5 * n > narrowest {
                failures.push(format!(
                    "{voice} [{ph}] at {t:.3} s: {n} dark mouth pixels, more than a fifth of the narrowest open vowel's {narrowest}"
                ));
            }
        }
        // The truth shows 39–63 dark pixels at these vowels, so an absolute floor would fail the
        // true speaker too. Fitted without the anatomy prior (on the sessions before their lips
        // met along the whole seam) the default speaker showed 98–124, its tongue 1.8 mm lower
        // than the truth's; with the prior 53–78, at least 1.04 of the truth's at each vowel.
        for (ph, t, n, truth) in &open {
            if 10 * n < 7 * truth {
                failures.push(format!(
                    "{voice} [{ph}] at {t:.3} s: only {n} dark mouth pixels, less than 0.7 of the true clone's {truth}"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The viseme textures carry no bright specks the neutral skin lacks (teeth photographed
/// through a lip would put white texels on the [u] texture), nor, off the lips, pale ones:
/// brighter than the neutral and with under 0.65 of its chroma (a tooth or a highlight blended
/// with the skin, which showed as a pale dot on the default speaker's chin at [u]).
#[test]
fn viseme_textures_have_no_bright_specks() {
    let lum =
        |p: &image::Rgba<u8>| 0.2126 * p[0] as f32 + 0.7152 * p[1] as f32 + 0.0722 * p[2] as f32;
    let chroma = |p: &image::Rgba<u8>| {
        let (hi, lo) = (p[0].max(p[1]).max(p[2]), p[0].min(p[1]).min(p[2]));
        (hi - lo) as f32
    };
    let lips = image::open(assets_dir().join("generic/masks/lips.png"))
        .unwrap()
        .to_luma8();
    let mut failures = Vec::new();
    for name in SPEAKERS {
        let dir = assets_dir().join("speakers").join(name);
        let textures = talkinghead::model::clone::load_textures(&dir.join("textures")).unwrap();
        let size = textures.neutral.width();
        let on_lips = |k: usize| {
            let (x, y) = ((k as u32 % size), (k as u32 / size));
            let (mx, my) = (x * lips.width() / size, y * lips.height() / size);
            lips.get_pixel(mx, my)[0] > 127
        };
        for (stem, img) in [("u", &textures.u), ("a", &textures.a), ("i", &textures.i)] {
            let specks = img
                .pixels()
                .zip(textures.neutral.pixels())
                .filter(|(v, n)| lum(v) > lum(n) + 60.0)
                .count();
            let pale = img
                .pixels()
                .zip(textures.neutral.pixels())
                .enumerate()
                .filter(|(k, (v, n))| {
                    !on_lips(*k) && lum(v) > lum(n) + 15.0 && chroma(v) < 0.65 * chroma(n)
                })
                .count();
            println!("{name} {stem}: {specks} texels far brighter than the neutral, {pale} pale");
            // None: the fit leaves out a seen texel brighter and much greyer than the neutral
            // skin's. Before it did, 2 (default u).
            if pale > 0 {
                failures.push(format!(
                    "{name} {stem}.png: {pale} texels off the lips brighter than neutral.png by \
                     over 15 levels with under 0.65 of its chroma (none expected)"
                ));
            }
            // None: the fit leaves out a seen texel far brighter than the neutral's (a tooth
            // past a lip). Before it did, up to 22 (default), 11 (f2), 93 (m1) and 24 (m2).
            let bound = 0;
            if specks > bound {
                failures.push(format!(
                    "{name} {stem}.png: {specks} texels far brighter than neutral.png (at most {bound})"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// `inspect --articulation`: the report a researcher can cite, and its contact sheet.
#[test]
fn inspect_articulation_reports_and_draws_the_visemes() {
    let dir = std::env::temp_dir().join(format!("th-articulation-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sheet = dir.join("visemes.png");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_talkinghead"))
        .args(["inspect", "default", "--articulation", "--sheet"])
        .arg(&sheet)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let row = |ph: &str| -> Vec<String> {
        text.lines()
            .find(|l| l.split_whitespace().next() == Some(ph))
            .unwrap_or_else(|| panic!("no row for {ph} in\n{text}"))
            .split_whitespace()
            .map(str::to_string)
            .collect()
    };
    let gap = |ph: &str| row(ph)[1].parse::<f64>().unwrap();
    assert!(gap("p").abs() <= CLOSED_MM, "{text}");
    // The widest gap across the mouth at [p]: the lips closed to the sides too.
    assert!(row("p")[3].parse::<f64>().unwrap() <= CLOSED_MM, "{text}");
    assert!(gap("a") >= 12.0, "{text}");
    assert_eq!(row("p").last().unwrap(), "measured");
    assert_eq!(row("a~").last().unwrap(), "derived");
    let img = image::open(&sheet).unwrap();
    assert_eq!(img.width(), 6 * 256);
    assert!(img.height() > 2 * 256);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every shipped speaker's textures against the true ones of the synthetic session it was fitted
/// from (made again here by `synth`): no dark band or mark and no bright speck that the true skin
/// does not have, over the seen and the filled-in texels alike (outside the mouth, whose inside
/// no photo sees and the fit paints as mucosa).
#[test]
fn textures_match_their_truth() {
    use talkinghead::fit::truth::texture_scores;
    let generic = talkinghead::model::generic::GenericHead::load(&assets_dir().join("generic"))
        .expect("generic head");
    let skin = generic.mesh.part("skin").expect("skin");
    let mut failures: Vec<String> = Vec::new();
    for (name, spec_name) in [("default", "f1"), ("f2", "f2"), ("m1", "m1"), ("m2", "m2")] {
        let session = common::stock_session(spec_name);
        let dir = assets_dir().join("speakers").join(name);
        let ours = talkinghead::model::clone::load_textures(&dir.join("textures")).unwrap();
        let scores = texture_scores(&ours, &session.join("truth"), skin).unwrap();
        // Measured on the shipped speakers, fitted with the anatomy prior from photos of the
        // moving head with the photos' lighting taken out, over the 52,397 texels outside the
        // mouth: mean |Δ| 8.3–13.8 levels (default 9.1–10.8, f2 8.3–9.8, m1 11.6–12.9, m2
        // 12.5–13.8); far darker 1–42 texels (default 33–42, f2 3–8, m1 1–2, m2 27–37); far
        // brighter 0–16 (default 6–16, f2 6–9, m1 0–9, m2 0–2). Fitted without the prior, on the
        // sessions before their lips met along the whole seam: mean |Δ| 9.0–14.5, far darker 0–73 (m1 65–73), far brighter 0–15 (default at most 10).
        // While the textures kept the photos' shading (the truth is the bare skin) the means
        // were 19.7–30.8 and up to 10,606 texels were far darker. Without the crease model the
        // [a] textures had 386–1,511 texels far brighter: a crease beside the open mouth's
        // corners that the front camera sees at more than 73°, given the neutral's colour.
        // These bounds, about 1.2× today's figures (at least 10 texels), keep them from growing;
        // the default speaker's far brighter ones, once fitted with the anatomy prior, measure
        // up to 14 (neutral.png; 9 on a.png), so they were held to 17 (10 before); fitted from
        // sessions whose lips meet along the whole seam they measure 21 on u.png (16 on
        // neutral.png), and are held to 25.
        let (mean_bound, darker_bound, brighter_bound) = match name {
            "default" => (12.5, 54, 25),
            "f2" => (12.0, 10, 18),
            "m1" => (15.5, 10, 10),
            _ => (16.5, 65, 10),
        };
        for s in &scores {
            println!(
                "{name} {}: {} texels, mean |Δ| {:.2}, 99th percentile {:.1}, {} far darker, {} far brighter",
                s.texture, s.texels, s.mean_abs, s.p99_abs, s.far_darker, s.far_brighter
            );
            if s.texels < 50_000 {
                failures.push(format!(
                    "{name} {}: only {} texels compared",
                    s.texture, s.texels
                ));
            }
            if s.mean_abs > mean_bound
                || s.far_darker > darker_bound
                || s.far_brighter > brighter_bound
            {
                failures.push(format!(
                    "{name} {}.png against the truth: mean |Δ| {:.2} (at most {mean_bound}), {} texels far darker (at most {darker_bound}), {} far brighter (at most {brighter_bound})",
                    s.texture, s.mean_abs, s.far_darker, s.far_brighter
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Each shipped speaker's phonemes, said alone, against the same phonemes said by the true clone
/// of the session it was fitted from (made again here by `synth`): how far the jaw opens, the
/// mouth widens and the lips protrude from each clone's own rest, the inner-lip gap, and at the
/// labiodentals the lower lip's distance to the upper incisors (their inner-lip gap is left
/// out: the contact is between lip and teeth, and how far the upper lip clears the teeth above
/// it is the speaker's own).
#[test]
fn phonemes_said_alone_match_the_true_clones() {
    const PHONEMES: [&str; 24] = [
        "a", "e", "E", "i", "o", "O", "u", "y", "2", "9", "@", "p", "b", "m", "f", "v", "s", "S",
        "Z", "R", "l", "t", "k", "n",
    ];
    const WHAT: [&str; 5] = [
        "jaw opening",
        "mouth width",
        "protrusion",
        "inner-lip gap",
        "lip to incisors",
    ];
    let mut failures = Vec::new();
    for (name, spec_name) in [("default", "f1"), ("f2", "f2"), ("m1", "m1"), ("m2", "m2")] {
        let session = common::stock_session(spec_name);
        let truth_dir = session.join("truth/clone");
        let clones = [
            speaker(name),
            (
                SpeakerModel::load(&truth_dir).unwrap(),
                read_glb(&truth_dir.join("clone.glb")).unwrap(),
                talkinghead::model::clone::read_speaker_file(&truth_dir.join("speaker.ron"))
                    .unwrap(),
            ),
        ];
        let said = |(model, mesh, _): &(SpeakerModel, MeshSet, _), ph: &str| {
            let contacts = model.contacts.as_deref().unwrap();
            let rest = measure(mesh, contacts, &[0.0; N_PARAMS]);
            let m = measure(mesh, contacts, &realise(model, ph).unwrap());
            let labiodental = ph == "f" || ph == "v";
            [
                Some(m.jaw_opening - rest.jaw_opening),
                Some(m.width - rest.width),
                Some(m.protrusion - rest.protrusion),
                (!labiodental).then_some(m.inner_gap),
                labiodental.then_some(m.lip_to_incisor),
            ]
        };
        let mut worst = [(0.0f64, ""); 5];
        for ph in PHONEMES {
            let (ours, truth) = (said(&clones[0], ph), said(&clones[1], ph));
            for k in 0..5 {
                if let (Some(a), Some(b)) = (ours[k], truth[k]) {
                    if (a - b).abs() > worst[k].0 {
                        worst[k] = ((a - b).abs(), ph);
                    }
                }
            }
        }
        let table: Vec<String> = WHAT
            .iter()
            .zip(&worst)
            .map(|(what, (d, ph))| format!("{what} {d:.2} [{ph}]"))
            .collect();
        println!(
            "{name} against its truth, largest |Δ| over {} phonemes (mm): {}",
            PHONEMES.len(),
            table.join(", ")
        );
        // Measured (largest |Δ|, mm): jaw opening 0.82–2.25 (m2 [p]), mouth width 1.62–2.79 (m2
        // [m]), protrusion 0.47–2.11 (m2 [m]), inner-lip gap 1.17–2.14 (default [i]), lip to
        // incisors 0.00–0.04 (both clones touch). The bounds were set at about 1.25× the worst
        // of the four, so that a fit whose phonemes drift from the speaker's fails here; at the
        // labiodentals, 0.5 mm: the contact is what counts.
        let bounds = [2.4, 3.5, 2.3, 2.5, 0.5];
        for k in 0..5 {
            if worst[k].0 > bounds[k] {
                failures.push(format!(
                    "{name} [{}]: {} {:.2} mm from the true clone's (at most {})",
                    worst[k].1, WHAT[k], worst[k].0, bounds[k]
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// What a viewer sees of the teeth and tongue between closed lips: the mouth of `mesh` at `a`
/// (deformed as the renderer does, with the lip seal), projected by the renderer's camera for
/// `view`, and sampled on a grid of about 0.1 mm over the lips; each sample takes the
/// front-facing triangle nearest the eye, as the depth test does. Returns the samples where a
/// tooth or the tongue is in front, the furthest of them from the midline (mm), and how many
/// samples make half of one pixel of a 1280×720 frame (less than a viewer can see).
fn teeth_seen_between_the_lips(
    clone: &talkinghead::model::SpeakerClone,
    contacts: &talkinghead::model::mouth::ContactModel,
    view: talkinghead::render::View,
    a: &Params,
) -> (usize, f32, usize) {
    use glam::{Vec3, Vec4Swizzles};
    let mesh = &clone.mesh;
    let rig = &contacts.rig;
    let cam = talkinghead::render::Camera::framing(view, clone.framing_bounds());
    let view_proj = cam.view_proj(1.0);
    let project = |p: [f32; 3]| {
        let c = view_proj * Vec3::from(p).extend(1.0);
        c.xyz() / c.w
    };
    let skin_part = mesh.part("skin").unwrap();
    let skin = talkinghead::model::seal::deform_sealed(contacts.seal.as_ref(), skin_part, a);
    let mut parts = vec![(false, skin.clone(), &skin_part.indices)];
    for name in ["upper_teeth", "lower_teeth", "tongue"] {
        if let Some(p) = mesh.part(name) {
            parts.push((true, deform(p, a), &p.indices));
        }
    }
    // The lips' box on screen: from corner to corner, 5 mm above and below the slit.
    let mm = 2.0 * (cam.fov_y * 0.5).tan() * cam.distance / 2.0;
    let (c0, c1) = (skin[rig.corners[0]], skin[rig.corners[1]]);
    let mid = skin[rig.upper_mid];
    let corners = [c0, c1, mid].map(project);
    let lo = corners.iter().fold(Vec3::INFINITY, |m, p| m.min(*p)) - Vec3::splat(5.0 / mm);
    let hi = corners.iter().fold(Vec3::NEG_INFINITY, |m, p| m.max(*p)) + Vec3::splat(5.0 / mm);
    // Front-facing triangles in the box, binned by screen column.
    const BINS: usize = 64;
    let bin = |x: f32| (((x - lo.x) / (hi.x - lo.x) * BINS as f32) as usize).min(BINS - 1);
    let mut bins: Vec<Vec<(bool, [Vec3; 3])>> = vec![Vec::new(); BINS];
    for (inside, pos, idx) in &parts {
        for t in idx.chunks_exact(3) {
            let q = [0, 1, 2].map(|k| project(pos[t[k] as usize]));
            let area =
                (q[1].x - q[0].x) * (q[2].y - q[0].y) - (q[1].y - q[0].y) * (q[2].x - q[0].x);
            let (x0, x1) = (
                q.iter().map(|p| p.x).fold(f32::INFINITY, f32::min),
                q.iter().map(|p| p.x).fold(f32::NEG_INFINITY, f32::max),
            );
            let (y0, y1) = (
                q.iter().map(|p| p.y).fold(f32::INFINITY, f32::min),
                q.iter().map(|p| p.y).fold(f32::NEG_INFINITY, f32::max),
            );
            if area <= 0.0 || x1 < lo.x || x0 > hi.x || y1 < lo.y || y0 > hi.y {
                continue;
            }
            for b in &mut bins[bin(x0.max(lo.x))..=bin(x1.min(hi.x))] {
                b.push((*inside, q));
            }
        }
    }
    let step = 0.1 / mm;
    let (mut seen, mut furthest) = (0, 0.0f32);
    let mut x = lo.x;
    while x < hi.x {
        let mut y = lo.y;
        while y < hi.y {
            let mut nearest: Option<(f32, bool)> = None;
            for (inside, q) in &bins[bin(x)] {
                let (a, b, c) = (q[0], q[1], q[2]);
                let d = (b.y - c.y) * (a.x - c.x) + (c.x - b.x) * (a.y - c.y);
                let w0 = ((b.y - c.y) * (x - c.x) + (c.x - b.x) * (y - c.y)) / d;
                let w1 = ((c.y - a.y) * (x - c.x) + (a.x - c.x) * (y - c.y)) / d;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * a.z + w1 * b.z + w2 * c.z;
                if nearest.is_none_or(|(nz, _)| z < nz) {
                    nearest = Some((z, *inside));
                }
            }
            if let Some((_, true)) = nearest {
                seen += 1;
                furthest = furthest.max(((x - project(mid).x) * mm).abs());
            }
            y += step;
        }
        x += step;
    }
    let pixel_mm = 2.0 * mm / 720.0;
    (seen, furthest, (0.5 * (pixel_mm / 0.1).powi(2)) as usize)
}

/// Closed lips hide the teeth: at every bilabial, said alone and in running speech, seen from
/// the front and at three-quarters as the renderer's cameras see them, no tooth and no part of
/// the tongue shows between the lips.
#[test]
fn closed_lips_hide_the_teeth() {
    use talkinghead::render::View;
    let (c, v) = (0.07, 0.11);
    let running = script(
        &[
            ("_", 0.3),
            ("p", c),
            ("a", v),
            ("m", c),
            ("a", v),
            ("b", c),
            ("i", v),
            ("p", c),
            ("u", v),
            ("_", 0.3),
        ],
        "fr",
    );
    let mut failures = Vec::new();
    for name in SPEAKERS {
        let clone =
            talkinghead::model::SpeakerClone::load(&assets_dir().join("speakers").join(name))
                .unwrap();
        let (model, _, _) = speaker(name);
        let contacts = model.contacts.as_deref().unwrap();
        let traj = model.trajectory(&running, false).unwrap();
        let mut closures: Vec<(String, Params)> = ["p", "b", "m"]
            .iter()
            .map(|ph| (format!("[{ph}] alone"), realise(&model, ph).unwrap()))
            .collect();
        for ph in running
            .phones
            .iter()
            .filter(|p| matches!(p.phone.as_str(), "p" | "b" | "m"))
        {
            closures.push((
                format!("[{}] at {:.2} s", ph.phone, ph.centre()),
                traj.at(ph.centre()),
            ));
        }
        for (what, a) in &closures {
            for view in [View::Front, View::ThreeQuarter] {
                let (seen, furthest, allowed) =
                    teeth_seen_between_the_lips(&clone, contacts, view, a);
                println!(
                    "{name} {what} {}: {seen} samples of teeth (0.1 mm; {allowed} allowed), out to {furthest:.1} mm",
                    view.name()
                );
                // Measured: none, except 5 samples at one closure of f2 in running speech (a
                // speck 16 mm from the midline, a third of a pixel at 1280×720); 990-1,830 (a
                // line of teeth across the mouth) in front view and 560-1,030 at three-quarters
                // when the seal closed pairs whose two vertices, each picked on its own, lay
                // up to 5 mm apart across the mouth.
                if seen > allowed {
                    failures.push(format!("{name} {what} {}: {seen} samples show a tooth, out to {furthest:.1} mm from the midline", view.name()));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
