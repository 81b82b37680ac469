//! A small synthetic speaker clone for tests and benches: an ellipsoid "skin" with a mouth slit
//! and six made-up but distinct targets, box teeth, an ellipsoid tongue, two eyes and four
//! generated textures. It exercises everything a real clone does (UV seam and pole duplicates to
//! weld, parts with and without targets, a mouth that opens) without depending on the assets.

use std::collections::BTreeMap;
use std::path::Path;

use image::{Rgba, RgbaImage};

use super::clone::CloneTextures;
use super::glb::write_glb;
use super::mesh::{MeshSet, MorphTarget, Part};
use super::speaker::{PhonemeTarget, Provenance, SpeakerFile};
use crate::params::NAMES;

/// Centre and radii (mm) of the skin ellipsoid; the bite-plane origin lies on its front.
const CENTRE: [f32; 3] = [0.0, 30.0, -80.0];
const RADII: [f32; 3] = [75.0, 110.0, 95.0];

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The jaw's rotation about the x axis through (0, 10, -80): the displacement of `p` for 6°.
fn jaw_rotation(p: [f32; 3]) -> [f32; 3] {
    let (s, c) = 6f32.to_radians().sin_cos();
    let (y, z) = (p[1] - 10.0, p[2] + 80.0);
    // Opening turns the chin down and back: a positive rotation about +x brings +z towards -y.
    let (ny, nz) = (c * y - s * z, s * y + c * z);
    [0.0, ny - y, nz - z]
}

fn scaled(v: [f32; 3], k: f32) -> [f32; 3] {
    [v[0] * k, v[1] * k, v[2] * k]
}

/// The six skin targets at a neutral position, in parameter order.
fn skin_deltas(p: [f32; 3]) -> [[f32; 3]; 6] {
    let [x, y, z] = p;
    let front = smoothstep(-60.0, -10.0, z);
    let lower = smoothstep(4.0, -14.0, y) * front;
    let mouth = (-(x / 30.0).powi(2) - (y / 22.0).powi(2)).exp() * front;
    let neck = (-(x / 25.0).powi(2) - ((y + 70.0) / 25.0).powi(2)).exp() * front;
    [
        scaled(jaw_rotation(p), lower),
        [0.0, 0.0, 4.0 * lower],
        [-0.15 * x * mouth, 0.0, 7.0 * mouth],
        [0.0, 4.0 * (y / 3.0).tanh() * mouth, 0.0],
        [0.0, 4.0 * mouth, 0.0],
        [0.0, 6.0 * neck, 0.0],
    ]
}

/// A latitude–longitude ellipsoid; the longitude seam is at the back (u = 0 and 1), u = 0.5 faces
/// forward. `skip` drops the quads whose centre it accepts.
fn ellipsoid(
    name: &str,
    centre: [f32; 3],
    radii: [f32; 3],
    (nlat, nlon): (usize, usize),
    skip: impl Fn([f32; 3]) -> bool,
) -> Part {
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    let point = |i: usize, j: usize| {
        // The seam column and the poles repeat their positions bit for bit, as real meshes do.
        let j = j % nlon;
        let theta = std::f32::consts::PI * i as f32 / nlat as f32;
        let phi = -std::f32::consts::PI + std::f32::consts::TAU * j as f32 / nlon as f32;
        let (s, c) = match i {
            0 => (0.0, 1.0),
            i if i == nlat => (0.0, -1.0),
            _ => theta.sin_cos(),
        };
        [
            centre[0] + radii[0] * s * phi.sin(),
            centre[1] + radii[1] * c,
            centre[2] + radii[2] * s * phi.cos(),
        ]
    };
    for i in 0..=nlat {
        for j in 0..=nlon {
            positions.push(point(i, j));
            uvs.push([j as f32 / nlon as f32, i as f32 / nlat as f32]);
        }
    }
    let mut indices = Vec::new();
    let at = |i: usize, j: usize| (i * (nlon + 1) + j) as u32;
    for i in 0..nlat {
        for j in 0..nlon {
            let (a, b, c, d) = (
                point(i, j),
                point(i + 1, j),
                point(i + 1, j + 1),
                point(i, j + 1),
            );
            let mid = [
                (a[0] + b[0] + c[0] + d[0]) / 4.0,
                (a[1] + b[1] + c[1] + d[1]) / 4.0,
                (a[2] + b[2] + c[2] + d[2]) / 4.0,
            ];
            if skip(mid) {
                continue;
            }
            // Counter-clockwise seen from outside.
            indices.extend([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            indices.extend([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    let normals = Part::compute_normals(&positions, &indices);
    Part {
        name: name.into(),
        positions,
        normals,
        uvs,
        indices,
        targets: Vec::new(),
        base_color: [0.8, 0.6, 0.5, 1.0],
    }
}

/// An axis-aligned box with flat faces (4 vertices per face).
fn cuboid(name: &str, lo: [f32; 3], hi: [f32; 3], color: [f32; 4]) -> Part {
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut indices = Vec::new();
    for axis in 0..3 {
        for side in [0usize, 1] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let base = positions.len() as u32;
            let mut n = [0.0; 3];
            n[axis] = if side == 1 { 1.0 } else { -1.0 };
            for (du, dv) in [(0, 0), (1, 0), (1, 1), (0, 1)] {
                let mut p = [0.0; 3];
                p[axis] = if side == 1 { hi[axis] } else { lo[axis] };
                p[u] = if du == 1 { hi[u] } else { lo[u] };
                p[v] = if dv == 1 { hi[v] } else { lo[v] };
                positions.push(p);
                normals.push(n);
            }
            if side == 1 {
                indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
            } else {
                indices.extend([base, base + 2, base + 1, base, base + 3, base + 2]);
            }
        }
    }
    Part {
        name: name.into(),
        positions,
        normals,
        uvs: Vec::new(),
        indices,
        targets: Vec::new(),
        base_color: color,
    }
}

fn jaw_targets(part: &Part) -> Vec<MorphTarget> {
    vec![
        MorphTarget {
            name: NAMES[0].into(),
            deltas: part.positions.iter().map(|&p| jaw_rotation(p)).collect(),
        },
        MorphTarget {
            name: NAMES[1].into(),
            deltas: vec![[0.0, 0.0, 4.0]; part.vertex_count()],
        },
    ]
}

/// The mesh of the test clone (mm, bite-plane frame).
pub fn test_clone_mesh() -> MeshSet {
    let mut skin = ellipsoid("skin", CENTRE, RADII, (64, 72), |m| {
        m[2] > 0.0 && m[0].abs() < 22.0 && m[1].abs() < 2.6
    });
    skin.targets = (0..6)
        .map(|k| MorphTarget {
            name: NAMES[k].into(),
            deltas: skin.positions.iter().map(|&p| skin_deltas(p)[k]).collect(),
        })
        .collect();
    let upper = cuboid(
        "upper_teeth",
        [-20.0, 0.0, -9.0],
        [20.0, 9.0, 0.0],
        [0.9, 0.88, 0.8, 1.0],
    );
    let mut lower = cuboid(
        "lower_teeth",
        [-18.0, -9.0, -11.0],
        [18.0, 0.0, -2.0],
        [0.9, 0.88, 0.8, 1.0],
    );
    lower.targets = jaw_targets(&lower);
    let mut tongue = ellipsoid(
        "tongue",
        [0.0, -8.0, -32.0],
        [17.0, 7.0, 24.0],
        (12, 16),
        |_| false,
    );
    tongue.base_color = [0.75, 0.3, 0.3, 1.0];
    tongue.uvs.clear();
    tongue.targets = jaw_targets(&tongue);
    let mut eyes = ellipsoid("eyes", [32.0, 50.0, -2.0], [12.0; 3], (12, 16), |_| false);
    let right = ellipsoid("eyes", [-32.0, 50.0, -2.0], [12.0; 3], (12, 16), |_| false);
    let offset = eyes.positions.len() as u32;
    eyes.positions.extend(&right.positions);
    eyes.normals.extend(&right.normals);
    eyes.indices
        .extend(right.indices.iter().map(|i| i + offset));
    eyes.uvs.clear();
    eyes.base_color = [0.92, 0.92, 0.9, 1.0];
    MeshSet {
        parts: vec![skin, upper, lower, tongue, eyes],
    }
}

/// Four 64×64 textures: a skin tone, and \[u\], \[a\], \[i\] variants that differ around the lips.
pub fn test_clone_textures() -> CloneTextures {
    let size = 64;
    let make = |lip: [f32; 3], fold: f32| {
        RgbaImage::from_fn(size, size, |x, y| {
            let (u, v) = (
                (x as f32 + 0.5) / size as f32,
                (y as f32 + 0.5) / size as f32,
            );
            let lips = (-((u - 0.5) / 0.06).powi(2) - ((v - 0.59) / 0.035).powi(2)).exp();
            let folds =
                (-((u - 0.5).abs() - 0.08).powi(2) / 0.0004 - ((v - 0.55) / 0.04).powi(2)).exp();
            let shade = 1.0 - 0.25 * (v - 0.5).abs() - fold * folds;
            let base = [205.0 * shade, 155.0 * shade, 135.0 * shade];
            let c = |k: usize| (base[k] * (1.0 - lips) + lip[k] * lips).clamp(0.0, 255.0) as u8;
            Rgba([c(0), c(1), c(2), 255])
        })
    };
    CloneTextures {
        neutral: make([190.0, 110.0, 110.0], 0.0),
        u: make([170.0, 70.0, 90.0], 0.05),
        a: make([200.0, 95.0, 95.0], 0.2),
        i: make([215.0, 140.0, 130.0], 0.12),
    }
}

/// The `speaker.ron` of the test clone.
pub fn test_speaker_file() -> SpeakerFile {
    let ranges = NAMES.iter().map(|n| (n.to_string(), (-3.0, 3.0))).collect();
    let mut targets = BTreeMap::new();
    for (ph, params) in [
        ("a", [1.5, 0.0, -0.3, 1.0, 0.0, 0.0]),
        ("i", [0.3, 0.0, -1.2, 0.3, 0.2, 0.5]),
        ("u", [0.2, 0.0, 1.5, -0.3, 0.0, -0.5]),
        ("p", [0.1, 0.0, 0.0, -1.5, 0.0, 0.0]),
    ] {
        targets.insert(
            ph.to_string(),
            PhonemeTarget {
                params,
                derived: false,
            },
        );
    }
    SpeakerFile {
        name: "test".into(),
        ranges,
        texture_blend: [
            [0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
            [0.0, 0.4, 0.0, 0.0, 0.2, 0.0, 0.0],
            [0.0, 0.0, 0.0, -0.3, 0.0, 0.2, 0.0],
        ],
        targets,
        coarticulation: None,
        feature_points: BTreeMap::from([("8.3".to_string(), 0u32)]),
        fapu: None,
        provenance: Provenance::HandRigged {
            recipe: "generated by talkinghead::model::test_clone".into(),
        },
    }
}

/// Writes the test clone (clone.glb, textures/, speaker.ron) into `dir`.
pub fn write_test_clone(dir: &Path) -> std::io::Result<()> {
    let err = |e: String| std::io::Error::other(e);
    std::fs::create_dir_all(dir.join("textures"))?;
    write_glb(&test_clone_mesh(), &dir.join("clone.glb")).map_err(|e| err(e.to_string()))?;
    let tex = test_clone_textures();
    for (stem, img) in CloneTextures::NAMES.iter().zip(tex.all()) {
        img.save(dir.join("textures").join(format!("{stem}.png")))
            .map_err(|e| err(e.to_string()))?;
    }
    let ron = ron::ser::to_string_pretty(&test_speaker_file(), ron::ser::PrettyConfig::default())
        .map_err(|e| err(e.to_string()))?;
    std::fs::write(dir.join("speaker.ron"), ron)
}
