//! The generic head (`assets/generic/`): `head.glb` (skin, teeth, tongue, eyes with the Face Units
//! as morph targets) and `head.ron`, what the mesh alone does not say: the MPEG-4 feature points,
//! FAPU, the jaw pivot and each part's map to the hm08 source vertices.
//!
//! Written by `talkinghead import-makehuman` ([`crate::model::makehuman`]); read by the rigging
//! and fitting code through [`GenericHead::load`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::glb::{read_glb, GlbError};
use super::mesh::MeshSet;
use super::speaker::Fapu;

/// The contents of `head.ron`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HeadFile {
    /// Where the mesh comes from (package, version, files).
    pub source: String,
    /// hm08 (MakeHuman, converted to mm) → bite-plane frame.
    pub frame: Frame,
    /// The skin's UVs were rescaled to fill the texture: `hm08_uv = offset + scale · uv`
    /// (both in the glTF convention, origin top-left), so MakeHuman's masks can still be sampled.
    pub skin_uv_to_source: UvTransform,
    /// MPEG-4 FDP name → skin vertex index.
    pub feature_points: BTreeMap<String, u32>,
    /// FDP name → the geometric rule that picked it on the neutral mesh.
    pub feature_point_rules: BTreeMap<String, String>,
    /// FDP points on the eyeballs (3.5, 3.6: pupils) → vertex index in the `eyes` part.
    pub eye_points: BTreeMap<String, u32>,
    /// FAPU measured on the neutral mesh (mm).
    pub fapu: Fapu,
    /// The jaw's rotation centre (mm, bite-plane frame): the TMJ axis runs through it along x.
    pub jaw_pivot: [f64; 3],
    /// Part name → for each of its vertices, the hm08 source vertex (UV seams duplicate a source
    /// vertex; weld by this map).
    pub source_vertices: BTreeMap<String, Vec<u32>>,
}

/// A rigid transform `p_bite = axes · (p_hm08_mm − origin)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// The bite-plane origin in hm08 coordinates, mm.
    pub origin: [f64; 3],
    /// Rows: the bite-plane x, y and z axes in hm08 coordinates.
    pub axes: [[f64; 3]; 3],
}

impl Frame {
    /// A position in hm08 mm → bite-plane mm.
    pub fn point(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [
            p[0] - self.origin[0],
            p[1] - self.origin[1],
            p[2] - self.origin[2],
        ];
        self.vector(d)
    }

    /// A displacement in hm08 → bite-plane (rotation only).
    pub fn vector(&self, d: [f64; 3]) -> [f64; 3] {
        let a = &self.axes;
        [
            a[0][0] * d[0] + a[0][1] * d[1] + a[0][2] * d[2],
            a[1][0] * d[0] + a[1][1] * d[1] + a[1][2] * d[2],
            a[2][0] * d[0] + a[2][1] * d[1] + a[2][2] * d[2],
        ]
    }
}

/// `source = offset + scale · uv`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UvTransform {
    pub offset: [f64; 2],
    pub scale: f64,
}

impl UvTransform {
    pub fn apply(&self, uv: [f32; 2]) -> [f64; 2] {
        [
            self.offset[0] + self.scale * uv[0] as f64,
            self.offset[1] + self.scale * uv[1] as f64,
        ]
    }
}

/// What can go wrong loading the generic head.
#[derive(Debug, thiserror::Error)]
pub enum GenericError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Ron { path: PathBuf, reason: String },
    #[error(transparent)]
    Glb(#[from] GlbError),
    #[error("{path}: {what}")]
    Inconsistent { path: PathBuf, what: String },
}

/// The generic head: its mesh (mm) and `head.ron`.
#[derive(Clone, Debug)]
pub struct GenericHead {
    pub mesh: MeshSet,
    pub file: HeadFile,
}

impl HeadFile {
    /// Pretty RON, as committed.
    pub fn to_ron(&self) -> Result<String, ron::Error> {
        let cfg = ron::ser::PrettyConfig::new()
            .depth_limit(2)
            .struct_names(true);
        ron::ser::to_string_pretty(self, cfg)
    }
}

impl GenericHead {
    /// Loads `dir/head.glb` and `dir/head.ron` and checks that they agree.
    pub fn load(dir: &Path) -> Result<GenericHead, GenericError> {
        let mesh = read_glb(&dir.join("head.glb"))?;
        let ron_path = dir.join("head.ron");
        let text = std::fs::read_to_string(&ron_path).map_err(|source| GenericError::Read {
            path: ron_path.clone(),
            source,
        })?;
        let file: HeadFile = ron::from_str(&text).map_err(|e| GenericError::Ron {
            path: ron_path.clone(),
            reason: e.to_string(),
        })?;
        let bad = |what: String| GenericError::Inconsistent {
            path: ron_path.clone(),
            what,
        };
        for (name, src) in &file.source_vertices {
            let part = mesh
                .part(name)
                .ok_or_else(|| bad(format!("part `{name}` is not in head.glb")))?;
            if part.vertex_count() != src.len() {
                return Err(bad(format!(
                    "source_vertices of `{name}` has {} entries for {} vertices",
                    src.len(),
                    part.vertex_count()
                )));
            }
        }
        let skin = mesh
            .part("skin")
            .ok_or_else(|| bad("head.glb has no `skin` part".into()))?;
        if let Some((k, v)) = file
            .feature_points
            .iter()
            .find(|(_, &v)| v as usize >= skin.vertex_count())
        {
            return Err(bad(format!(
                "feature point {k} is vertex {v}, beyond the skin's {}",
                skin.vertex_count()
            )));
        }
        Ok(GenericHead { mesh, file })
    }

    /// The skin part.
    pub fn skin(&self) -> &super::mesh::Part {
        self.mesh.part("skin").expect("checked by load")
    }

    /// The position (mm) of a feature point on the skin.
    pub fn feature_point(&self, fdp: &str) -> Option<[f32; 3]> {
        let v = *self.file.feature_points.get(fdp)?;
        self.skin().positions.get(v as usize).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn committed() -> GenericHead {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/generic");
        GenericHead::load(&dir).expect("assets/generic loads")
    }

    #[test]
    fn parts_and_face_units() {
        let g = committed();
        let names: Vec<&str> = g.mesh.parts.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            ["skin", "upper_teeth", "lower_teeth", "tongue", "eyes"]
        );
        let skin = g.skin();
        assert!(skin.target("jawOpen").is_some() && skin.target("mouthFunnel").is_some());
        // MakeHuman's jawOpen moves the lower teeth and the tongue too; nothing moves the upper
        // teeth (rigid with the skull).
        assert!(g
            .mesh
            .part("lower_teeth")
            .unwrap()
            .target("jawOpen")
            .is_some());
        assert!(g.mesh.part("tongue").unwrap().target("jawOpen").is_some());
        assert!(g.mesh.part("upper_teeth").unwrap().targets.is_empty());
        for p in &g.mesh.parts {
            assert_eq!(p.uvs.len(), p.vertex_count(), "{}", p.name);
            assert_eq!(p.normals.len(), p.vertex_count(), "{}", p.name);
        }
    }

    #[test]
    fn bite_plane_frame_origin_at_the_upper_incisors() {
        let g = committed();
        let (lo, hi) = g.mesh.part("upper_teeth").unwrap().bounds().unwrap();
        // The incisors' cutting edge is the lowest, most forward point of the upper teeth.
        assert!(lo[1].abs() < 0.5 && hi[2].abs() < 0.5, "{lo:?} {hi:?}");
        assert!((lo[0] + hi[0]).abs() < 0.1, "symmetric about x = 0");
    }

    #[test]
    fn feature_points_have_sane_geometry() {
        let g = committed();
        println!("FDP    x (mm)   y (mm)   z (mm)   vertex  rule");
        for (k, &v) in &g.file.feature_points {
            let p = g.skin().positions[v as usize];
            println!(
                "{k:<5} {:8.1} {:8.1} {:8.1} {v:8}  {}",
                p[0], p[1], p[2], g.file.feature_point_rules[k]
            );
        }
        println!("FAPU (mm): {:?}", g.file.fapu);
        assert!(g.file.feature_points.len() >= 30);
        let p = |k: &str| g.feature_point(k).unwrap_or_else(|| panic!("FDP {k}"));
        // The nose tip is the most forward feature point.
        for k in g.file.feature_points.keys() {
            assert!(p("9.3")[2] >= p(k)[2], "9.3 behind {k}");
        }
        // Lip corners left (+x) and right (−x) of the midline, mirror images.
        assert!(p("8.3")[0] > 15.0 && p("8.4")[0] < -15.0);
        assert!((p("8.3")[0] + p("8.4")[0]).abs() < 1.0);
        // Top to bottom along the face.
        let order = [
            "11.1", "9.3", "9.15", "8.1", "2.2", "2.3", "8.2", "2.10", "2.1",
        ];
        for w in order.windows(2) {
            assert!(p(w[0])[1] > p(w[1])[1], "{} not above {}", w[0], w[1]);
        }
        assert!(p("11.4")[1] > p("11.1")[1]);
        // Eyes: outer corners further out than inner ones, lids above/below, brows above.
        assert!(p("3.7")[0] > p("3.11")[0] && p("3.11")[0] > 0.0);
        assert!(p("3.12")[0] < p("3.8")[0] && p("3.8")[0] < 0.0);
        assert!(p("3.1")[1] > p("3.3")[1] && p("3.2")[1] > p("3.4")[1]);
        assert!(p("4.3")[1] > p("3.1")[1] && p("4.4")[1] > p("3.2")[1]);
        // The eyes are above the nose tip, the chin below the mouth corners.
        assert!(p("3.1")[1] > p("9.3")[1] && p("2.10")[1] < p("8.3")[1]);
        // Nostrils either side of the nose tip.
        assert!(p("9.1")[0] > 5.0 && p("9.2")[0] < -5.0);
        let f = g.file.fapu;
        assert!((50.0..75.0).contains(&f.es0), "eye separation {}", f.es0);
        assert!((35.0..65.0).contains(&f.mw0), "mouth width {}", f.mw0);
        assert!(f.irisd0 > 5.0 && f.ens0 > 20.0 && f.mns0 > 8.0, "{f:?}");
    }
}
