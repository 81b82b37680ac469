//! `session.ron`: what a motion-capture session says about its marker file (docs/ARCHITECTURE.md,
//! "Session"): which markers are rigid with the skull, on the lower teeth, on the lip contours, on
//! the skin and the throat; which frame holds which configuration; feature-point pairings; the
//! camera of the photos. Loading checks it against itself and against the marker file.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::c3d::{read_c3d, C3dError, MarkerData};
use super::trc::{read_trc, TrcError};
use crate::phonetics::inventory;

/// The contents of `session.ron`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Session {
    pub speaker: String,
    /// The marker file, relative to `session.ron`: `.c3d` or `.trc`.
    pub markers: String,
    pub units: Units,
    /// Rigid with the head (head-motion removal); includes the upper-teeth markers.
    pub skull: Vec<String>,
    /// On the lower teeth.
    pub teeth: Vec<String>,
    /// On the lip contours.
    pub lips: Vec<String>,
    /// Skin fleshpoints.
    pub beads: Vec<String>,
    /// The beads on the front of the neck (a subset of `beads`).
    pub throat: Vec<String>,
    pub bite_plane: BitePlane,
    pub configurations: Vec<Configuration>,
    /// MPEG-4 FDP name → marker label.
    pub feature_points: Vec<(String, String)>,
    pub camera: Option<CameraCalibration>,
    /// Names this file uses for markers the marker file labels otherwise: `(name here, label in
    /// the marker file)`, e.g. `("LP03", "LUL")`; the marker file is read as if so labelled. A
    /// name with no alias and no exact label also matches a label that ends in `:name` (Vicon
    /// writes `Subject:LUL`) when only one does.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub aliases: Vec<(String, String)>,
    /// The markers' radius: their recorded centres sit this far off the surface (skin or
    /// teeth) along its normal. `None`: points on the surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_radius: Option<MarkerRadius>,
}

/// The radius of the markers, mm: one for all, or per group (`skull`, `teeth`, `lips`, `beads`,
/// `throat`; a group not listed has radius 0, and `throat` defaults to the `beads` value).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MarkerRadius {
    All(f64),
    PerGroup(Vec<(String, f64)>),
}

/// The groups a per-group marker radius may name.
pub const RADIUS_GROUPS: [&str; 5] = ["skull", "teeth", "lips", "beads", "throat"];

/// The unit of the marker coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Units {
    Millimetre,
}

impl Units {
    /// The unit string C3D and TRC files carry.
    pub fn symbol(self) -> &'static str {
        match self {
            Units::Millimetre => "mm",
        }
    }
}

/// The three upper-teeth markers that define the bite plane.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BitePlane {
    pub incisor: String,
    pub left_molar: String,
    pub right_molar: String,
}

/// One configuration: a frame of the marker file and its label.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Configuration {
    /// 0-based frame index into the marker file.
    pub frame: usize,
    /// `neutral`, a SAMPA phoneme, or a consonant with its vowel context (`p_a`).
    pub label: String,
    /// A shape-free texture, or with `camera`, a photo; relative to `session.ron`.
    #[serde(default)]
    pub texture: Option<String>,
}

/// A calibrated pinhole camera, fixed in the lab. Pixel `(u, v)` (origin top-left, v down) of a
/// point `X` in the marker file's coordinates (the lab's, as the markers were recorded):
/// `Xc = pose · [X, 1]` (camera frame: x right, y down, z forward, mm), then
/// `u = fx·Xc.x/Xc.z + cx`, `v = fy·Xc.y/Xc.z + cy`. Each configuration's photo is taken at its
/// marker frame, so the head stands in it where that frame's markers put it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraCalibration {
    /// `[fx, fy, cx, cy]` in pixels.
    pub intrinsics: Vec<f64>,
    /// 4×4 row-major: camera from lab.
    pub pose: Vec<f64>,
    /// `[width, height]` in pixels.
    pub size: Vec<u32>,
}

impl CameraCalibration {
    /// The pixel a point (lab coordinates, mm) projects to, and its depth (mm).
    pub fn project(&self, p: [f64; 3]) -> ([f64; 2], f64) {
        let m = &self.pose;
        let c: Vec<f64> = (0..3)
            .map(|r| m[4 * r] * p[0] + m[4 * r + 1] * p[1] + m[4 * r + 2] * p[2] + m[4 * r + 3])
            .collect();
        let k = &self.intrinsics;
        ([k[0] * c[0] / c[2] + k[2], k[1] * c[1] / c[2] + k[3]], c[2])
    }
}

/// What can be wrong with a session. Every message names the file and the field.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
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
    #[error(transparent)]
    C3d(#[from] C3dError),
    #[error(transparent)]
    Trc(#[from] TrcError),
}

/// Whether `label` is a configuration label: `neutral`, a phoneme, or `C_V`.
pub fn valid_label(label: &str) -> bool {
    if label == "neutral" {
        return true;
    }
    let known = |s: &str| inventory::info(s).is_some();
    match label.split_once('_') {
        Some((c, v)) => known(c) && known(v),
        None => known(label),
    }
}

impl Session {
    /// Reads and checks `path` (a `session.ron`).
    pub fn load(path: &Path) -> Result<Session, SessionError> {
        let text = std::fs::read_to_string(path).map_err(|source| SessionError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let session: Session = crate::model::ron_error::from_ron_str(path, &text)?;
        session.validate(path)?;
        Ok(session)
    }

    /// Pretty RON, as written by the generator.
    pub fn to_ron(&self) -> Result<String, ron::Error> {
        let cfg = ron::ser::PrettyConfig::new()
            .depth_limit(1)
            .struct_names(true);
        ron::ser::to_string_pretty(self, cfg)
    }

    /// Every marker name the session mentions, with the field that mentions it.
    pub fn named_markers(&self) -> Vec<(&'static str, &str)> {
        let mut v: Vec<(&'static str, &str)> = Vec::new();
        for (field, list) in [
            ("skull", &self.skull),
            ("teeth", &self.teeth),
            ("lips", &self.lips),
            ("beads", &self.beads),
            ("throat", &self.throat),
        ] {
            v.extend(list.iter().map(|s| (field, s.as_str())));
        }
        v.push(("bite_plane", &self.bite_plane.incisor));
        v.push(("bite_plane", &self.bite_plane.left_molar));
        v.push(("bite_plane", &self.bite_plane.right_molar));
        v.extend(
            self.feature_points
                .iter()
                .map(|(_, m)| ("feature_points", m.as_str())),
        );
        v
    }

    /// The radius of the marker `name` (0 without `marker_radius`).
    pub fn radius_of(&self, name: &str) -> f64 {
        let group = |g: &str| match g {
            "skull" => self.skull.iter().any(|m| m == name),
            "teeth" => self.teeth.iter().any(|m| m == name),
            "lips" => self.lips.iter().any(|m| m == name),
            "beads" => self.beads.iter().any(|m| m == name),
            "throat" => self.throat.iter().any(|m| m == name),
            _ => false,
        };
        match &self.marker_radius {
            None => 0.0,
            Some(MarkerRadius::All(r)) => *r,
            Some(MarkerRadius::PerGroup(list)) => {
                let of = |g: &str| list.iter().find(|(n, _)| n == g).map(|(_, r)| *r);
                if group("throat") {
                    if let Some(r) = of("throat") {
                        return r;
                    }
                }
                RADIUS_GROUPS
                    .iter()
                    .filter(|g| **g != "throat" && group(g))
                    .find_map(|g| of(g))
                    .unwrap_or(0.0)
            }
        }
    }

    /// The marker file's column of each name the session uses: through `aliases`, then the
    /// exact label, then the one label ending in `:name`. Errors give the field and what is
    /// missing or ambiguous.
    pub fn resolve(&self, labels: &[String]) -> Result<BTreeMap<String, usize>, (String, String)> {
        let mut out = BTreeMap::new();
        let column = |l: &str| labels.iter().position(|x| x == l);
        for (field, name) in self.named_markers() {
            if out.contains_key(name) {
                continue;
            }
            let alias = self.aliases.iter().find(|(n, _)| n == name);
            let col = if let Some((_, lab)) = alias {
                let c = column(lab).ok_or_else(|| {
                    (
                        "aliases".to_string(),
                        format!("maps `{name}` to the label `{lab}`, which is not"),
                    )
                })?;
                if let Some(own) = column(name).filter(|&o| o != c) {
                    return Err((
                        "aliases".into(),
                        format!(
                            "maps `{name}` to `{lab}`, but a marker labelled `{name}` (column {}) is there too: which one is meant",
                            own + 1
                        ),
                    ));
                }
                c
            } else if let Some(c) = column(name) {
                c
            } else {
                let suffix = format!(":{name}");
                let hits: Vec<usize> = (0..labels.len())
                    .filter(|&i| labels[i].ends_with(&suffix))
                    .collect();
                match hits.as_slice() {
                    [c] => *c,
                    [] => {
                        return Err((
                            field.to_string(),
                            format!("names `{name}`, which is not labelled (nor `…:{name}`)"),
                        ))
                    }
                    many => {
                        let l: Vec<&str> = many.iter().map(|&i| labels[i].as_str()).collect();
                        return Err((
                            field.to_string(),
                            format!(
                                "names `{name}`, which is ambiguous: {} all end in `:{name}` (add an alias)",
                                l.join(", ")
                            ),
                        ));
                    }
                }
            };
            if let Some((other, _)) = out.iter().find(|(_, &c)| c == col) {
                return Err((
                    field.to_string(),
                    format!(
                        "names `{name}` and `{other}`, which are the same marker `{}`",
                        labels[col]
                    ),
                ));
            }
            out.insert(name.to_string(), col);
        }
        Ok(out)
    }

    /// `data` with the columns the session uses labelled by the session's names.
    fn relabel(&self, mut data: MarkerData) -> Result<MarkerData, (String, String)> {
        let map = self.resolve(&data.labels)?;
        for (name, &col) in &map {
            data.labels[col] = name.clone();
        }
        Ok(data)
    }

    /// Checks the session against itself; `path` names it in errors.
    pub fn validate(&self, path: &Path) -> Result<(), SessionError> {
        let bad = |field: &str, what: String| SessionError::Invalid {
            path: path.to_path_buf(),
            field: field.into(),
            what,
        };
        for (field, list) in [
            ("skull", &self.skull),
            ("teeth", &self.teeth),
            ("lips", &self.lips),
            ("beads", &self.beads),
        ] {
            if list.is_empty() {
                return Err(bad(field, "is empty".into()));
            }
        }
        let mut owner: BTreeMap<&str, &str> = BTreeMap::new();
        for (field, list) in [
            ("skull", &self.skull),
            ("teeth", &self.teeth),
            ("lips", &self.lips),
            ("beads", &self.beads),
        ] {
            for m in list {
                if let Some(other) = owner.insert(m, field) {
                    return Err(bad(
                        field,
                        format!("names `{m}`, which `{other}` names too"),
                    ));
                }
            }
        }
        let beads: BTreeSet<&str> = self.beads.iter().map(String::as_str).collect();
        if let Some(t) = self.throat.iter().find(|t| !beads.contains(t.as_str())) {
            return Err(bad(
                "throat",
                format!("names `{t}`, which is not in `beads`"),
            ));
        }
        let bp = &self.bite_plane;
        for m in [&bp.incisor, &bp.left_molar, &bp.right_molar] {
            if !self.skull.contains(m) {
                return Err(bad(
                    "bite_plane",
                    format!("names `{m}`, which is not in `skull`"),
                ));
            }
        }
        for (fdp, m) in &self.feature_points {
            if !owner.contains_key(m.as_str()) {
                return Err(bad(
                    "feature_points",
                    format!("pairs {fdp} with `{m}`, which no marker group names"),
                ));
            }
        }
        let radii: Vec<(String, f64)> = match &self.marker_radius {
            None => Vec::new(),
            Some(MarkerRadius::All(r)) => vec![("all".into(), *r)],
            Some(MarkerRadius::PerGroup(l)) => l.clone(),
        };
        for (g, r) in &radii {
            if g != "all" && !RADIUS_GROUPS.contains(&g.as_str()) {
                return Err(bad(
                    "marker_radius",
                    format!(
                        "names the group `{g}`; expected one of {}",
                        RADIUS_GROUPS.join(", ")
                    ),
                ));
            }
            if !r.is_finite() || *r < 0.0 || *r > 10.0 {
                return Err(bad(
                    "marker_radius",
                    format!("gives `{g}` the radius {r} mm; expected 0 to 10 mm"),
                ));
            }
        }
        let mut aliased = BTreeSet::new();
        for (name, label) in &self.aliases {
            if !owner.contains_key(name.as_str()) {
                return Err(bad(
                    "aliases",
                    format!("maps `{name}` (to `{label}`), a name no marker group uses"),
                ));
            }
            if !aliased.insert(label.as_str()) {
                return Err(bad(
                    "aliases",
                    format!("maps two names to the label `{label}`"),
                ));
            }
        }
        if !self.configurations.iter().any(|c| c.label == "neutral") {
            return Err(bad(
                "configurations",
                "has no `neutral` configuration (it is required)".into(),
            ));
        }
        let mut labels = BTreeSet::new();
        for c in &self.configurations {
            if !valid_label(&c.label) {
                return Err(bad(
                    "configurations",
                    format!("has the label `{}`, which is neither `neutral`, a SAMPA phoneme, nor a consonant_vowel pair", c.label),
                ));
            }
            if !labels.insert(c.label.as_str()) {
                return Err(bad("configurations", format!("has `{}` twice", c.label)));
            }
        }
        if let Some(cam) = &self.camera {
            if cam.intrinsics.len() != 4 || cam.pose.len() != 16 || cam.size.len() != 2 {
                return Err(bad(
                    "camera",
                    "needs intrinsics [fx, fy, cx, cy], a pose of 16 numbers and a size [w, h]"
                        .into(),
                ));
            }
        }
        Ok(())
    }

    /// Reads the marker file next to `session_path` (by its extension) and checks it against the
    /// session: units agree, every name the session uses is present, every frame exists. Markers
    /// in no group are allowed, with a warning.
    pub fn load_markers(&self, session_path: &Path) -> Result<MarkerData, SessionError> {
        self.load_markers_and_labels(session_path).map(|(d, _)| d)
    }

    /// As [`Session::load_markers`], with the marker file's own labels (before `aliases` and
    /// subject prefixes gave the session's names to the columns it uses).
    pub fn load_markers_and_labels(
        &self,
        session_path: &Path,
    ) -> Result<(MarkerData, Vec<String>), SessionError> {
        let dir = session_path.parent().unwrap_or(Path::new("."));
        let file = dir.join(&self.markers);
        let bad = |field: &str, what: String| SessionError::Invalid {
            path: session_path.to_path_buf(),
            field: field.into(),
            what,
        };
        let data = match file
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_lowercase)
            .as_deref()
        {
            Some("c3d") => read_c3d(&file)?,
            Some("trc") => read_trc(&file)?,
            _ => {
                return Err(bad(
                    "markers",
                    format!("`{}` is neither a .c3d nor a .trc file", self.markers),
                ))
            }
        };
        if data.units.trim() != self.units.symbol() {
            return Err(bad(
                "units",
                format!(
                    "is {:?} but {} is in `{}`",
                    self.units,
                    file.display(),
                    data.units
                ),
            ));
        }
        let file_labels = data.labels.clone();
        let data = self
            .relabel(data)
            .map_err(|(field, what)| bad(&field, format!("{what} in {}", file.display())))?;
        let named: BTreeSet<&str> = self.named_markers().into_iter().map(|(_, m)| m).collect();
        let stray: Vec<&str> = data
            .labels
            .iter()
            .map(String::as_str)
            .filter(|l| !named.contains(l))
            .collect();
        if !stray.is_empty() {
            log::warn!(
                "{}: {} markers belong to no group and are ignored: {}",
                file.display(),
                stray.len(),
                stray.join(", ")
            );
        }
        if let Some(c) = self
            .configurations
            .iter()
            .find(|c| c.frame >= data.frames.len())
        {
            return Err(bad(
                "configurations",
                format!(
                    "puts `{}` at frame {} but {} has {} frames",
                    c.label,
                    c.frame,
                    file.display(),
                    data.frames.len()
                ),
            ));
        }
        Ok((data, file_labels))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Session {
        Session {
            speaker: "t".into(),
            markers: "m.trc".into(),
            units: Units::Millimetre,
            skull: vec!["SK01".into(), "UT1".into(), "UT2".into(), "UT3".into()],
            teeth: vec!["LT01".into()],
            lips: vec!["LP01".into()],
            beads: vec!["B001".into(), "B002".into()],
            throat: vec!["B002".into()],
            bite_plane: BitePlane {
                incisor: "UT1".into(),
                left_molar: "UT2".into(),
                right_molar: "UT3".into(),
            },
            configurations: vec![
                Configuration {
                    frame: 0,
                    label: "neutral".into(),
                    texture: None,
                },
                Configuration {
                    frame: 1,
                    label: "p_a".into(),
                    texture: Some("tex/0001.png".into()),
                },
            ],
            feature_points: vec![("8.3".into(), "LP01".into())],
            camera: Some(CameraCalibration {
                intrinsics: vec![100.0, 100.0, 64.0, 64.0],
                pose: vec![
                    1., 0., 0., 0., 0., -1., 0., 0., 0., 0., -1., 500., 0., 0., 0., 1.,
                ],
                size: vec![128, 128],
            }),
            aliases: vec![],
            marker_radius: None,
        }
    }

    #[test]
    fn ron_round_trip_and_the_design_example_parses() {
        let s = small();
        let text = s.to_ron().unwrap();
        let back: Session = ron::from_str(&text).unwrap();
        assert_eq!(back, s);
        let design = r#"Session(speaker: "f1", markers: "markers.c3d", units: Millimetre,
          skull: ["SK01", "UT1", "UT2", "UT3"], teeth: ["LT01"], lips: ["LP01", "LP02"],
          beads: ["B017", "B201"], throat: ["B201"],
          bite_plane: (incisor: "UT1", left_molar: "UT2", right_molar: "UT3"),
          configurations: [(frame: 0, label: "neutral"), (frame: 1, label: "a", texture: Some("tex/0001.png"))],
          feature_points: [("9.3", "B017"), ("8.3", "LP02")],
          camera: Some((intrinsics: [800, 800, 64, 64], pose: [1,0,0,0, 0,-1,0,0, 0,0,-1,500, 0,0,0,1], size: [128, 128])))"#;
        let d: Session = ron::from_str(design).unwrap();
        d.validate(Path::new("session.ron")).unwrap();
        // The camera looks down −z from z = 500: the origin is at the image centre, 500 mm away.
        let (px, depth) = d.camera.as_ref().unwrap().project([0.0, 0.0, 0.0]);
        assert_eq!((px, depth), ([64.0, 64.0], 500.0));
        let (up, _) = d.camera.as_ref().unwrap().project([0.0, 10.0, 0.0]);
        assert!(up[1] < 64.0, "y up in the bite plane is up in the image");
    }

    #[test]
    fn validation_names_file_and_field() {
        let p = Path::new("dir/session.ron");
        let check = |s: Session, field: &str, needle: &str| {
            let e = s.validate(p).unwrap_err().to_string();
            assert!(
                e.contains("dir/session.ron") && e.contains(field) && e.contains(needle),
                "{e}"
            );
        };
        let mut s = small();
        s.configurations.remove(0);
        check(s, "configurations", "neutral");
        let mut s = small();
        s.configurations[1].label = "qq_a".into();
        check(s, "configurations", "qq_a");
        let mut s = small();
        s.throat.push("B999".into());
        check(s, "throat", "B999");
        let mut s = small();
        s.bite_plane.incisor = "B001".into();
        check(s, "bite_plane", "B001");
        let mut s = small();
        s.feature_points.push(("9.3".into(), "X".into()));
        check(s, "feature_points", "`X`");
        let mut s = small();
        s.lips.push("SK01".into());
        check(s, "lips", "SK01");
    }
}
