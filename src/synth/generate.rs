//! `talkinghead synth`: from a spec to a session directory (session.ron, markers.c3d/.trc,
//! photos/) and its ground truth (truth/), deterministic from the spec's seed.
//!
//! *Length.* About 890 lines: the generator's steps in the order they run (inputs, articulation,
//! marker truth, recording, textures, the truth clone, the truth files, photos, session), each a
//! function of its own, with the text of `truth/README.md`; one file keeps the order readable.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::model::clone::CloneTextures;
use crate::model::generic::{GenericError, GenericHead};
use crate::model::glb::write_glb;
use crate::model::mesh::{MeshSet, MorphTarget};
use crate::model::mouth::MouthRig;
use crate::model::read_glb;
use crate::model::speaker::{ranges_of, targets_of, PhonemeTarget, Provenance, SpeakerFile};
use crate::params::{Param, Params, NAMES, N_PARAMS};
use crate::phonetics::inventory::Class;
use crate::phonetics::targets::default_table;
use crate::session::{
    write_c3d, write_trc, BitePlane, CameraCalibration, Configuration, MarkerData, Session, Units,
};

use super::appearance::{blend, blend_matrix, mask_at, Skin};
use super::markers::{place, Layout};
use super::photos::{front_camera, PhotoRenderer};
use super::spec::SynthSpec;
use super::truth::{Contact, TrueConfiguration, TrueSpeaker};
use crate::rng::Rng;
use crate::session::truth::{TruthConfiguration, TruthFile};

/// How a consonant's parameters move from its vowel context towards its own target (Öhman's
/// coarticulation: 1 = fully the consonant's, 0 = fully the vowel's).
pub const CONSONANT_WEIGHT: Params = [0.6, 0.7, 0.45, 0.85, 0.9, 0.6];

/// What can go wrong generating a session.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(transparent)]
    Spec(#[from] super::spec::SpecError),
    #[error(transparent)]
    Generic(#[from] crate::model::generic::GenericError),
    #[error(transparent)]
    Glb(#[from] crate::model::GlbError),
    #[error(transparent)]
    C3d(#[from] crate::session::C3dError),
    #[error(transparent)]
    Trc(#[from] crate::session::TrcError),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error("cannot write {path}: {why}")]
    Write { path: PathBuf, why: String },
    #[error("cannot read {path}: {why}")]
    Read { path: PathBuf, why: String },
}

/// What a run produced, for the summary line.
#[derive(Clone, Debug)]
pub struct Summary {
    pub markers: usize,
    pub frames: usize,
    pub variance_explained_markers: f64,
    pub variance_explained_skin: f64,
    pub seconds: f64,
}

/// Table parameters of a label: a vowel's target, or a consonant drawn towards its context.
fn table_params(label: &str, table: &BTreeMap<String, PhonemeTarget>) -> Params {
    let get = |p: &str| table.get(p).map(|t| t.params).unwrap_or([0.0; N_PARAMS]);
    match label.split_once('_') {
        _ if label == "neutral" => [0.0; N_PARAMS],
        Some((c, v)) => {
            let (c, v) = (get(c), get(v));
            std::array::from_fn(|k| v[k] + CONSONANT_WEIGHT[k] * (c[k] - v[k]))
        }
        None => get(label),
    }
}

/// The contact a configuration's label asks for: a bilabial or labiodental consonant ([p b m],
/// [f v] in some vowel context), or none.
pub fn contact_of(label: &str) -> Contact {
    let phoneme = label.split('_').next().unwrap_or(label);
    match crate::phonetics::inventory::info(phoneme).map(|i| i.class) {
        Some(Class::Bilabial) => Contact::Bilabial,
        Some(Class::Labiodental) => Contact::Labiodental,
        _ => Contact::None,
    }
}

/// The parameters (table units) with which a configuration does what its label says: the
/// lips of a bilabial closed, pressed by `closure_overlap_mm` (the linear mix passes one lip
/// that far through the other, and the contact flattens them); the lower lip of a labiodental
/// raised onto the upper incisors' edge.
pub fn articulate(
    speaker: &TrueSpeaker,
    nonlinear: &crate::synth::spec::Nonlinear,
    label: &str,
    mut a: Params,
) -> Params {
    let phoneme = label.split('_').next().unwrap_or(label);
    let class = crate::phonetics::inventory::info(phoneme).map(|i| i.class);
    let lo = Param::LipOpening.index();
    match class {
        Some(Class::Bilabial) => {
            let gap = speaker.linear_gap(&a);
            let mut b = a;
            b[lo] += 1.0;
            let slope = speaker.linear_gap(&b) - gap;
            if slope > 1e-6 {
                let closed = a[lo] + (-nonlinear.closure_overlap_mm - gap) / slope;
                a[lo] = a[lo].min(closed);
            }
        }
        Some(Class::Labiodental) => {
            // Greedy descent towards the lower lip on the upper incisors' edge at the midline
            // (the central incisors, where the contact then tucks it): at each step,
            // raise the lower lip (lip_raise), lift the upper lip off the edge (lip_opening) or
            // close the jaw a little (jaw_open), whichever brings the lip closest.
            let (lr, jo) = (Param::LipRaise.index(), Param::JawOpen.index());
            let dist = |b: &Params| speaker.lip_to_midline_incisors(&speaker.configure(b));
            // The rest is done by the contact itself (TrueSpeaker::configure_as).
            let mut d = dist(&a);
            for _ in 0..40 {
                if d <= nonlinear.labiodental_mm {
                    break;
                }
                let moves = [(lr, 0.2), (lo, 0.25), (jo, -0.25)];
                let best = moves
                    .iter()
                    .map(|&(k, step)| {
                        let mut b = a;
                        b[k] += step;
                        (dist(&b), b)
                    })
                    .min_by(|x, y| x.0.total_cmp(&y.0));
                match best {
                    Some((db, b)) if db < d - 1e-3 => {
                        d = db;
                        a = b;
                    }
                    _ => break,
                }
            }
        }
        _ => {}
    }
    a
}

fn write(path: &Path, bytes: impl AsRef<[u8]>) -> Result<(), SynthError> {
    std::fs::write(path, bytes).map_err(|e| SynthError::Write {
        path: path.into(),
        why: e.to_string(),
    })
}

fn save(img: &image::RgbaImage, path: &Path) -> Result<(), SynthError> {
    img.save(path).map_err(|e| SynthError::Write {
        path: path.into(),
        why: e.to_string(),
    })
}

/// What `generate` reads besides the spec: the generic head, its anatomy and lip mask, and the
/// phonetic table the configurations are drawn from.
struct Inputs {
    generic: GenericHead,
    anatomy: MeshSet,
    mask: image::GrayImage,
    table: BTreeMap<String, PhonemeTarget>,
}

impl Inputs {
    /// Loads the generic head from `generic_dir` and checks the spec against it.
    fn load(spec: &SynthSpec, spec_path: &Path, generic_dir: &Path) -> Result<Inputs, SynthError> {
        let generic = GenericHead::load(generic_dir)?;
        // The markers go on the skin and on both rows of teeth, and the lips close on the teeth: a
        // generic head without them, or without the mouth's feature points, cannot make a session.
        if let Err(e) = MouthRig::find_in(&generic.mesh, &generic.file.feature_points) {
            return Err(SynthError::Generic(GenericError::Inconsistent {
                path: generic_dir.join("head.glb"),
                what: format!(
                    "the generic head has {e}; synth places markers on the skin and both rows of teeth"
                ),
            }));
        }
        let anatomy = read_glb(&generic_dir.join("anatomy.glb"))?;
        let mask_path = generic_dir.join("masks/lips.png");
        let mask = image::open(&mask_path)
            .map_err(|e| SynthError::Read {
                path: mask_path.clone(),
                why: e.to_string(),
            })?
            .to_luma8();
        let table = default_table();
        let names = |m: &MeshSet| -> Vec<String> {
            let mut v: Vec<String> = m
                .parts
                .iter()
                .flat_map(|p| p.targets.iter().map(|t| t.name.clone()))
                .collect();
            v.sort();
            v.dedup();
            v
        };
        let phonemes: Vec<String> = table.keys().cloned().collect();
        spec.validate(
            spec_path,
            &names(&anatomy),
            &names(&generic.mesh),
            &phonemes,
        )?;
        Ok(Inputs {
            generic,
            anatomy,
            mask,
            table,
        })
    }
}

/// The corpus as the true speaker articulates it.
struct Articulated {
    /// The true meshes, one per configuration.
    configs: Vec<TrueConfiguration>,
    /// One unit of each parameter in the table's units: its σ over the corpus.
    sigma: Params,
    /// Each configuration's true parameters, in σ units.
    true_a: Vec<Params>,
    /// The true linear model per part: per parameter, per vertex, mm per σ.
    models: Vec<Vec<Vec<[f64; 3]>>>,
}

/// Draws every configuration's parameters from the table (jittered by the spec), makes each one
/// do what its label says, and measures the units and the true linear model.
fn articulate_corpus(
    spec: &SynthSpec,
    speaker: &TrueSpeaker,
    table: &BTreeMap<String, PhonemeTarget>,
    corpus: &[String],
    rng: &mut Rng,
    configured: &mut dyn FnMut(&str),
) -> Articulated {
    let table_a: Vec<Params> = corpus
        .iter()
        .map(|l| {
            let mut a = table_params(l, table);
            if l != "neutral" {
                a.iter_mut().for_each(|v| *v += spec.jitter * rng.gauss());
            }
            a
        })
        .collect();
    let table_a: Vec<Params> = corpus
        .iter()
        .zip(table_a)
        .map(|(label, a)| articulate(speaker, &spec.nonlinear, label, a))
        .collect();
    let configs: Vec<_> = corpus
        .iter()
        .zip(&table_a)
        .map(|(label, a)| {
            configured(label);
            speaker.configure_as(a, contact_of(label))
        })
        .collect();
    // One unit of each parameter is its σ over the corpus, neutral stays 0.
    let n = corpus.len() as f64;
    let sigma: Params = std::array::from_fn(|k| {
        let mean = table_a.iter().map(|a| a[k]).sum::<f64>() / n;
        let var = table_a.iter().map(|a| (a[k] - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        if var > 1e-12 {
            var.sqrt()
        } else {
            1.0
        }
    });
    let true_a: Vec<Params> = table_a
        .iter()
        .map(|a| std::array::from_fn(|k| a[k] / sigma[k]))
        .collect();
    let models: Vec<Vec<Vec<[f64; 3]>>> = (0..speaker.neutral.parts.len())
        .map(|pi| {
            speaker
                .part_model(pi)
                .into_iter()
                .zip(sigma)
                .map(|(d, s)| d.into_iter().map(|v| v.map(|c| c * s)).collect())
                .collect()
        })
        .collect();
    Articulated {
        configs,
        sigma,
        true_a,
        models,
    }
}

/// The fraction of the configurations' variance about their mean that `model(c, i)` (the
/// displacement of point `i` from `base` in configuration `c`) explains.
fn variance_explained(
    truth: &[Vec<[f64; 3]>],
    base: &[[f64; 3]],
    model: &dyn Fn(usize, usize) -> [f64; 3],
) -> f64 {
    let count = base.len();
    let mut mean = vec![[0.0; 3]; count];
    for t in truth {
        for (m, p) in mean.iter_mut().zip(t) {
            (0..3).for_each(|x| m[x] += p[x] / truth.len() as f64);
        }
    }
    let (mut res, mut var) = (0.0, 0.0);
    for (c, t) in truth.iter().enumerate() {
        for i in 0..count {
            let d = model(c, i);
            for x in 0..3 {
                res += (t[i][x] - base[i][x] - d[x]).powi(2);
                var += (t[i][x] - mean[i][x]).powi(2);
            }
        }
    }
    if var > 0.0 {
        1.0 - res / var
    } else {
        1.0
    }
}

/// The markers' true positions per configuration, and how much of the markers' and the skin's
/// variance the true linear model explains.
struct MarkerTruth {
    labels: Vec<String>,
    positions: Vec<Vec<[f64; 3]>>,
    explained_markers: f64,
    explained_skin: f64,
}

fn marker_truth(layout: &Layout, speaker: &TrueSpeaker, art: &Articulated) -> MarkerTruth {
    let si = speaker.skin_index();
    let all = layout.all();
    let labels: Vec<String> = all.iter().map(|m| m.label.clone()).collect();
    let positions: Vec<Vec<[f64; 3]>> = art
        .configs
        .iter()
        .map(|c| {
            all.iter()
                .map(|m| m.position(&c.positions[m.part]))
                .collect()
        })
        .collect();
    let marker_model: Vec<Vec<[f64; 3]>> = (0..N_PARAMS)
        .map(|k| {
            all.iter()
                .map(|m| {
                    let mut d = [0.0; 3];
                    for (c, w) in m.corners.iter().zip(m.weights) {
                        for x in 0..3 {
                            d[x] += w * art.models[m.part][k][*c as usize][x];
                        }
                    }
                    d
                })
                .collect()
        })
        .collect();
    let neutral_markers: Vec<[f64; 3]> = all
        .iter()
        .map(|m| m.position(&speaker.neutral.parts[m.part].positions))
        .collect();
    let explained_markers = variance_explained(&positions, &neutral_markers, &|c, i| {
        let mut d = [0.0; 3];
        for k in 0..N_PARAMS {
            (0..3).for_each(|x| d[x] += marker_model[k][i][x] * art.true_a[c][k]);
        }
        d
    });
    let skin_truth: Vec<Vec<[f64; 3]>> = art
        .configs
        .iter()
        .map(|c| {
            c.positions[si]
                .iter()
                .map(|p| p.map(|v| v as f64))
                .collect()
        })
        .collect();
    let skin_base: Vec<[f64; 3]> = speaker.neutral.parts[si]
        .positions
        .iter()
        .map(|p| p.map(|v| v as f64))
        .collect();
    let explained_skin = variance_explained(&skin_truth, &skin_base, &|c, i| {
        let mut d = [0.0; 3];
        for k in 0..N_PARAMS {
            (0..3).for_each(|x| d[x] += art.models[si][k][i][x] * art.true_a[c][k]);
        }
        d
    });
    MarkerTruth {
        labels,
        positions,
        explained_markers,
        explained_skin,
    }
}

/// The recorded markers: each frame's true markers moved by a random head pose and noise. Also
/// returns each configuration's truth (parameters and pose).
fn record(
    spec: &SynthSpec,
    corpus: &[String],
    markers: &MarkerTruth,
    true_a: &[Params],
    rng: &mut Rng,
) -> (MarkerData, Vec<TruthConfiguration>) {
    let mut truth_configs = Vec::new();
    let mut frames = Vec::new();
    for (c, label) in corpus.iter().enumerate() {
        let pose = TruthConfiguration {
            label: label.clone(),
            frame: c,
            params: true_a[c],
            head_rotation_deg: std::array::from_fn(|_| spec.head_motion.degrees * rng.gauss()),
            head_translation_mm: std::array::from_fn(|_| spec.head_motion.mm * rng.gauss()),
        };
        frames.push(
            markers.positions[c]
                .iter()
                .map(|&p| pose.to_lab(p).map(|x| x + spec.noise_mm * rng.gauss()))
                .collect(),
        );
        truth_configs.push(pose);
    }
    let data = MarkerData {
        labels: markers.labels.clone(),
        rate: 1.0,
        units: "mm".into(),
        frames,
    };
    (data, truth_configs)
}

/// The true shape-free textures of the neutral, [u], [a] and [i] as the articulation leaves
/// the skin, and the blend matrix B that mixes them.
fn true_textures(
    spec: &SynthSpec,
    speaker: &TrueSpeaker,
    inputs: &Inputs,
    sigma: &Params,
) -> (CloneTextures, [[f64; 7]; 3]) {
    let si = speaker.skin_index();
    let skin_look = Skin::new(
        &speaker.neutral.parts[si],
        &inputs.mask,
        &spec.appearance,
        spec.seed,
    );
    let zeros = vec![0.0; speaker.neutral.parts[si].positions.len()];
    let neutral = skin_look.texture(&zeros, &zeros);
    let vowel = |v: &str| -> (Params, image::RgbaImage) {
        let a_table = table_params(v, &inputs.table);
        let c = speaker.configure(&a_table);
        (
            std::array::from_fn(|k| a_table[k] / sigma[k]),
            skin_look.texture(&c.compression, &c.stretch),
        )
    };
    let (au, u) = vowel("u");
    let (aa, a) = vowel("a");
    let (ai, i) = vowel("i");
    let b = blend_matrix(&au, &aa, &ai);
    (CloneTextures { neutral, u, a, i }, b)
}

fn to_ron(value: &impl serde::Serialize, path: &Path) -> Result<String, SynthError> {
    let pretty = ron::ser::PrettyConfig::new()
        .depth_limit(2)
        .struct_names(true);
    ron::ser::to_string_pretty(value, pretty).map_err(|e| SynthError::Write {
        path: path.into(),
        why: e.to_string(),
    })
}

/// Writes the true linear model as a clone (loadable by `SpeakerClone::load` and the renderer)
/// under `truth/clone/`, and returns its speaker file.
#[allow(clippy::too_many_arguments)]
fn write_truth_clone(
    spec: &SynthSpec,
    spec_path: &Path,
    speaker: &TrueSpeaker,
    generic: &GenericHead,
    corpus: &[String],
    art: &Articulated,
    textures: &CloneTextures,
    b: [[f64; 7]; 3],
    out: &Path,
) -> Result<SpeakerFile, SynthError> {
    for (stem, img) in CloneTextures::NAMES.iter().zip(textures.all()) {
        save(img, &out.join(format!("truth/clone/textures/{stem}.png")))?;
    }
    let si = speaker.skin_index();
    let mut clone_mesh = speaker.neutral.clone();
    for (pi, part) in clone_mesh.parts.iter_mut().enumerate() {
        let moves = art.models[pi]
            .iter()
            .any(|d| d.iter().any(|v| v.iter().any(|c| c.abs() > 1e-9)));
        if pi == si || moves {
            part.targets = NAMES
                .iter()
                .zip(&art.models[pi])
                .map(|(name, d)| MorphTarget {
                    name: name.to_string(),
                    deltas: d.iter().map(|v| v.map(|c| c as f32)).collect(),
                })
                .collect();
        }
    }
    let mut file = SpeakerFile {
        name: spec.name.clone(),
        ranges: ranges_of(&art.true_a),
        texture_blend: b,
        targets: targets_of(corpus, &art.true_a),
        coarticulation: None,
        feature_points: generic.file.feature_points.clone(),
        fapu: None,
        provenance: Provenance::HandRigged {
            recipe: format!("synthetic truth of {}", spec_path.display()),
        },
    };
    // The FAPU of this speaker's own neutral face.
    file.fapu = clone_mesh
        .part(crate::model::clone::SKIN)
        .and_then(|skin| crate::mpeg4::map::measure_fapu(&file, skin, out).ok())
        .or(Some(generic.file.fapu));
    write_glb(&clone_mesh, &out.join("truth/clone/clone.glb"))?;
    let path = out.join("truth/clone/speaker.ron");
    write(&path, to_ron(&file, &path)?)?;
    Ok(file)
}

/// Writes the rest of `truth/`: the true meshes (the neutral with one morph target per
/// configuration), the parameters as CSV and RON, each configuration's true texture, and the
/// folder's README.
#[allow(clippy::too_many_arguments)]
fn write_truth(
    spec: &SynthSpec,
    speaker: &TrueSpeaker,
    corpus: &[String],
    art: &Articulated,
    markers: &MarkerTruth,
    truth_configs: Vec<TruthConfiguration>,
    textures: &CloneTextures,
    b: &[[f64; 7]; 3],
    out: &Path,
) -> Result<(), SynthError> {
    let mut config_mesh = speaker.neutral.clone();
    for (pi, part) in config_mesh.parts.iter_mut().enumerate() {
        part.targets = corpus
            .iter()
            .zip(&art.configs)
            .map(|(label, c)| MorphTarget {
                name: label.clone(),
                deltas: c.positions[pi]
                    .iter()
                    .zip(&part.positions)
                    .map(|(p, q)| [p[0] - q[0], p[1] - q[1], p[2] - q[2]])
                    .collect(),
            })
            .collect();
    }
    write_glb(&config_mesh, &out.join("truth/configurations.glb"))?;
    let mut csv = format!("frame,label,{}\n", NAMES.join(","));
    for t in &truth_configs {
        let _ = writeln!(
            csv,
            "{},{},{}",
            t.frame,
            t.label,
            t.params.map(|v| format!("{v:.6}")).join(",")
        );
    }
    write(&out.join("truth/params.csv"), csv)?;
    let truth = TruthFile {
        speaker: spec.name.clone(),
        param_sigma_table_units: art.sigma,
        variance_explained_markers: markers.explained_markers,
        variance_explained_skin: markers.explained_skin,
        noise_mm: spec.noise_mm,
        head_motion: spec.head_motion.clone(),
        configurations: truth_configs,
    };
    let path = out.join("truth/truth.ron");
    write(&path, to_ron(&truth, &path)?)?;
    for (c, a) in art.true_a.iter().enumerate() {
        let tex = blend(
            &textures.neutral,
            [&textures.u, &textures.a, &textures.i],
            b,
            a,
        );
        save(&tex, &out.join(format!("truth/textures/{c:04}.png")))?;
    }
    write(
        &out.join("truth/README.md"),
        readme(
            spec,
            corpus,
            markers.labels.len(),
            markers.explained_markers,
            markers.explained_skin,
            &art.sigma,
        ),
    )
}

/// Photographs every configuration into `photos/` with a camera fixed in the lab, the head
/// standing where its markers were recorded (each configuration's head pose), and returns the
/// camera's calibration (lab frame) and each configuration's photo path.
#[allow(clippy::too_many_arguments)]
fn take_photos(
    spec: &SynthSpec,
    speaker: &TrueSpeaker,
    file: &SpeakerFile,
    corpus: &[String],
    art: &Articulated,
    poses: &[TruthConfiguration],
    textures: &CloneTextures,
    b: &[[f64; 7]; 3],
    out: &Path,
    taken: &mut dyn FnMut(&str),
) -> Result<(CameraCalibration, Vec<Option<String>>), SynthError> {
    mkdir(&out.join("photos"))?;
    let si = speaker.skin_index();
    let bounds = speaker.neutral.parts[si]
        .bounds()
        .unwrap_or(([-100.0; 3], [100.0; 3]));
    let (cam, calib) = front_camera(bounds, spec.appearance.photo_size);
    let mut renderer = PhotoRenderer::new(
        &speaker.neutral,
        file,
        textures,
        cam,
        spec.appearance.photo_size,
    )?;
    let mut paths = Vec::with_capacity(corpus.len());
    for (c, label) in corpus.iter().enumerate() {
        let mut mesh = speaker.neutral.clone();
        for (part, pos) in mesh.parts.iter_mut().zip(&art.configs[c].positions) {
            part.positions = pos
                .iter()
                .map(|p| poses[c].to_lab(p.map(f64::from)).map(|v| v as f32))
                .collect();
            part.normals =
                crate::model::mesh::Part::compute_normals(&part.positions, &part.indices);
        }
        let w = crate::model::clone::texture_weights(b, &art.true_a[c]);
        let img = renderer.photo(&mesh, file, textures, w);
        let rel = format!("photos/{c:04}.png");
        save(&img, &out.join(&rel))?;
        paths.push(Some(rel));
        taken(label);
    }
    Ok((calib, paths))
}

/// Writes `session.ron`: what a lab would write beside its recording.
fn write_session(
    spec: &SynthSpec,
    corpus: &[String],
    layout: &Layout,
    camera: Option<CameraCalibration>,
    photo_paths: &[Option<String>],
    out: &Path,
) -> Result<(), SynthError> {
    let session = Session {
        speaker: spec.name.clone(),
        markers: "markers.c3d".into(),
        units: Units::Millimetre,
        skull: layout.skull.iter().map(|m| m.label.clone()).collect(),
        teeth: layout.teeth.iter().map(|m| m.label.clone()).collect(),
        lips: layout.lips.iter().map(|m| m.label.clone()).collect(),
        beads: layout.beads.iter().map(|m| m.label.clone()).collect(),
        throat: layout.throat.clone(),
        bite_plane: BitePlane {
            incisor: "UT1".into(),
            left_molar: "UT2".into(),
            right_molar: "UT3".into(),
        },
        configurations: corpus
            .iter()
            .enumerate()
            .map(|(c, label)| Configuration {
                frame: c,
                label: label.clone(),
                texture: photo_paths[c].clone(),
            })
            .collect(),
        feature_points: layout.feature_points.clone(),
        camera,
        aliases: Vec::new(),
        // A lab knows its beads' radius.
        marker_radius: (spec.markers.radius_mm > 0.0)
            .then_some(crate::session::MarkerRadius::All(spec.markers.radius_mm)),
    };
    let session_path = out.join("session.ron");
    session
        .validate(&session_path)
        .map_err(|e| SynthError::Write {
            path: session_path.clone(),
            why: e.to_string(),
        })?;
    let text = session.to_ron().map_err(|e| SynthError::Write {
        path: session_path.clone(),
        why: e.to_string(),
    })?;
    write(&session_path, text)
}

fn mkdir(p: &Path) -> Result<(), SynthError> {
    std::fs::create_dir_all(p).map_err(|e| SynthError::Write {
        path: p.into(),
        why: e.to_string(),
    })
}

/// Generates the session of `spec` (read from `spec_path`) into `out`, using the generic head in
/// `generic_dir`. `progress(done, total, what)` is called as work proceeds.
pub fn generate(
    spec: &SynthSpec,
    spec_path: &Path,
    generic_dir: &Path,
    out: &Path,
    progress: &mut dyn FnMut(u64, u64, &str),
) -> Result<Summary, SynthError> {
    let start = Instant::now();
    let inputs = Inputs::load(spec, spec_path, generic_dir)?;
    let corpus = spec.corpus();
    let total = corpus.len() as u64 * if spec.appearance.photos { 2 } else { 1 } + 3;
    let mut done = 0;
    progress(done, total, "building the speaker");
    let mut step = |what: &str| {
        done += 1;
        progress(done, total, what);
    };

    let speaker = TrueSpeaker::build(spec, &inputs.generic, &inputs.anatomy);
    // One stream of random numbers, in this order: the jitter of the targets, then each frame's
    // head pose and marker noise.
    let mut rng = Rng::new(spec.seed);
    let art = articulate_corpus(spec, &speaker, &inputs.table, &corpus, &mut rng, &mut step);

    let lip_mask = |uv: [f32; 2]| mask_at(&inputs.mask, uv) > 0.5;
    let layout: Layout = place(&inputs.generic, &spec.markers, spec.seed, &lip_mask);
    let markers = marker_truth(&layout, &speaker, &art);
    let (data, truth_configs) = record(spec, &corpus, &markers, &art.true_a, &mut rng);
    mkdir(out)?;
    mkdir(&out.join("truth/clone/textures"))?;
    mkdir(&out.join("truth/textures"))?;
    write_c3d(&data, &out.join("markers.c3d"))?;
    write_trc(&data, &out.join("markers.trc"))?;
    let clean = MarkerData {
        labels: markers.labels.clone(),
        rate: 1.0,
        units: "mm".into(),
        frames: markers.positions.clone(),
    };
    write_trc(&clean, &out.join("truth/markers.trc"))?;
    step("markers written");

    let (textures, b) = true_textures(spec, &speaker, &inputs, &art.sigma);
    let file = write_truth_clone(
        spec,
        spec_path,
        &speaker,
        &inputs.generic,
        &corpus,
        &art,
        &textures,
        b,
        out,
    )?;
    write_truth(
        spec,
        &speaker,
        &corpus,
        &art,
        &markers,
        truth_configs.clone(),
        &textures,
        &b,
        out,
    )?;
    step("truth written");

    let (camera, photo_paths) = if spec.appearance.photos {
        let (calib, paths) = take_photos(
            spec,
            &speaker,
            &file,
            &corpus,
            &art,
            &truth_configs,
            &textures,
            &b,
            out,
            &mut step,
        )?;
        (Some(calib), paths)
    } else {
        (None, vec![None; corpus.len()])
    };
    write_session(spec, &corpus, &layout, camera, &photo_paths, out)?;
    step("session written");
    Ok(Summary {
        markers: markers.labels.len(),
        frames: corpus.len(),
        variance_explained_markers: markers.explained_markers,
        variance_explained_skin: markers.explained_skin,
        seconds: start.elapsed().as_secs_f64(),
    })
}

fn readme(
    spec: &SynthSpec,
    corpus: &[String],
    markers: usize,
    vm: f64,
    vs: f64,
    sigma: &Params,
) -> String {
    format!(
        "# Ground truth of the synthetic session `{name}`\n\n\
Written by `talkinghead synth` from its spec (seed {seed}); nothing here is needed to fit the\n\
session, everything here is what a fit is measured against. Millimetres, bite-plane frame\n\
(origin between the upper incisors' edges, x to the speaker's left, y up, z forward); glTF\n\
files in metres as usual. No head motion and no marker noise anywhere in this folder.\n\n\
- `configurations.glb` — the true high-definition mesh (all parts) of the neutral configuration,\n\
  with one morph target per configuration named by its label ({n} configurations: the target's\n\
  deltas give that configuration's true mesh, including what the linear model cannot say).\n\
- `clone/` — the true six-parameter linear model as a speaker clone (`clone.glb` with the six\n\
  targets `P = M + A·a` on the skin, lower teeth and tongue; `textures/`; `speaker.ron` with the\n\
  blend matrix B and per-phoneme targets): `talkinghead frame --speaker truth/clone` renders it.\n\
- `markers.trc` — the true marker positions (same labels and frames as the session's markers,\n\
  without head motion or noise).\n\
- `params.csv` — `frame,label,jaw_open,…,larynx`: the true parameters of each configuration, in\n\
  the parameters' units (one σ over this corpus; neutral 0). One unit is, in the phonetic table's\n\
  units: {sigma:?}.\n\
- `truth.ron` — the same with the head motion applied to each frame's markers\n\
  (`p' = Rz·Ry·Rx·p + t`, degrees and mm), the noise σ ({noise} mm), and the variance of the true\n\
  configurations that the true linear model explains: {vm:.4} over the {markers} markers\n\
  (noise-free), {vs:.4} over the skin vertices.\n\
- `clone/textures/{{neutral,u,a,i}}.png` — the true shape-free textures (skin UV space);\n\
  `textures/NNNN.png` — each configuration's true shape-free texture, `neutral + Σ w_k (T_k −\n\
  neutral)` with `w = B·[1, a]` (frame number NNNN).\n\n\
Outside the linear model (so that six parameters do not explain everything): lips that meet\n\
flatten against each other instead of crossing (bilabials close with {lc} mm of overlap turned\n\
into contact; labiodentals raise the lower lip onto the upper incisors), lips stay in front of\n\
the teeth, the neutral rests with the lips lightly closed; compressed skin bulges along its\n\
normal ({comp} mm per unit of area lost); the lower teeth and tongue turn\n\
rigidly about the jaw pivot (the model has the rotation's tangent). No inverse crime: the\n\
neutral adds {bumps} smooth Gaussian bumps ({a0}–{a1} mm, radius {r0}–{r1} mm) that no\n\
MakeHuman target spans.\n",
        name = spec.name,
        seed = spec.seed,
        n = corpus.len(),
        noise = spec.noise_mm,
        lc = spec.nonlinear.closure_overlap_mm,
        comp = spec.nonlinear.compression_mm,
        bumps = spec.bumps.count,
        a0 = spec.bumps.amplitude_mm.0,
        a1 = spec.bumps.amplitude_mm.1,
        r0 = spec.bumps.radius_mm.0,
        r1 = spec.bumps.radius_mm.1,
    )
}
