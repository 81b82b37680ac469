//! The synthetic speaker's spec (`assets/synth/*.ron`): anatomy (weights of the MakeHuman anatomy
//! targets), gesture recruitment (each parameter as a mixture of Face Units), the corpus, the
//! marker layout, head motion, noise, the individual deformation and the seed. Loading checks it
//! against the generic head so that a typo is an error, not a silently neutral speaker.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::params::NAMES;
use crate::phonetics::inventory;
pub use crate::session::truth::HeadMotion;

/// The contents of a synth spec.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthSpec {
    pub name: String,
    /// Anatomy target (path in `anatomy.glb`, e.g. `chin/chin-width-incr`) → weight in 0..=1.
    pub anatomy: BTreeMap<String, f64>,
    /// Parameter name → Face Unit → weight per +1 of the phonetic table's units (|w| ≤ 2).
    pub gestures: BTreeMap<String, BTreeMap<String, f64>>,
    /// Upward movement of the front of the neck for larynx = +1 (table units), mm.
    #[serde(default = "default_larynx")]
    pub larynx_mm: f64,
    /// Configuration labels; `None` = the 50 of the Grenoble corpora.
    #[serde(default)]
    pub corpus: Option<Vec<String>>,
    #[serde(default)]
    pub markers: MarkerCounts,
    #[serde(default)]
    pub head_motion: HeadMotion,
    /// Marker noise σ per coordinate, mm.
    #[serde(default = "default_noise")]
    pub noise_mm: f64,
    #[serde(default)]
    pub nonlinear: Nonlinear,
    #[serde(default)]
    pub bumps: Bumps,
    #[serde(default)]
    pub appearance: Appearance,
    /// σ of the token-to-token variation of each parameter around its table value.
    #[serde(default = "default_jitter")]
    pub jitter: f64,
    pub seed: u64,
}

fn default_larynx() -> f64 {
    5.0
}
fn default_noise() -> f64 {
    0.2
}
fn default_jitter() -> f64 {
    0.05
}

/// How many markers of each kind.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MarkerCounts {
    /// Skin beads, including those on feature points and the throat.
    pub beads: usize,
    pub lips: usize,
    pub lower_teeth: usize,
    /// Skull markers, besides the three upper-teeth ones.
    pub skull: usize,
    /// The markers' radius, mm: each recorded centre sits this far off the surface along its
    /// normal, and `session.ron` declares it (0: points on the surface).
    #[serde(default)]
    pub radius_mm: f64,
    /// The markers on feature points are stuck this far (a range, mm) from the exact landmark,
    /// at a random surface point, as an experimenter would place them; (0, 0): on the landmark.
    #[serde(default)]
    pub landmark_offset_mm: (f64, f64),
}

impl Default for MarkerCounts {
    fn default() -> Self {
        MarkerCounts {
            beads: 245,
            lips: 30,
            lower_teeth: 6,
            skull: 29,
            radius_mm: 0.0,
            landmark_offset_mm: (0.0, 0.0),
        }
    }
}

/// The deformation outside the six-parameter model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Nonlinear {
    /// Compressed skin bulges along its normal by this much per unit of area lost, mm.
    pub compression_mm: f64,
    /// At a bilabial closure, how far (mm) the linear mix would pass one lip through the other:
    /// the contact turns that overlap into lips pressed flat against each other.
    pub closure_overlap_mm: f64,
    /// At a labiodental, the lower lip is raised until it is this close (mm) to the upper
    /// incisors' edge.
    pub labiodental_mm: f64,
}

impl Default for Nonlinear {
    fn default() -> Self {
        Nonlinear {
            compression_mm: 3.0,
            closure_overlap_mm: 1.5,
            labiodental_mm: 0.6,
        }
    }
}

/// The individual smooth deformation no target spans: Gaussian bumps along the normal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bumps {
    pub count: usize,
    /// Amplitude range, mm (sign random).
    pub amplitude_mm: (f64, f64),
    /// Radius (σ of the Gaussian) range, mm.
    pub radius_mm: (f64, f64),
}

impl Default for Bumps {
    fn default() -> Self {
        Bumps {
            count: 6,
            amplitude_mm: (1.0, 3.0),
            radius_mm: (12.0, 25.0),
        }
    }
}

/// Skin appearance and the photos.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Appearance {
    /// sRGB.
    pub skin: [u8; 3],
    pub lips: [u8; 3],
    /// Shape-free texture side, texels.
    pub texture_size: u32,
    /// Photo size, pixels.
    pub photo_size: (u32, u32),
    /// Render the photos (needs a GPU or lavapipe).
    pub photos: bool,
}

impl Default for Appearance {
    fn default() -> Self {
        Appearance {
            skin: [224, 172, 150],
            lips: [176, 92, 92],
            texture_size: 512,
            photo_size: (480, 480),
            photos: true,
        }
    }
}

/// The 10 French oral vowels of the corpus.
pub const VOWELS: [&str; 10] = ["i", "e", "E", "a", "O", "o", "u", "y", "2", "9"];
/// The 13 consonants, each held in \[a\], \[i\] and \[u\].
pub const CONSONANTS: [&str; 13] = [
    "p", "t", "k", "f", "s", "S", "l", "R", "m", "n", "v", "z", "Z",
];

/// The 50 configurations of the Grenoble corpora: neutral, vowels, consonants × [a i u].
pub fn default_corpus() -> Vec<String> {
    let mut v = vec!["neutral".to_string()];
    v.extend(VOWELS.iter().map(|s| s.to_string()));
    for c in CONSONANTS {
        for ctx in ["a", "i", "u"] {
            v.push(format!("{c}_{ctx}"));
        }
    }
    v
}

/// What can be wrong with a spec.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Ron(#[from] crate::model::ron_error::RonError),
    #[error("{path}: `{field}` {what}")]
    Invalid {
        path: PathBuf,
        field: String,
        what: String,
    },
}

impl SynthSpec {
    /// Reads a spec (not yet checked against the head: see [`SynthSpec::validate`]).
    pub fn load(path: &Path) -> Result<SynthSpec, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|source| SpecError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<SynthSpec, SpecError> {
        Ok(crate::model::ron_error::from_ron_str(path, text)?)
    }

    /// The corpus labels.
    pub fn corpus(&self) -> Vec<String> {
        self.corpus.clone().unwrap_or_else(default_corpus)
    }

    /// Checks the spec against the anatomy targets and Face Units that exist, and the phonetic
    /// table's phonemes.
    pub fn validate(
        &self,
        path: &Path,
        anatomy_targets: &[String],
        face_units: &[String],
        table_phonemes: &[String],
    ) -> Result<(), SpecError> {
        let bad = |field: &str, what: String| SpecError::Invalid {
            path: path.to_path_buf(),
            field: field.into(),
            what,
        };
        for (t, &w) in &self.anatomy {
            if !anatomy_targets.contains(t) {
                return Err(bad("anatomy", format!("names `{t}`, which is not an anatomy target of assets/generic/anatomy.glb (e.g. `chin/chin-width-incr`)")));
            }
            if !(0.0..=1.0).contains(&w) {
                return Err(bad(
                    "anatomy",
                    format!("gives `{t}` the weight {w}; anatomy weights lie in 0..=1"),
                ));
            }
        }
        for (p, units) in &self.gestures {
            if !NAMES.contains(&p.as_str()) {
                return Err(bad(
                    "gestures",
                    format!(
                        "names `{p}`, which is not a parameter ({})",
                        NAMES.join(", ")
                    ),
                ));
            }
            for (u, &w) in units {
                if !face_units.contains(u) {
                    return Err(bad("gestures", format!("recruits `{u}` for {p}, which is not a Face Unit of head.glb (e.g. `jawOpen`)")));
                }
                if !(-2.0..=2.0).contains(&w) {
                    return Err(bad(
                        "gestures",
                        format!("gives `{u}` the weight {w} for {p}; weights lie in -2..=2"),
                    ));
                }
            }
        }
        let corpus = self.corpus();
        if !corpus.iter().any(|c| c == "neutral") {
            return Err(bad(
                "corpus",
                "has no `neutral` configuration (it is required)".into(),
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        for label in &corpus {
            if !seen.insert(label) {
                return Err(bad("corpus", format!("has `{label}` twice")));
            }
            if label == "neutral" {
                continue;
            }
            let parts: Vec<&str> = label.split('_').collect();
            if parts.len() > 2 {
                return Err(bad(
                    "corpus",
                    format!("has `{label}`; a label is a phoneme or consonant_vowel"),
                ));
            }
            for p in &parts {
                if inventory::info(p).is_none() || !table_phonemes.iter().any(|t| t == p) {
                    return Err(bad(
                        "corpus",
                        format!("has `{label}`: `{p}` is not a known SAMPA phoneme"),
                    ));
                }
            }
        }
        let m = &self.markers;
        if m.beads < 20 || m.lips < 8 || m.lower_teeth < 3 || m.skull < 3 {
            return Err(bad(
                "markers",
                "needs at least 20 beads, 8 lip points, 3 lower-teeth and 3 skull markers".into(),
            ));
        }
        for (field, v) in [
            ("noise_mm", self.noise_mm),
            ("head_motion", self.head_motion.mm),
            ("head_motion", self.head_motion.degrees),
            ("jitter", self.jitter),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(field, format!("is {v}; expected a finite number ≥ 0")));
            }
        }
        let b = &self.bumps;
        if b.amplitude_mm.0 > b.amplitude_mm.1
            || b.radius_mm.0 > b.radius_mm.1
            || b.radius_mm.0 <= 0.0
        {
            return Err(bad(
                "bumps",
                "needs ranges (low, high) with low ≤ high and radii > 0".into(),
            ));
        }
        let a = &self.appearance;
        if a.texture_size < 8 || a.photo_size.0 < 8 || a.photo_size.1 < 8 {
            return Err(bad(
                "appearance",
                "needs textures and photos of at least 8 pixels a side".into(),
            ));
        }
        Ok(())
    }
}
