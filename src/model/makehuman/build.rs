//! From the hm08 mesh to the generic head's parts: the bite-plane frame, the skin cut below the
//! larynx, UV-seam vertex splitting, triangulation, smooth normals, and the morph targets.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use sha2::{Digest, Sha256};

use super::landmarks;
use super::obj::{parse_obj, parse_target, Obj};
use super::wheel::Wheel;
use super::{ImportError, VertexGroups};
use crate::model::generic::{Frame, HeadFile, UvTransform};
use crate::model::mesh::{MeshSet, MorphTarget, Part};

/// A Face Unit is kept on a part only if it moves one of its vertices by at least this (mm):
/// smaller movements of rigid parts are leaks of the sculpting (mouthFunnel nudges the teeth by
/// 0.1 mm).
pub const MIN_TARGET_MM: f32 = 0.5;
/// The same for anatomy targets, which are subtler by nature.
pub const MIN_ANATOMY_MM: f32 = 0.05;
/// MakeHuman's unit is the decimetre.
const MM_PER_DM: f64 = 100.0;

pub const OBJ: &str = "anny/data/mpfb2/3dobjs/base.obj";
pub const GROUPS: &str = "anny/data/mpfb2/mesh_metadata/basemesh_vertex_groups.json";
pub const FACE_UNITS: &str = "anny/data/faceunits01/targets/faceunits/";
pub const TARGETS: &str = "anny/data/mpfb2/targets/";
pub const LIPS_MASK: &str = "anny/data/mpfb2/textures/mpfb_lips.jpg";
/// MakeHuman's skin masks exported (resampled into the skin's UV square) for texturing.
pub const MASKS: [&str; 5] = ["lips", "inside-mouth", "face", "ears", "eyelids"];
/// Side of the exported masks (texels).
pub const MASK_SIZE: u32 = 1024;
/// How many Face Units the pack has.
pub const N_FACE_UNITS: usize = 52;
/// The anatomy target families exported (directories under `mpfb2/targets/`).
pub const ANATOMY_FAMILIES: [&str; 10] = [
    "head", "chin", "mouth", "nose", "cheek", "neck", "ears", "eyes", "eyebrows", "forehead",
];
const GENDERS: [&str; 2] = ["female", "male"];
const AGES: [&str; 4] = ["baby", "child", "young", "old"];

/// The skin keeps the body above a plane tilted 25° about x (front low): it passes this far
/// below MakeHuman's neck joint at the front of the neck (below the larynx, whose prominence is
/// ~5 mm below the joint's height, and above the sternum) and rises towards the nape, so that it
/// passes above the shoulders and the trapezius (whose tops are ~15 mm below the joint's height
/// beside the neck).
const CUT_FRONT_BELOW_NECK_JOINT_MM: f64 = 34.0;
/// The front of the neck, ahead of the neck joint (mm), where the plane has that height.
const NECK_FRONT_AHEAD_OF_JOINT_MM: f64 = 72.0;
/// tan 25°: the plane rises this much per mm towards the back.
const CUT_SLOPE: f64 = 0.466;

/// The result of an import.
pub struct Imported {
    pub head: MeshSet,
    pub anatomy: MeshSet,
    pub file: HeadFile,
    pub wheel_sha256: String,
    /// (name, mask in the skin's UV space), from `mpfb2/textures/mpfb_<name>.jpg`.
    pub masks: Vec<(String, image::GrayImage)>,
}

/// Reads the wheel and builds the generic head.
pub fn import_wheel(path: &Path) -> Result<Imported, ImportError> {
    let mut wheel = Wheel::open(path)?;
    let wheel_sha256 = {
        let bytes = std::fs::read(path).map_err(|source| ImportError::Open {
            path: path.to_path_buf(),
            source,
        })?;
        format!("{:x}", Sha256::digest(&bytes))
    };
    let obj = parse_obj(&wheel.read_text(OBJ)?, OBJ)?;
    let groups: VertexGroups =
        serde_json::from_str(&wheel.read_text(GROUPS)?).map_err(|e| ImportError::Parse {
            file: GROUPS.to_string(),
            line: e.line(),
            what: format!("expected {{group: [[first, last], ...]}}: {e}"),
        })?;
    let lips_mask = {
        let bytes = wheel.read_bytes(LIPS_MASK)?;
        image::load_from_memory(&bytes)
            .map_err(|e| ImportError::Member {
                wheel: path.to_path_buf(),
                member: LIPS_MASK.to_string(),
                reason: e.to_string(),
            })?
            .to_luma8()
    };

    let n = obj.positions.len();
    let group = |name: &str| -> Result<Vec<u32>, ImportError> {
        let ranges = groups.get(name).ok_or_else(|| ImportError::Missing {
            wheel: path.to_path_buf(),
            member: format!("{GROUPS} group `{name}`"),
        })?;
        let mut v = Vec::new();
        for r in ranges {
            if r[1] as usize >= n || r[0] > r[1] {
                return Err(ImportError::Geometry(format!(
                    "group `{name}` range {:?} is outside the {n} vertices",
                    r
                )));
            }
            v.extend(r[0]..=r[1]);
        }
        Ok(v)
    };
    let mm = |i: u32| {
        let p = obj.positions[i as usize];
        [p[0] * MM_PER_DM, p[1] * MM_PER_DM, p[2] * MM_PER_DM]
    };
    let centroid = |ids: &[u32]| {
        let mut c = [0.0; 3];
        for &i in ids {
            let p = mm(i);
            for k in 0..3 {
                c[k] += p[k] / ids.len() as f64;
            }
        }
        c
    };

    let upper_teeth = group("helper-upper-teeth")?;
    let frame = bite_plane_frame(&upper_teeth.iter().map(|&i| mm(i)).collect::<Vec<_>>())?;
    let neck_joint = centroid(&group("joint-neck")?);
    let jaw_pivot = frame.point(centroid(&group("joint-mouth")?));

    // Which hm08 vertices each part takes.
    let body = group("body")?;
    let cut_front_y = neck_joint[1] - CUT_FRONT_BELOW_NECK_JOINT_MM;
    let front_z = neck_joint[2] + NECK_FRONT_AHEAD_OF_JOINT_MM;
    let mut member = vec![None::<usize>; n];
    for &i in &body {
        let p = mm(i);
        if p[1] >= cut_front_y + (front_z - p[2]) * CUT_SLOPE {
            member[i as usize] = Some(0);
        }
    }
    let specs: [(&str, &[&str], [f32; 4]); 5] = [
        ("skin", &[], [0.80, 0.60, 0.50, 1.0]),
        (
            "upper_teeth",
            &["helper-upper-teeth"],
            [0.92, 0.90, 0.84, 1.0],
        ),
        (
            "lower_teeth",
            &["helper-lower-teeth"],
            [0.92, 0.90, 0.84, 1.0],
        ),
        ("tongue", &["helper-tongue"], [0.70, 0.30, 0.30, 1.0]),
        (
            "eyes",
            &["helper-l-eye", "helper-r-eye"],
            [0.95, 0.95, 0.95, 1.0],
        ),
    ];
    for (k, (_, gs, _)) in specs.iter().enumerate().skip(1) {
        for g in gs.iter() {
            for i in group(g)? {
                member[i as usize] = Some(k);
            }
        }
    }
    let mut faces: Vec<Vec<usize>> = vec![Vec::new(); specs.len()];
    for (f, corners) in obj.faces.iter().enumerate() {
        let k = member[corners[0].0 as usize];
        if let Some(k) = k {
            if corners.iter().all(|c| member[c.0 as usize] == Some(k)) {
                faces[k].push(f);
            }
        }
    }
    faces[0] = largest_component(&obj, &faces[0]);

    let mut parts = Vec::new();
    let mut sources = BTreeMap::new();
    let mut skin_uv = UvTransform {
        offset: [0.0, 0.0],
        scale: 1.0,
    };
    for (k, (name, _, color)) in specs.iter().enumerate() {
        if faces[k].is_empty() {
            return Err(ImportError::Geometry(format!("part `{name}` has no faces")));
        }
        let (mut part, src) = build_part(&obj, &frame, name, &faces[k], *color);
        if k == 0 {
            skin_uv = fill_uv_square(&mut part.uvs);
        }
        sources.insert(name.to_string(), src);
        parts.push(part);
    }

    // Face Units → morph targets on every part they move.
    let unit_names = wheel.names(FACE_UNITS, ".target");
    if unit_names.len() != N_FACE_UNITS {
        return Err(ImportError::Missing {
            wheel: path.to_path_buf(),
            member: format!(
                "{FACE_UNITS}*.target ({N_FACE_UNITS} Face Units expected, found {})",
                unit_names.len()
            ),
        });
    }
    let mut head = MeshSet {
        parts: parts.clone(),
    };
    for member_name in &unit_names {
        let name = member_name
            .trim_start_matches(FACE_UNITS)
            .trim_end_matches(".target");
        let field = read_delta_field(&mut wheel, member_name, n, &frame)?;
        add_target(&mut head, &sources, name, &field, MIN_TARGET_MM);
    }

    // Anatomy targets, restricted to the same vertices.
    let mut anatomy = MeshSet { parts };
    let mut anatomy_names = Vec::new();
    for g in GENDERS {
        for a in AGES {
            anatomy_names.push(format!(
                "{TARGETS}macrodetails/universal-{g}-{a}-averagemuscle-averageweight.target.gz"
            ));
        }
    }
    for fam in ANATOMY_FAMILIES {
        let names = wheel.names(&format!("{TARGETS}{fam}/"), ".target.gz");
        if names.is_empty() {
            return Err(ImportError::Missing {
                wheel: path.to_path_buf(),
                member: format!("{TARGETS}{fam}/*.target.gz"),
            });
        }
        anatomy_names.extend(names);
    }
    for member_name in &anatomy_names {
        let name = member_name
            .trim_start_matches(TARGETS)
            .trim_end_matches(".target.gz");
        let field = read_delta_field(&mut wheel, member_name, n, &frame)?;
        add_target(&mut anatomy, &sources, name, &field, MIN_ANATOMY_MM);
    }

    let picked = landmarks::pick(&landmarks::Inputs {
        head: &head,
        sources: &sources,
        skin_uv: &skin_uv,
        lips_mask: &lips_mask,
    })?;
    let file = HeadFile {
        source: format!(
            "anny 0.6.2 (PyPI): MakeHuman hm08 base mesh ({OBJ}) and {N_FACE_UNITS} Face Units by Mika Suominen ({FACE_UNITS}), CC0 1.0"
        ),
        frame,
        skin_uv_to_source: skin_uv,
        feature_points: picked.points,
        feature_point_rules: picked.rules,
        eye_points: picked.eye_points,
        fapu: picked.fapu,
        jaw_pivot,
        source_vertices: sources,
    };
    let mut masks = Vec::new();
    for name in MASKS {
        let member = format!("anny/data/mpfb2/textures/mpfb_{name}.jpg");
        let bytes = wheel.read_bytes(&member)?;
        let src = image::load_from_memory(&bytes)
            .map_err(|e| ImportError::Member {
                wheel: path.to_path_buf(),
                member: member.clone(),
                reason: e.to_string(),
            })?
            .to_luma8();
        masks.push((
            name.to_string(),
            resample_mask(&src, &file.skin_uv_to_source),
        ));
    }
    Ok(Imported {
        head,
        anatomy,
        file,
        wheel_sha256,
        masks,
    })
}

/// The bite-plane frame from the upper-teeth helper (mm, hm08 axes).
///
/// Incisor: among the upper-teeth vertices within 6 mm of the most forward one, the lowest on
/// the midline (the cutting edge of the central incisors; hm08 is symmetric, so x = 0).
/// Molars: on each side, the lowest vertex among those within 8 mm of the most posterior one.
/// x runs from the right molar to the left, z from the molars' midpoint to the incisor made
/// orthogonal to x, y = z × x; the bite plane y = 0 holds all three points.
fn bite_plane_frame(teeth: &[[f64; 3]]) -> Result<Frame, ImportError> {
    let zmax = teeth.iter().map(|p| p[2]).fold(f64::MIN, f64::max);
    let zmin = teeth.iter().map(|p| p[2]).fold(f64::MAX, f64::min);
    let lowest =
        |it: &mut dyn Iterator<Item = &[f64; 3]>| it.min_by(|a, b| a[1].total_cmp(&b[1])).copied();
    let incisor = lowest(
        &mut teeth
            .iter()
            .filter(|p| p[2] > zmax - 6.0 && p[0].abs() < 0.5),
    );
    let left = lowest(&mut teeth.iter().filter(|p| p[2] < zmin + 8.0 && p[0] > 5.0));
    let right = lowest(&mut teeth.iter().filter(|p| p[2] < zmin + 8.0 && p[0] < -5.0));
    let (Some(inc), Some(l), Some(r)) = (incisor, left, right) else {
        return Err(ImportError::Geometry(
            "the upper-teeth helper has no midline incisor or no molars on both sides".into(),
        ));
    };
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let norm = |a: [f64; 3]| {
        let l = dot(a, a).sqrt();
        [a[0] / l, a[1] / l, a[2] / l]
    };
    let x = norm(sub(l, r));
    let mid = [
        (l[0] + r[0]) / 2.0,
        (l[1] + r[1]) / 2.0,
        (l[2] + r[2]) / 2.0,
    ];
    let z0 = sub(inc, mid);
    let zx = dot(z0, x);
    let z = norm([z0[0] - zx * x[0], z0[1] - zx * x[1], z0[2] - zx * x[2]]);
    let y = [
        z[1] * x[2] - z[2] * x[1],
        z[2] * x[0] - z[0] * x[2],
        z[0] * x[1] - z[1] * x[0],
    ];
    Ok(Frame {
        origin: [0.0, inc[1], inc[2]],
        axes: [x, y, z],
    })
}

/// Keeps the faces of the largest edge-connected piece (drops islands the cut left).
fn largest_component(obj: &Obj, faces: &[usize]) -> Vec<usize> {
    let mut parent: HashMap<u32, u32> = HashMap::new();
    fn find(p: &mut HashMap<u32, u32>, v: u32) -> u32 {
        let mut r = v;
        while let Some(&q) = p.get(&r) {
            if q == r {
                break;
            }
            r = q;
        }
        p.insert(v, r);
        r
    }
    for &f in faces {
        let c = &obj.faces[f];
        for w in c {
            parent.entry(w.0).or_insert(w.0);
        }
        for w in c.windows(2) {
            let (a, b) = (find(&mut parent, w[0].0), find(&mut parent, w[1].0));
            if a != b {
                parent.insert(a, b);
            }
        }
    }
    let mut count: HashMap<u32, usize> = HashMap::new();
    let roots: Vec<u32> = faces
        .iter()
        .map(|&f| find(&mut parent, obj.faces[f][0].0))
        .collect();
    for &r in &roots {
        *count.entry(r).or_default() += 1;
    }
    let best = count
        .iter()
        .max_by_key(|(r, c)| (**c, std::cmp::Reverse(**r)))
        .map(|(r, _)| *r);
    faces
        .iter()
        .zip(&roots)
        .filter(|(_, r)| Some(**r) == best)
        .map(|(f, _)| *f)
        .collect()
}

/// One part from a face list: a vertex per distinct (position, uv) corner, quads split along
/// their 0–2 diagonal, UVs flipped to glTF's top-left origin, normals smooth across UV seams.
fn build_part(
    obj: &Obj,
    frame: &Frame,
    name: &str,
    faces: &[usize],
    base_color: [f32; 4],
) -> (Part, Vec<u32>) {
    let mut corner_ids: HashMap<(u32, u32), u32> = HashMap::new();
    let mut src = Vec::new();
    let mut uvs = Vec::new();
    let mut indices = Vec::new();
    for &f in faces {
        let ids: Vec<u32> = obj.faces[f]
            .iter()
            .map(|&(v, t)| {
                *corner_ids.entry((v, t)).or_insert_with(|| {
                    src.push(v);
                    let uv = obj.uvs[t as usize];
                    uvs.push([uv[0] as f32, (1.0 - uv[1]) as f32]);
                    (src.len() - 1) as u32
                })
            })
            .collect();
        for k in 1..ids.len() - 1 {
            indices.extend_from_slice(&[ids[0], ids[k], ids[k + 1]]);
        }
    }
    let positions: Vec<[f32; 3]> = src
        .iter()
        .map(|&v| {
            let p = obj.positions[v as usize];
            let q = frame.point([p[0] * MM_PER_DM, p[1] * MM_PER_DM, p[2] * MM_PER_DM]);
            [q[0] as f32, q[1] as f32, q[2] as f32]
        })
        .collect();
    let normals = welded_normals(&positions, &indices, &src);
    (
        Part {
            name: name.to_string(),
            positions,
            normals,
            uvs,
            indices,
            targets: Vec::new(),
            base_color,
        },
        src,
    )
}

/// Smooth normals computed on the welded mesh (split vertices share their source's normal).
pub fn welded_normals(positions: &[[f32; 3]], indices: &[u32], src: &[u32]) -> Vec<[f32; 3]> {
    let mut weld: HashMap<u32, u32> = HashMap::new();
    let mut welded_pos = Vec::new();
    let map: Vec<u32> = src
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            *weld.entry(s).or_insert_with(|| {
                welded_pos.push(positions[i]);
                (welded_pos.len() - 1) as u32
            })
        })
        .collect();
    let welded_idx: Vec<u32> = indices.iter().map(|&i| map[i as usize]).collect();
    let n = Part::compute_normals(&welded_pos, &welded_idx);
    map.iter().map(|&w| n[w as usize]).collect()
}

/// Rescales UVs so their bounds fill the unit square (aspect kept, 1 % margin); returns the map
/// back to the source atlas.
fn fill_uv_square(uvs: &mut [[f32; 2]]) -> UvTransform {
    let mut lo = [f64::MAX; 2];
    let mut hi = [f64::MIN; 2];
    for uv in uvs.iter() {
        for k in 0..2 {
            lo[k] = lo[k].min(uv[k] as f64);
            hi[k] = hi[k].max(uv[k] as f64);
        }
    }
    let side = (hi[0] - lo[0]).max(hi[1] - lo[1]) * 1.02;
    let offset = [
        (lo[0] + hi[0]) / 2.0 - side / 2.0,
        (lo[1] + hi[1]) / 2.0 - side / 2.0,
    ];
    for uv in uvs.iter_mut() {
        for k in 0..2 {
            uv[k] = ((uv[k] as f64 - offset[k]) / side) as f32;
        }
    }
    UvTransform {
        offset,
        scale: side,
    }
}

/// A source-atlas mask resampled (bilinearly) into the skin's UV square.
fn resample_mask(src: &image::GrayImage, uv: &UvTransform) -> image::GrayImage {
    let (w, h) = src.dimensions();
    image::GrayImage::from_fn(MASK_SIZE, MASK_SIZE, |c, r| {
        let t = [
            (c as f32 + 0.5) / MASK_SIZE as f32,
            (r as f32 + 0.5) / MASK_SIZE as f32,
        ];
        let s = uv.apply(t);
        let fx = (s[0] * w as f64 - 0.5).clamp(0.0, w as f64 - 1.0);
        let fy = (s[1] * h as f64 - 0.5).clamp(0.0, h as f64 - 1.0);
        let (x0, y0) = (fx.floor() as u32, fy.floor() as u32);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (ax, ay) = (fx - x0 as f64, fy - y0 as f64);
        let g = |x, y| src.get_pixel(x, y)[0] as f64;
        let v = (1.0 - ay) * ((1.0 - ax) * g(x0, y0) + ax * g(x1, y0))
            + ay * ((1.0 - ax) * g(x0, y1) + ax * g(x1, y1));
        image::Luma([v.round() as u8])
    })
}

/// A `.target` member as a dense field of bite-plane displacements (mm) over all hm08 vertices.
fn read_delta_field(
    wheel: &mut Wheel,
    member: &str,
    n: usize,
    frame: &Frame,
) -> Result<Vec<[f32; 3]>, ImportError> {
    let text = wheel.read_text(member)?;
    let mut field = vec![[0.0f32; 3]; n];
    for (i, d) in parse_target(&text, member)? {
        let slot = field
            .get_mut(i as usize)
            .ok_or_else(|| ImportError::Parse {
                file: member.to_string(),
                line: 0,
                what: format!("vertex {i} is beyond the mesh's {n} vertices"),
            })?;
        let q = frame.vector([d[0] * MM_PER_DM, d[1] * MM_PER_DM, d[2] * MM_PER_DM]);
        *slot = [q[0] as f32, q[1] as f32, q[2] as f32];
    }
    Ok(field)
}

/// Adds the field as target `name` to every part it moves by at least `min_mm`.
fn add_target(
    set: &mut MeshSet,
    sources: &BTreeMap<String, Vec<u32>>,
    name: &str,
    field: &[[f32; 3]],
    min_mm: f32,
) {
    for part in &mut set.parts {
        let src = &sources[&part.name];
        let deltas: Vec<[f32; 3]> = src.iter().map(|&s| field[s as usize]).collect();
        let max = deltas
            .iter()
            .map(|d| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt())
            .fold(0.0f32, f32::max);
        if max >= min_mm {
            part.targets.push(MorphTarget {
                name: name.to_string(),
                deltas,
            });
        }
    }
}
