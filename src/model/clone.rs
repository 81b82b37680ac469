//! A speaker clone directory loaded and checked: `clone.glb`, `textures/{neutral,u,a,i}.png` and
//! `speaker.ron` (docs/ARCHITECTURE.md, "Speaker clone"), plus where the bundled speakers live.
//!
//! Everything the renderer relies on is checked here, once, so that the GPU code can index
//! without further tests: the skin carries exactly the six targets in parameter order, every
//! attribute has one entry per vertex, no number is NaN, the four textures load and agree in size.

use std::path::{Path, PathBuf};

use image::RgbaImage;

use super::glb::{read_glb, GlbError};
use super::mesh::{MeshSet, Part};
use super::speaker::SpeakerFile;
use crate::params::{Params, NAMES, N_PARAMS};

/// The part that carries the six parameters and the shape-free textures.
pub const SKIN: &str = "skin";

/// The four shape-free textures of a clone, in the mesh's UV space, all the same size.
#[derive(Clone, Debug)]
pub struct CloneTextures {
    pub neutral: RgbaImage,
    pub u: RgbaImage,
    pub a: RgbaImage,
    pub i: RgbaImage,
}

impl CloneTextures {
    /// File stems in the order the blend matrix's rows use after `neutral`.
    pub const NAMES: [&'static str; 4] = ["neutral", "u", "a", "i"];

    /// The textures in the order of [`CloneTextures::NAMES`].
    pub fn all(&self) -> [&RgbaImage; 4] {
        [&self.neutral, &self.u, &self.a, &self.i]
    }
}

/// A loaded, validated speaker clone.
#[derive(Clone, Debug)]
pub struct SpeakerClone {
    /// The directory it was loaded from.
    pub dir: PathBuf,
    pub file: SpeakerFile,
    pub mesh: MeshSet,
    pub textures: CloneTextures,
}

/// What can be wrong with a clone directory. Every message names the file and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum CloneError {
    #[error("{0} is not a directory (a speaker clone is a directory holding clone.glb, textures/ and speaker.ron)")]
    NotADirectory(PathBuf),
    #[error("{path} is missing: a speaker clone needs {what}")]
    Missing { path: PathBuf, what: String },
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Ron(#[from] crate::model::ron_error::RonError),
    #[error(transparent)]
    Glb(#[from] GlbError),
    #[error(
        "{path} has no part named `skin` (parts: {parts}); the skin carries the six parameters"
    )]
    NoSkin { path: PathBuf, parts: String },
    #[error("{path}: the {part} has the morph targets [{found}]; expected exactly [{expected}] in that order", expected = NAMES.join(", "))]
    SkinTargets {
        path: PathBuf,
        part: String,
        found: String,
    },
    #[error("{path}: the {part} has a morph target `{target}`, which is not a parameter (expected some of {expected})", expected = NAMES.join(", "))]
    UnknownTarget {
        path: PathBuf,
        part: String,
        target: String,
    },
    #[error(
        "{path}: the {part}'s {what} has {found} entries but the part has {expected} vertices"
    )]
    Count {
        path: PathBuf,
        part: String,
        what: String,
        found: usize,
        expected: usize,
    },
    #[error("{path}: the {part} has no texture coordinates; the skin needs them for the shape-free textures")]
    NoUvs { path: PathBuf, part: String },
    #[error("{path}: the {part}'s triangle list {what}")]
    BadIndices {
        path: PathBuf,
        part: String,
        what: String,
    },
    #[error("{path}: {what} is not a finite number (NaN or infinite)")]
    NotFinite { path: PathBuf, what: String },
    #[error("cannot read the texture {path}: {message}")]
    Texture { path: PathBuf, message: String },
    #[error(
        "{path} is {w}x{h} but {neutral} is {nw}x{nh}: the four textures must have the same size"
    )]
    TextureSize {
        path: PathBuf,
        w: u32,
        h: u32,
        neutral: PathBuf,
        nw: u32,
        nh: u32,
    },
    #[error("{path}: `ranges` {what}")]
    Ranges { path: PathBuf, what: String },
    #[error("{path}: feature point `{name}` is vertex {index} but the skin has {count} vertices")]
    FeaturePoint {
        path: PathBuf,
        name: String,
        index: u32,
        count: usize,
    },
    #[error("{name} = {value} is outside the range {min}..{max} that {path} declares")]
    OutOfRange {
        path: PathBuf,
        name: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("the speaker `{name}` is neither a directory nor a bundled speaker in {assets} (bundled: {available})")]
    UnknownSpeaker {
        name: String,
        assets: PathBuf,
        available: String,
    },
}

impl SpeakerClone {
    /// Loads and validates the clone in `dir`.
    pub fn load(dir: &Path) -> Result<SpeakerClone, CloneError> {
        if !dir.is_dir() {
            return Err(CloneError::NotADirectory(dir.to_path_buf()));
        }
        let ron_path = dir.join("speaker.ron");
        let file = read_speaker_file(&ron_path)?;
        let glb_path = dir.join("clone.glb");
        if !glb_path.is_file() {
            return Err(CloneError::Missing {
                path: glb_path,
                what: "its mesh, clone.glb (skin, teeth, tongue, eyes)".into(),
            });
        }
        let mesh = read_glb(&glb_path)?;
        validate_mesh(&mesh, &glb_path)?;
        let skin_vertices = mesh.part(SKIN).map_or(0, Part::vertex_count);
        validate_file(&file, &ron_path, skin_vertices)?;
        let textures = load_textures(&dir.join("textures"))?;
        Ok(SpeakerClone {
            dir: dir.to_path_buf(),
            file,
            mesh,
            textures,
        })
    }

    /// The skin part (validation guarantees it exists).
    pub fn skin(&self) -> &Part {
        self.mesh
            .part(SKIN)
            .expect("SpeakerClone::load checked that the skin exists")
    }

    /// An error for the first parameter outside the range `speaker.ron` declares.
    pub fn check_range(&self, params: &Params) -> Result<(), CloneError> {
        for (k, name) in NAMES.iter().enumerate() {
            let (min, max) = self.file.ranges[*name];
            let value = params[k];
            if !(min..=max).contains(&value) {
                return Err(CloneError::OutOfRange {
                    path: self.dir.join("speaker.ron"),
                    name,
                    value,
                    min,
                    max,
                });
            }
        }
        Ok(())
    }

    /// The box the standard views frame, in mm: the skin's, but cut 30 mm below the chin
    /// (feature point 2.1, the gnathion) when the clone has it, so that the face, not the neck,
    /// fills the frame.
    pub fn framing_bounds(&self) -> ([f32; 3], [f32; 3]) {
        let (mut lo, hi) = self
            .skin()
            .bounds()
            .or_else(|| self.mesh.bounds())
            .unwrap_or(([-100.0; 3], [100.0; 3]));
        let chin = self
            .file
            .feature_points
            .get("2.1")
            .and_then(|&v| self.skin().positions.get(v as usize));
        if let Some(chin) = chin {
            lo[1] = lo[1].max(chin[1] - 30.0).min(hi[1] - 1.0);
        }
        (lo, hi)
    }

    /// Texture weights `w = B·[1, a]` for the \[u\], \[a\] and \[i\] textures.
    pub fn texture_weights(&self, params: &Params) -> [f64; 3] {
        texture_weights(&self.file.texture_blend, params)
    }
}

/// `w = B·[1, a]`, each clamped to [0, 1]: the weights of the \[u\], \[a\] and \[i\] textures.
///
/// Each texture is the appearance at one extreme viseme, so a weight is how far the face has gone
/// towards it. A negative weight would extrapolate away from the viseme (with w_i = −0.5·rounding,
/// rounding would lighten the nasolabial fold past neutral), and above 1 beyond it: both clamped.
pub fn texture_weights(blend: &[[f64; 7]; 3], params: &Params) -> [f64; 3] {
    let mut w = [0.0; 3];
    for (row, out) in blend.iter().zip(w.iter_mut()) {
        let linear = row[0] + (0..N_PARAMS).map(|k| row[k + 1] * params[k]).sum::<f64>();
        *out = linear.clamp(0.0, 1.0);
    }
    w
}

/// Reads `speaker.ron`, with the line and column of a syntax error.
pub fn read_speaker_file(path: &Path) -> Result<SpeakerFile, CloneError> {
    if !path.is_file() {
        return Err(CloneError::Missing {
            path: path.to_path_buf(),
            what: "speaker.ron (name, ranges, texture_blend, targets, provenance)".into(),
        });
    }
    let text = std::fs::read_to_string(path).map_err(|source| CloneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(crate::model::ron_error::from_ron_str(path, &text)?)
}

fn not_finite(path: &Path, what: String) -> CloneError {
    CloneError::NotFinite {
        path: path.to_path_buf(),
        what,
    }
}

fn check_finite3(path: &Path, part: &str, what: &str, data: &[[f32; 3]]) -> Result<(), CloneError> {
    match data.iter().position(|v| v.iter().any(|x| !x.is_finite())) {
        Some(i) => Err(not_finite(
            path,
            format!("the {part}'s {what} of vertex {i}"),
        )),
        None => Ok(()),
    }
}

fn count(path: &Path, part: &str, what: &str, found: usize, expected: usize) -> CloneError {
    CloneError::Count {
        path: path.to_path_buf(),
        part: part.to_string(),
        what: what.to_string(),
        found,
        expected,
    }
}

/// Checks the mesh of a clone: the skin and its six targets, counts, indices, finiteness.
pub fn validate_mesh(mesh: &MeshSet, path: &Path) -> Result<(), CloneError> {
    let Some(skin) = mesh.part(SKIN) else {
        let parts: Vec<&str> = mesh.parts.iter().map(|p| p.name.as_str()).collect();
        return Err(CloneError::NoSkin {
            path: path.to_path_buf(),
            parts: parts.join(", "),
        });
    };
    let names: Vec<&str> = skin.targets.iter().map(|t| t.name.as_str()).collect();
    if names != NAMES {
        return Err(CloneError::SkinTargets {
            path: path.to_path_buf(),
            part: SKIN.into(),
            found: names.join(", "),
        });
    }
    if skin.uvs.is_empty() {
        return Err(CloneError::NoUvs {
            path: path.to_path_buf(),
            part: SKIN.into(),
        });
    }
    for part in &mesh.parts {
        let n = part.vertex_count();
        let name = part.name.as_str();
        if !part.normals.is_empty() && part.normals.len() != n {
            return Err(count(path, name, "normals", part.normals.len(), n));
        }
        if !part.uvs.is_empty() && part.uvs.len() != n {
            return Err(count(path, name, "texture coordinates", part.uvs.len(), n));
        }
        for t in &part.targets {
            if !NAMES.contains(&t.name.as_str()) {
                return Err(CloneError::UnknownTarget {
                    path: path.to_path_buf(),
                    part: name.into(),
                    target: t.name.clone(),
                });
            }
            if t.deltas.len() != n {
                let what = format!("morph target `{}`", t.name);
                return Err(count(path, name, &what, t.deltas.len(), n));
            }
            check_finite3(path, name, &format!("`{}` delta", t.name), &t.deltas)?;
        }
        let bad = |what: String| CloneError::BadIndices {
            path: path.to_path_buf(),
            part: name.into(),
            what,
        };
        if !part.indices.len().is_multiple_of(3) {
            return Err(bad(format!(
                "has {} indices, not a multiple of 3",
                part.indices.len()
            )));
        }
        if let Some(i) = part.indices.iter().position(|&i| i as usize >= n) {
            return Err(bad(format!(
                "refers to vertex {} at position {i}, but the part has {n} vertices",
                part.indices[i]
            )));
        }
        check_finite3(path, name, "position", &part.positions)?;
        check_finite3(path, name, "normal", &part.normals)?;
        if let Some(i) = part
            .uvs
            .iter()
            .position(|v| v.iter().any(|x| !x.is_finite()))
        {
            return Err(not_finite(
                path,
                format!("the {name}'s texture coordinate of vertex {i}"),
            ));
        }
    }
    Ok(())
}

/// Checks `speaker.ron` against itself and the skin: ranges, numbers, feature points.
pub fn validate_file(
    file: &SpeakerFile,
    path: &Path,
    skin_vertices: usize,
) -> Result<(), CloneError> {
    let ranges = |what: String| CloneError::Ranges {
        path: path.to_path_buf(),
        what,
    };
    for key in file.ranges.keys() {
        if !NAMES.contains(&key.as_str()) {
            return Err(ranges(format!(
                "names `{key}`, which is not a parameter (expected {})",
                NAMES.join(", ")
            )));
        }
    }
    for name in NAMES {
        let Some(&(min, max)) = file.ranges.get(name) else {
            return Err(ranges(format!(
                "lacks `{name}` (expected a (min, max) for each of {})",
                NAMES.join(", ")
            )));
        };
        if !min.is_finite() || !max.is_finite() {
            return Err(not_finite(path, format!("the range of `{name}`")));
        }
        if min > max {
            return Err(ranges(format!(
                "gives `{name}` the range ({min}, {max}), whose min is above its max"
            )));
        }
    }
    for (r, row) in file.texture_blend.iter().enumerate() {
        if let Some(c) = row.iter().position(|x| !x.is_finite()) {
            return Err(not_finite(
                path,
                format!("texture_blend row {}, column {}", r + 1, c + 1),
            ));
        }
    }
    for (phoneme, target) in &file.targets {
        if target.params.iter().any(|x| !x.is_finite()) {
            return Err(not_finite(
                path,
                format!("the target of phoneme `{phoneme}`"),
            ));
        }
    }
    for (name, &index) in &file.feature_points {
        if index as usize >= skin_vertices {
            return Err(CloneError::FeaturePoint {
                path: path.to_path_buf(),
                name: name.clone(),
                index,
                count: skin_vertices,
            });
        }
    }
    Ok(())
}

/// Loads `dir/{neutral,u,a,i}.png` and checks that they have one size.
pub fn load_textures(dir: &Path) -> Result<CloneTextures, CloneError> {
    let mut images = Vec::with_capacity(4);
    for stem in CloneTextures::NAMES {
        let path = dir.join(format!("{stem}.png"));
        if !path.is_file() {
            return Err(CloneError::Missing {
                path,
                what: "four shape-free textures, textures/neutral.png, u.png, a.png and i.png"
                    .into(),
            });
        }
        let img = image::open(&path).map_err(|e| CloneError::Texture {
            path: path.clone(),
            message: e.to_string(),
        })?;
        images.push((path, img.into_rgba8()));
    }
    let (neutral_path, neutral) = &images[0];
    let (nw, nh) = neutral.dimensions();
    for (path, img) in &images[1..] {
        let (w, h) = img.dimensions();
        if (w, h) != (nw, nh) {
            return Err(CloneError::TextureSize {
                path: path.clone(),
                w,
                h,
                neutral: neutral_path.clone(),
                nw,
                nh,
            });
        }
    }
    let mut it = images.into_iter().map(|(_, img)| img);
    let mut next = || it.next().expect("four textures were loaded");
    Ok(CloneTextures {
        neutral: next(),
        u: next(),
        a: next(),
        i: next(),
    })
}

/// The folder holding the bundled assets: `$TALKINGHEAD_ASSETS`; else the source tree the
/// binary was built from (`CARGO_MANIFEST_DIR/assets`, when it still exists: several checkouts may
/// share one target directory, so the executable's own location can point at another checkout);
/// else the first `assets/speakers` found walking up from the executable (an installed copy).
pub fn assets_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("TALKINGHEAD_ASSETS").filter(|d| !d.is_empty()) {
        return PathBuf::from(dir);
    }
    let source = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets");
    if source.is_dir() {
        return source;
    }
    if let Ok(exe) = std::env::current_exe() {
        for ancestor in exe.ancestors().skip(1) {
            if ancestor.join("assets").join("speakers").is_dir() {
                return ancestor.join("assets");
            }
        }
    }
    source
}

/// `assets/speakers/default`, the speaker every command uses when none is given.
pub fn default_speaker_dir() -> PathBuf {
    assets_dir().join("speakers").join("default")
}

/// A `--speaker` argument: a directory path, or the name of a bundled speaker; `None` is the
/// default speaker.
pub fn resolve_speaker(arg: Option<&str>) -> Result<PathBuf, CloneError> {
    let Some(arg) = arg else {
        return Ok(default_speaker_dir());
    };
    let as_path = PathBuf::from(arg);
    if as_path.is_dir() {
        return Ok(as_path);
    }
    let speakers = assets_dir().join("speakers");
    let bundled = speakers.join(arg);
    if !arg.contains(['/', '\\']) && bundled.is_dir() {
        return Ok(bundled);
    }
    let mut available: Vec<String> = std::fs::read_dir(&speakers)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| e.path().is_dir())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    available.sort();
    Err(CloneError::UnknownSpeaker {
        name: arg.to_string(),
        assets: speakers,
        available: if available.is_empty() {
            "none".into()
        } else {
            available.join(", ")
        },
    })
}
