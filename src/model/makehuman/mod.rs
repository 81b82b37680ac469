//! Importer of the generic head from the `anny` wheel (MakeHuman hm08 base mesh, CC0, with Mika
//! Suominen's Face Units, CC0): the head and neck skin, teeth, tongue and eyes in the bite-plane
//! frame, the 52 Face Units as morph targets, the anatomy targets for synthetic speakers, and
//! the MPEG-4 feature points (see [`landmarks`]).
//!
//! Run by `talkinghead import-makehuman WHEEL.whl -o assets/generic`; its output is committed,
//! so nothing downloads at run time.

pub mod build;
pub mod landmarks;
pub mod obj;
pub mod wheel;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use build::{import_wheel, Imported};

/// What can go wrong importing the wheel.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("cannot open {path}: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a wheel (a zip archive): {reason}")]
    NotZip { path: PathBuf, reason: String },
    #[error("{wheel} lacks `{member}`; expected the anny 0.6.2 wheel (pip download anny==0.6.2 --no-deps)")]
    Missing { wheel: PathBuf, member: String },
    #[error("{wheel}: cannot read `{member}`: {reason}")]
    Member {
        wheel: PathBuf,
        member: String,
        reason: String,
    },
    #[error("{file}, line {line}: {what}")]
    Parse {
        file: String,
        line: usize,
        what: String,
    },
    #[error("the wheel's mesh is not the expected hm08 head: {0}")]
    Geometry(String),
    #[error("cannot write {path}: {reason}")]
    Write { path: PathBuf, reason: String },
}

/// Vertex index ranges (inclusive) per group, from `basemesh_vertex_groups.json`.
pub type VertexGroups = BTreeMap<String, Vec<[u32; 2]>>;

/// Writes `head.glb`, `anatomy.glb`, `head.ron` and `LICENSE.md` into `dir`.
pub fn write_generic(imp: &Imported, dir: &Path) -> Result<(), ImportError> {
    let werr = |path: PathBuf, reason: String| ImportError::Write { path, reason };
    std::fs::create_dir_all(dir).map_err(|e| werr(dir.to_path_buf(), e.to_string()))?;
    let head = dir.join("head.glb");
    crate::model::write_glb(&imp.head, &head).map_err(|e| werr(head.clone(), e.to_string()))?;
    let anatomy = dir.join("anatomy.glb");
    crate::model::write_glb(&imp.anatomy, &anatomy)
        .map_err(|e| werr(anatomy.clone(), e.to_string()))?;
    let ron_path = dir.join("head.ron");
    let text = imp
        .file
        .to_ron()
        .map_err(|e| werr(ron_path.clone(), e.to_string()))?;
    std::fs::write(&ron_path, text).map_err(|e| werr(ron_path.clone(), e.to_string()))?;
    let mask_dir = dir.join("masks");
    std::fs::create_dir_all(&mask_dir).map_err(|e| werr(mask_dir.clone(), e.to_string()))?;
    for (name, mask) in &imp.masks {
        let p = mask_dir.join(format!("{name}.png"));
        mask.save(&p).map_err(|e| werr(p.clone(), e.to_string()))?;
    }
    let lic = dir.join("LICENSE.md");
    std::fs::write(&lic, license_text(imp)).map_err(|e| werr(lic.clone(), e.to_string()))?;
    Ok(())
}

fn license_text(imp: &Imported) -> String {
    format!(
        r#"# assets/generic — provenance and licence

Derived by `talkinghead import-makehuman` from the Python wheel **anny 0.6.2** (PyPI,
`anny-0.6.2-py3-none-any.whl`, sha256 `{sha}`), regenerated with

    scripts/import-generic
    # = pip download anny==0.6.2 --no-deps -d TMP && cargo run -- import-makehuman TMP/anny-0.6.2-py3-none-any.whl -o assets/generic

Sources inside the wheel (`anny/data/`):

- `mpfb2/3dobjs/base.obj` — the **MakeHuman hm08 base mesh**; `mpfb2/mesh_metadata/basemesh_vertex_groups.json`
  (vertex groups); `mpfb2/textures/mpfb_lips.jpg` (lip mask, used to pick the lip feature points);
  `mpfb2/targets/**` (anatomy targets: macrodetails, head, chin, mouth, nose, cheek, neck, ears,
  eyes, eyebrows, forehead). These come from MPFB2 / MakeHuman and are released under
  **CC0 1.0 Universal** (anny's `data/mpfb2/LICENSE.md`). The OBJ's own header reads: "This asset
  was explicitly released as CC0 in september 2020 … The copyright holders at the point of the
  release to CC0 were: Copyright (C) 2020 Data Collection AB, https://www.datacollection.se;
  Copyright (C) 2020 Joel Palmius; Copyright (C) 2020 Jonas Hauquier."
- `faceunits01/targets/faceunits/*.target` — the **Face Units** asset pack by **Mika Suominen**
  (52 ARKit-named facial units), released under **CC0 1.0 Universal**, as anny's README states.

anny's own code (Apache-2.0, NAVER Corporation) is not used; only the CC0 data above.

## What the files hold
- `head.glb` — parts {parts}, in metres, bite-plane frame (origin at the midpoint of the
  upper incisors' cutting edge, x to the speaker's left, y up, z forward); the Face Units are morph
  targets named as in the source, on every part they move by ≥ {min_mm} mm.
- `anatomy.glb` — the same parts and vertices, with the anatomy targets as morph targets named by
  their path under `mpfb2/targets/` without extension (e.g. `chin/chin-jaw-drop-incr`). MakeHuman
  combines the macrodetails by weights: with gender g ∈ [0, 1] (0 female, 1 male) and age
  interpolated between the baby/child/young/old targets (age 0.5 = young, 1 = old; 0.1875 = child),
  the body is `Σ w_gender·w_age · universal-<gender>-<age>-averagemuscle-averageweight`
  (muscle and weight held at average). The base mesh itself is the neutral gender/young adult.
- `masks/*.png` — MakeHuman's skin masks (`mpfb2/textures/mpfb_<name>.jpg`: lips, inside-mouth,
  face, ears, eyelids) resampled into the skin's UV square (1024²), for the shape-free textures.
- `head.ron` — the MPEG-4 feature points (skin vertex indices, each with the rule that picked it),
  FAPU, the jaw pivot, the frame transform from hm08, and each part's map to hm08 vertex indices
  (`source_vertices`) so that UV-seam duplicates can be welded.

The derived files are dedicated to the public domain as their sources are (CC0 1.0).
"#,
        sha = imp.wheel_sha256,
        parts = imp
            .head
            .parts
            .iter()
            .map(|p| format!("`{}`", p.name))
            .collect::<Vec<_>>()
            .join(", "),
        min_mm = build::MIN_TARGET_MM,
    )
}
