//! Hand-rigging a speaker clone from the generic head: a RON recipe composes each of the six
//! articulatory parameters from the Face Units (plus rigid jaw motion for the lower teeth and
//! the tongue, and an analytic field for the larynx), scales each so that +1 is a typical
//! speech excursion, and paints the three shape-free textures ([`textures`]).
//!
//! `talkinghead rig assets/speakers/rigged-recipe.ron -o assets/speakers/rigged` writes the
//! clone directory (docs/ARCHITECTURE.md): `clone.glb`, `textures/{neutral,u,a,i}.png`, `speaker.ron`.

pub mod textures;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::model::generic::{GenericError, GenericHead};
use crate::model::mesh::{MeshSet, MorphTarget, Part};
use crate::model::speaker::{PhonemeTarget, Provenance, SpeakerFile};
use crate::params::NAMES;

/// The parts that carry the six targets; the others (upper teeth, eyes) are rigid with the skull.
pub const MOVING_PARTS: [&str; 3] = ["skin", "lower_teeth", "tongue"];

/// A rigging recipe (`*-recipe.ron`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Recipe {
    pub name: String,
    /// The generic head directory, relative to the recipe file.
    pub generic: String,
    /// Parameter name → how it is built; all six must be present.
    pub params: BTreeMap<String, ParamRecipe>,
    /// Parameter name → (min, max) written to `speaker.ron`.
    pub ranges: BTreeMap<String, (f64, f64)>,
    /// B (3×7): rows \[u\], \[a\], \[i\]; columns [1, jaw_open, …, larynx].
    pub texture_blend: [[f64; 7]; 3],
    pub textures: textures::TextureRecipe,
    /// Phoneme (SAMPA) → target.
    pub targets: BTreeMap<String, PhonemeTarget>,
}

/// One parameter: Face Unit weights (relative: the whole field is then scaled), the jaw's rigid
/// motion, an optional Gaussian field, and what +1 must measure.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ParamRecipe {
    /// Face Unit name → relative weight.
    #[serde(default)]
    pub units: BTreeMap<String, f64>,
    /// How the lower teeth and the tongue follow.
    #[serde(default)]
    pub jaw: JawMotion,
    /// A smooth field on the skin, added to the units' field.
    #[serde(default)]
    pub gaussian: Option<Gaussian>,
    /// The excursion that +1 makes.
    pub scale: Scale,
}

/// How the lower teeth and the tongue move with a parameter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum JawMotion {
    /// They take the Face Units' own fields (zero for units that do not move them).
    #[default]
    Units,
    /// Rigid rotation about the TMJ axis (x through the generic head's `jaw_pivot`), by the
    /// angle that moves the lower incisor as far as the units' field moves it.
    Rotate,
    /// Rigid translation by the units' displacement of the lower incisor.
    Translate,
}

/// `mm · exp(−|p − c|² / 2σ²)` along `direction`, c the most forward midline skin vertex at
/// height `center_y` (mm, bite-plane frame).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Gaussian {
    pub center_y: f64,
    pub sigma_mm: f64,
    pub direction: [f64; 3],
}

/// +1 of the parameter moves `measure` by `mm` along `axis`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Scale {
    pub measure: Measure,
    pub axis: Axis,
    pub mm: f64,
}

/// Where an excursion is measured.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Measure {
    /// The lower incisors' edge (midline top front vertex of the lower teeth).
    LowerIncisor,
    /// A skin feature point (FDP name).
    Point(String),
    /// The change of the vector from the second feature point to the first (e.g. the lip
    /// aperture 2.2 − 2.3).
    Aperture(String, String),
    /// The centre of the parameter's Gaussian field.
    GaussianCentre,
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub enum Axis {
    X,
    Y,
    Z,
    /// The length of the displacement.
    Norm,
}

/// What can go wrong rigging.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Recipe { path: PathBuf, reason: String },
    #[error(transparent)]
    Generic(#[from] GenericError),
    #[error("cannot write {path}: {reason}")]
    Write { path: PathBuf, reason: String },
}

/// A rigged speaker, ready to be written.
pub struct Rigged {
    pub mesh: MeshSet,
    pub speaker: SpeakerFile,
    /// neutral, u, a, i.
    pub textures: [image::RgbImage; 4],
    /// Per parameter: what +1 measures (mm) and the jaw rotation (degrees) if any, for reports.
    pub notes: Vec<String>,
    /// The generic head's ARKit targets on the clone (`arkit.glb`).
    pub arkit: MeshSet,
}

/// Reads a recipe file.
pub fn read_recipe(path: &Path) -> Result<Recipe, RigError> {
    let text = std::fs::read_to_string(path).map_err(|source| RigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    ron::from_str(&text).map_err(|e| RigError::Recipe {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// Builds the clone described by `recipe` (read from `recipe_path`) on the generic head.
pub fn rig(
    recipe: &Recipe,
    recipe_path: &Path,
    generic: &GenericHead,
    generic_dir: &Path,
) -> Result<Rigged, RigError> {
    let bad = |reason: String| RigError::Recipe {
        path: recipe_path.to_path_buf(),
        reason,
    };
    for k in recipe.params.keys().chain(recipe.ranges.keys()) {
        if !NAMES.contains(&k.as_str()) {
            return Err(bad(format!(
                "`{k}` is not a parameter; expected one of {}",
                NAMES.join(", ")
            )));
        }
    }
    let skin = generic.skin();
    let lower = generic
        .mesh
        .part("lower_teeth")
        .ok_or_else(|| bad("the generic head has no lower_teeth".into()))?;
    let incisor = lower_incisor(lower);
    let fdp = |name: &str| -> Result<usize, RigError> {
        generic
            .file
            .feature_points
            .get(name)
            .map(|&v| v as usize)
            .ok_or_else(|| bad(format!("feature point `{name}` is not in head.ron")))
    };

    let mut mesh = generic.mesh.clone();
    for part in &mut mesh.parts {
        part.targets.clear();
    }
    let mut notes = Vec::new();
    for name in NAMES {
        let pr = recipe
            .params
            .get(name)
            .ok_or_else(|| bad(format!("parameter `{name}` has no recipe")))?;
        // The unscaled fields per moving part.
        let mut fields: BTreeMap<&str, Vec<[f64; 3]>> = BTreeMap::new();
        for pname in MOVING_PARTS {
            let part = generic
                .mesh
                .part(pname)
                .ok_or_else(|| bad(format!("the generic head has no `{pname}`")))?;
            fields.insert(pname, combine(part, &pr.units));
        }
        for u in pr.units.keys() {
            if !generic.mesh.parts.iter().any(|p| p.target(u).is_some()) {
                return Err(bad(format!(
                    "`{name}` uses `{u}`, which is not a Face Unit of head.glb"
                )));
            }
        }
        let mut centre = None;
        if let Some(g) = &pr.gaussian {
            let c = gaussian_centre(skin, g.center_y).ok_or_else(|| {
                bad(format!(
                    "`{name}`: no midline skin vertex near y = {}",
                    g.center_y
                ))
            })?;
            centre = Some(c);
            let cp = skin.positions[c];
            let f = fields.get_mut("skin").expect("skin");
            for (d, p) in f.iter_mut().zip(&skin.positions) {
                let r2: f64 = (0..3).map(|k| (p[k] as f64 - cp[k] as f64).powi(2)).sum();
                let w = (-r2 / (2.0 * g.sigma_mm * g.sigma_mm)).exp();
                for (dk, gk) in d.iter_mut().zip(g.direction) {
                    *dk += w * gk;
                }
            }
        }
        // What the unscaled field measures.
        let comp = |d: [f64; 3]| match pr.scale.axis {
            Axis::X => d[0],
            Axis::Y => d[1],
            Axis::Z => d[2],
            Axis::Norm => (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt(),
        };
        let measured = match &pr.scale.measure {
            Measure::LowerIncisor => comp(fields["lower_teeth"][incisor]),
            Measure::Point(p) => comp(fields["skin"][fdp(p)?]),
            Measure::Aperture(a, b) => {
                let (da, db) = (fields["skin"][fdp(a)?], fields["skin"][fdp(b)?]);
                comp([da[0] - db[0], da[1] - db[1], da[2] - db[2]])
            }
            Measure::GaussianCentre => {
                let c = centre
                    .ok_or_else(|| bad(format!("`{name}` measures a Gaussian it does not have")))?;
                comp(fields["skin"][c])
            }
        };
        if measured.abs() < 1e-6 {
            return Err(bad(format!(
                "`{name}`: its field does not move what it measures"
            )));
        }
        let s = pr.scale.mm / measured;
        let lt_incisor = fields["lower_teeth"][incisor];
        let mut note = format!(
            "{name}: +1 moves {:?} by {:+.2} mm along {:?} (unit field scaled by {s:.3})",
            pr.scale.measure, pr.scale.mm, pr.scale.axis
        );
        // Rigid jaw motion replaces the teeth's and tongue's own fields.
        match pr.jaw {
            JawMotion::Units => {}
            JawMotion::Translate => {
                let t = lt_incisor.map(|c| c * s);
                for pname in ["lower_teeth", "tongue"] {
                    for d in fields.get_mut(pname).expect("part").iter_mut() {
                        *d = t.map(|c| c / s);
                    }
                }
                note += &format!(
                    "; lower teeth and tongue translate by ({:.2}, {:.2}, {:.2}) mm",
                    t[0], t[1], t[2]
                );
            }
            JawMotion::Rotate => {
                let pv = generic.file.jaw_pivot;
                let ip = lower.positions[incisor];
                let r = ((ip[1] as f64 - pv[1]).powi(2) + (ip[2] as f64 - pv[2]).powi(2)).sqrt();
                let dist = s
                    * (lt_incisor[0].powi(2) + lt_incisor[1].powi(2) + lt_incisor[2].powi(2))
                        .sqrt();
                let theta = dist / r; // radians per unit, opening (incisor down) positive
                for pname in ["lower_teeth", "tongue"] {
                    let part = generic.mesh.part(pname).expect("part");
                    let f = fields.get_mut(pname).expect("part");
                    for (d, p) in f.iter_mut().zip(&part.positions) {
                        // θ x̂ × (p − pivot), divided by s since everything is scaled below.
                        *d = [
                            0.0,
                            -theta * (p[2] as f64 - pv[2]) / s,
                            theta * (p[1] as f64 - pv[1]) / s,
                        ];
                    }
                }
                note += &format!(
                    "; lower teeth and tongue rotate {:.2}° about the TMJ axis (pivot y {:.1}, z {:.1} mm)",
                    theta.to_degrees(),
                    pv[1],
                    pv[2]
                );
            }
        }
        notes.push(note);
        for pname in MOVING_PARTS {
            let part = mesh.part_mut(pname).expect("part");
            part.targets.push(MorphTarget {
                name: name.to_string(),
                deltas: fields[pname]
                    .iter()
                    .map(|d| [(d[0] * s) as f32, (d[1] * s) as f32, (d[2] * s) as f32])
                    .collect(),
            });
        }
    }

    let mut ranges = BTreeMap::new();
    for name in NAMES {
        let r = recipe
            .ranges
            .get(name)
            .ok_or_else(|| bad(format!("parameter `{name}` has no range")))?;
        if !(r.0 < 0.0 && r.1 > 0.0) {
            return Err(bad(format!(
                "the range of `{name}` must contain 0 (the neutral face)"
            )));
        }
        ranges.insert(name.to_string(), *r);
    }
    let textures = textures::paint(&recipe.textures, generic, generic_dir)
        .map_err(|reason| bad(format!("textures: {reason}")))?;
    let recipe_file = recipe_path
        .file_name()
        .map(|f| f.to_string_lossy().to_string())
        .unwrap_or_default();
    let speaker = SpeakerFile {
        name: recipe.name.clone(),
        ranges,
        texture_blend: recipe.texture_blend,
        targets: recipe.targets.clone(),
        coarticulation: None,
        feature_points: generic.file.feature_points.clone(),
        fapu: Some(generic.file.fapu),
        provenance: Provenance::HandRigged {
            recipe: recipe_file,
        },
    };
    let arkit = crate::interop::arkit::transfer(generic, &mesh)
        .map_err(|e| bad(format!("ARKit targets: {e}")))?;
    Ok(Rigged {
        mesh,
        speaker,
        textures,
        notes,
        arkit,
    })
}

/// Writes `clone.glb`, `textures/*.png` and `speaker.ron` into `dir`.
pub fn write_clone(r: &Rigged, dir: &Path) -> Result<(), RigError> {
    let werr = |path: PathBuf, reason: String| RigError::Write { path, reason };
    let tex = dir.join("textures");
    std::fs::create_dir_all(&tex).map_err(|e| werr(tex.clone(), e.to_string()))?;
    let glb = dir.join("clone.glb");
    crate::model::write_glb(&r.mesh, &glb).map_err(|e| werr(glb.clone(), e.to_string()))?;
    crate::interop::arkit::write(dir, &r.arkit)
        .map_err(|e| werr(dir.join(crate::interop::arkit::FILE), e.to_string()))?;
    for (img, name) in r.textures.iter().zip(textures::NAMES) {
        let p = tex.join(format!("{name}.png"));
        img.save(&p).map_err(|e| werr(p.clone(), e.to_string()))?;
    }
    let sp = dir.join("speaker.ron");
    let cfg = ron::ser::PrettyConfig::new().depth_limit(3);
    let text =
        ron::ser::to_string_pretty(&r.speaker, cfg).map_err(|e| werr(sp.clone(), e.to_string()))?;
    std::fs::write(&sp, text).map_err(|e| werr(sp.clone(), e.to_string()))
}

/// Σ w_u · unit_u over a part (units the part lacks contribute nothing).
fn combine(part: &Part, units: &BTreeMap<String, f64>) -> Vec<[f64; 3]> {
    let mut f = vec![[0.0f64; 3]; part.vertex_count()];
    for (u, &w) in units {
        if let Some(t) = part.target(u) {
            for (d, t) in f.iter_mut().zip(&t.deltas) {
                for k in 0..3 {
                    d[k] += w * t[k] as f64;
                }
            }
        }
    }
    f
}

/// The lower incisors' edge: among the lower-teeth vertices within 3 mm of the most forward
/// one, the highest on the midline (or nearest it).
pub fn lower_incisor(lower: &Part) -> usize {
    let zmax = lower
        .positions
        .iter()
        .map(|p| p[2])
        .fold(f32::MIN, f32::max);
    (0..lower.vertex_count())
        .filter(|&i| lower.positions[i][2] > zmax - 3.0)
        .max_by(|&a, &b| {
            let s = |i: usize| lower.positions[i][1] - 10.0 * lower.positions[i][0].abs();
            s(a).total_cmp(&s(b))
        })
        .unwrap_or(0)
}

/// The most forward midline skin vertex within 3 mm of height `y`.
fn gaussian_centre(skin: &Part, y: f64) -> Option<usize> {
    (0..skin.vertex_count())
        .filter(|&i| {
            let p = skin.positions[i];
            p[0].abs() < 0.5 && (p[1] as f64 - y).abs() < 3.0
        })
        .max_by(|&a, &b| skin.positions[a][2].total_cmp(&skin.positions[b][2]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::read_glb;

    fn root() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
    }

    fn committed() -> (GenericHead, MeshSet, SpeakerFile) {
        let g = GenericHead::load(&root().join("assets/generic")).expect("generic head");
        let dir = root().join("assets/speakers/rigged");
        let clone = read_glb(&dir.join("clone.glb")).expect("clone.glb");
        let text = std::fs::read_to_string(dir.join("speaker.ron")).expect("speaker.ron");
        let sp: SpeakerFile = ron::from_str(&text).expect("speaker.ron parses");
        (g, clone, sp)
    }

    fn len(d: [f32; 3]) -> f32 {
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    }

    #[test]
    fn clone_carries_exactly_the_six_targets() {
        let (g, clone, _) = committed();
        assert_eq!(clone.parts.len(), g.mesh.parts.len());
        for (c, h) in clone.parts.iter().zip(&g.mesh.parts) {
            assert_eq!(c.name, h.name);
            assert_eq!(c.vertex_count(), h.vertex_count(), "{}", c.name);
            let names: Vec<&str> = c.targets.iter().map(|t| t.name.as_str()).collect();
            if MOVING_PARTS.contains(&c.name.as_str()) {
                assert_eq!(names, NAMES, "{}", c.name);
            } else {
                assert!(names.is_empty(), "{} has targets {names:?}", c.name);
            }
        }
    }

    #[test]
    fn plus_one_is_the_declared_excursion() {
        let (g, clone, _) = committed();
        let skin = clone.part("skin").unwrap();
        let lower = clone.part("lower_teeth").unwrap();
        let inc = lower_incisor(lower);
        fn t(p: &Part, k: usize) -> &[[f32; 3]] {
            &p.targets[k].deltas
        }
        let fp = |k: &str| g.file.feature_points[k] as usize;
        let jaw = len(t(lower, 0)[inc]);
        let adv = t(lower, 1)[inc][2];
        let prot = t(skin, 2)[fp("8.1")][2];
        let open = t(skin, 3)[fp("2.2")][1] - t(skin, 3)[fp("2.3")][1];
        let raise = t(skin, 4)[fp("8.2")][1];
        println!(
            "+1: incisor opening {jaw:.2} mm, advance {adv:.2} mm, upper-lip protrusion {prot:.2} mm, lip aperture {open:.2} mm, lower-lip raise {raise:.2} mm"
        );
        for (got, want) in [
            (jaw, 10.0),
            (adv, 2.0),
            (prot, 5.0),
            (open, 5.0),
            (raise, 4.0),
        ] {
            assert!((got - want).abs() < 0.05, "{got} vs {want}");
        }
        // Jaw opening lowers the incisors and the chin; the forehead and the skull stay.
        assert!(t(lower, 0)[inc][1] < -9.0);
        assert!(t(skin, 0)[fp("2.10")][1] < -5.0);
        for (k, name) in NAMES.iter().enumerate() {
            for fdp in ["11.1", "11.4", "4.3", "3.7"] {
                let d = len(t(skin, k)[fp(fdp)]);
                assert!(d < 0.1, "{name} moves {fdp} by {d} mm");
            }
        }
        // The larynx moves the front of the neck only.
        let larynx_max = t(skin, 5).iter().map(|d| len(*d)).fold(0.0, f32::max);
        assert!(larynx_max > 7.0);
        assert!(len(t(skin, 5)[fp("8.1")]) < 0.1);
    }

    #[test]
    fn lower_teeth_rotate_rigidly() {
        let (g, clone, _) = committed();
        let lower = clone.part("lower_teeth").unwrap();
        let pivot = g.file.jaw_pivot;
        // A linearised rotation about an axis through the pivot: every displacement is
        // perpendicular to the radius and proportional to it.
        let d = &lower.targets[0].deltas;
        let mut ratio = Vec::new();
        for (p, d) in lower.positions.iter().zip(d) {
            let r = [0.0, p[1] - pivot[1] as f32, p[2] - pivot[2] as f32];
            let dot = r[1] * d[1] + r[2] * d[2];
            assert!(
                dot.abs() < 1e-2 * len(r) * len(*d) + 1e-4,
                "not perpendicular"
            );
            assert!(d[0].abs() < 1e-6);
            ratio.push(len(*d) / len(r));
        }
        let (lo, hi) = ratio
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &r| (a.min(r), b.max(r)));
        assert!(hi - lo < 1e-4, "one angle for all: {lo}..{hi}");
    }

    #[test]
    fn speaker_file_is_hand_rigged_and_consistent() {
        let (g, _, sp) = committed();
        assert_eq!(sp.name, "rigged");
        assert_eq!(
            sp.provenance,
            Provenance::HandRigged {
                recipe: "rigged-recipe.ron".into()
            }
        );
        for n in NAMES {
            let (lo, hi) = sp.ranges[n];
            assert!(lo < 0.0 && hi > 0.0, "{n}");
        }
        // No texture change at the neutral face.
        for row in &sp.texture_blend {
            assert_eq!(row[0], 0.0);
        }
        assert!(sp.texture_blend[0][3] > 0.0 && sp.texture_blend[1][1] > 0.0);
        assert!(sp.texture_blend[2][3] < 0.0);
        assert_eq!(sp.feature_points, g.file.feature_points);
        assert_eq!(sp.fapu, Some(g.file.fapu));
        for v in ["a", "i", "u", "p", "f"] {
            let t = &sp.targets[v];
            for (k, &x) in t.params.iter().enumerate() {
                let (lo, hi) = sp.ranges[NAMES[k]];
                assert!(x >= lo && x <= hi, "{v} {} = {x}", NAMES[k]);
            }
        }
        assert!(sp.targets["a"].params[0] > sp.targets["i"].params[0]);
        assert!(sp.targets["u"].params[2] > 0.0 && sp.targets["i"].params[2] < 0.0);
    }
}
