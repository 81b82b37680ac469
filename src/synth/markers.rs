//! The marker layout of a synthetic session, as the paper's: beads on the lower face, cheeks,
//! nose, chin and front of the neck (farthest-point sampling on the skin, the feature points
//! first; those below the chin form the `throat`), points on the lip contours, on the lower
//! teeth, on the skull (forehead, temples, a head band) and three on the upper teeth (the bite
//! plane). Each marker is a barycentric point on one triangle of one part, so it moves with it.

use glam::Vec3;

use crate::model::generic::GenericHead;
use crate::model::mesh::Part;

use super::spec::MarkerCounts;
use crate::rng::Rng;

/// A marker glued to a part's surface: a bead whose centre sits `lift_mm` off the surface point
/// along the outward normal of its triangle.
#[derive(Clone, Debug, PartialEq)]
pub struct Marker {
    pub label: String,
    /// Index into the mesh's parts.
    pub part: usize,
    pub corners: [u32; 3],
    pub weights: [f64; 3],
    /// The bead's radius, mm (0: the marker is the surface point).
    pub lift_mm: f64,
    /// +1 or −1: the sign that turns the corners' winding normal outward.
    pub outward: f64,
}

impl Marker {
    /// Where the marker's centre is on a part whose vertices are at `positions`.
    pub fn position(&self, positions: &[[f32; 3]]) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (c, w) in self.corners.iter().zip(self.weights) {
            let v = positions[*c as usize];
            for k in 0..3 {
                p[k] += w * v[k] as f64;
            }
        }
        if self.lift_mm == 0.0 {
            return p;
        }
        let n = winding_normal(positions, self.corners);
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if len > 0.0 {
            for k in 0..3 {
                p[k] += self.outward * self.lift_mm * n[k] / len;
            }
        }
        p
    }
}

/// (b − a) × (c − a) of a triangle's corners.
fn winding_normal(positions: &[[f32; 3]], c: [u32; 3]) -> [f64; 3] {
    let p = |i: u32| positions[i as usize].map(|x| x as f64);
    let (a, b, d) = (p(c[0]), p(c[1]), p(c[2]));
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

/// Gives every marker its radius and the sign of its outward normal (from the part's smooth
/// vertex normals, which point out of the head).
fn set_radius(markers: &mut [Marker], parts: &[Part], radius: f64) {
    for m in markers {
        let part = &parts[m.part];
        let normals = if part.normals.len() == part.positions.len() {
            part.normals.clone()
        } else {
            Part::compute_normals(&part.positions, &part.indices)
        };
        let smooth: [f64; 3] = [0, 1, 2].map(|k| {
            (0..3)
                .map(|j| m.weights[j] * normals[m.corners[j] as usize][k] as f64)
                .sum()
        });
        let w = winding_normal(&part.positions, m.corners);
        let d: f64 = (0..3).map(|k| w[k] * smooth[k]).sum();
        m.outward = if d < 0.0 { -1.0 } else { 1.0 };
        m.lift_mm = radius;
    }
}

/// A surface point of `part` between `range.0` and `range.1` mm from vertex `v` (straight-line
/// distance), on one of the triangles near it; `None` if the tries find none.
fn near_landmark(
    part: &Part,
    v: u32,
    range: (f64, f64),
    rng: &mut Rng,
) -> Option<([u32; 3], [f64; 3])> {
    let at = part.positions[v as usize].map(|x| x as f64);
    let d = |p: [f64; 3]| {
        ((p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2) + (p[2] - at[2]).powi(2)).sqrt()
    };
    let reach = range.1 + 4.0;
    let near: Vec<[u32; 3]> = part
        .indices
        .chunks_exact(3)
        .filter(|t| {
            t.iter()
                .any(|&i| d(part.positions[i as usize].map(|x| x as f64)) < reach)
        })
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    if near.is_empty() {
        return None;
    }
    for _ in 0..500 {
        let t = near[rng.below(near.len())];
        let (r1, r2) = (rng.uniform(0.0, 1.0).sqrt(), rng.uniform(0.0, 1.0));
        let w = [1.0 - r1, r1 * (1.0 - r2), r1 * r2];
        let mut p = [0.0; 3];
        for (j, &c) in t.iter().enumerate() {
            for k in 0..3 {
                p[k] += w[j] * part.positions[c as usize][k] as f64;
            }
        }
        let dist = d(p);
        if dist >= range.0 && dist <= range.1 {
            return Some((t, w));
        }
    }
    None
}

/// The layout: markers by group, and the FDP pairings.
#[derive(Clone, Debug, Default)]
pub struct Layout {
    pub skull: Vec<Marker>,
    pub teeth: Vec<Marker>,
    pub lips: Vec<Marker>,
    pub beads: Vec<Marker>,
    /// Labels of the beads on the neck.
    pub throat: Vec<String>,
    /// FDP name → marker label.
    pub feature_points: Vec<(String, String)>,
}

impl Layout {
    /// All markers in file order: skull, teeth, lips, beads.
    pub fn all(&self) -> Vec<&Marker> {
        self.skull
            .iter()
            .chain(&self.teeth)
            .chain(&self.lips)
            .chain(&self.beads)
            .collect()
    }
}

/// A triangle holding vertex `v` (the marker sits on the vertex).
fn at_vertex(part: &Part, v: u32) -> Option<([u32; 3], [f64; 3])> {
    part.indices
        .chunks_exact(3)
        .find(|t| t.contains(&v))
        .map(|t| {
            (
                [
                    v,
                    if t[0] == v { t[1] } else { t[0] },
                    if t[2] == v { t[1] } else { t[2] },
                ],
                [1.0, 0.0, 0.0],
            )
        })
}

/// Squared distance, mm².
fn dist2(a: [f32; 3], b: [f32; 3]) -> f32 {
    Vec3::from(a).distance_squared(b.into())
}

/// Farthest-point sampling: `count` more points among `candidates` (positions), away from the
/// `seeds` already placed. Returns candidate indices.
fn farthest(
    candidates: &[[f32; 3]],
    seeds: &[[f32; 3]],
    count: usize,
    rng: &mut Rng,
) -> Vec<usize> {
    let mut d: Vec<f32> = candidates
        .iter()
        .map(|c| {
            seeds
                .iter()
                .map(|s| dist2(*c, *s))
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    let mut out = Vec::new();
    for i in 0..count.min(candidates.len()) {
        let next = if i == 0 && seeds.is_empty() {
            rng.below(candidates.len())
        } else {
            (0..candidates.len())
                .max_by(|&a, &b| d[a].total_cmp(&d[b]))
                .unwrap_or(0)
        };
        out.push(next);
        for (k, c) in candidates.iter().enumerate() {
            d[k] = d[k].min(dist2(*c, candidates[next]));
        }
    }
    out
}

/// Triangles of `part` whose centroid passes `keep`, with their centroids.
fn triangles(part: &Part, keep: impl Fn([f32; 3]) -> bool) -> (Vec<[u32; 3]>, Vec<[f32; 3]>) {
    let mut tris = Vec::new();
    let mut cents = Vec::new();
    for t in part.indices.chunks_exact(3) {
        let p: Vec<[f32; 3]> = t.iter().map(|&i| part.positions[i as usize]).collect();
        let c = [0, 1, 2].map(|k| (p[0][k] + p[1][k] + p[2][k]) / 3.0);
        if keep(c) {
            tris.push([t[0], t[1], t[2]]);
            cents.push(c);
        }
    }
    (tris, cents)
}

/// Random barycentric weights near the centroid (each ≥ 0.15), so beads are not all centroids.
fn jittered(rng: &mut Rng) -> [f64; 3] {
    let a = rng.uniform(0.15, 0.55);
    let b = rng.uniform(0.15, 0.85 - a);
    [a, b, 1.0 - a - b]
}

/// Places the markers on the generic head (the same surface points on every speaker).
/// `lip_mask(uv)` says whether a skin texture coordinate is on the lips.
pub fn place(
    generic: &GenericHead,
    counts: &MarkerCounts,
    seed: u64,
    lip_mask: &dyn Fn([f32; 2]) -> bool,
) -> Layout {
    let mut rng = Rng::new(seed ^ 0x3A7E);
    let parts = &generic.mesh.parts;
    let idx = |name: &str| {
        parts
            .iter()
            .position(|p| p.name == name)
            .expect("the generic head has every part")
    };
    let (si, ui, li) = (idx("skin"), idx("upper_teeth"), idx("lower_teeth"));
    let skin = &parts[si];
    let fdp = &generic.file.feature_points;
    let mut layout = Layout::default();

    // Lips: the lip feature points (8.x) first, then farthest points on the lip mask.
    let mut lip_vertices: Vec<u32> = Vec::new();
    for (name, &v) in fdp.iter().filter(|(k, _)| k.starts_with("8.")) {
        lip_vertices.push(v);
        layout
            .feature_points
            .push((name.clone(), format!("LP{:02}", lip_vertices.len())));
    }
    let lip_candidates: Vec<u32> = (0..skin.vertex_count() as u32)
        .filter(|&v| lip_mask(skin.uvs[v as usize]) && skin.positions[v as usize][2] > -30.0)
        .collect();
    let cand_pos: Vec<[f32; 3]> = lip_candidates
        .iter()
        .map(|&v| skin.positions[v as usize])
        .collect();
    let seeds: Vec<[f32; 3]> = lip_vertices
        .iter()
        .map(|&v| skin.positions[v as usize])
        .collect();
    let more = counts.lips.saturating_sub(lip_vertices.len());
    lip_vertices.extend(
        farthest(&cand_pos, &seeds, more, &mut rng)
            .into_iter()
            .map(|i| lip_candidates[i]),
    );
    for (i, &v) in lip_vertices.iter().enumerate() {
        if let Some((corners, weights)) = at_vertex(skin, v) {
            layout.lips.push(Marker {
                label: format!("LP{:02}", i + 1),
                part: si,
                corners,
                weights,
                lift_mm: 0.0,
                outward: 1.0,
            });
        }
    }

    // Beads: the other lower-face feature points, then farthest points on the lower face and neck.
    let chin_y = generic.feature_point("2.10").map(|p| p[1]).unwrap_or(-60.0);
    let in_face = |p: [f32; 3]| p[1] < 42.0 && p[1] > -115.0 && p[2] > -60.0 && p[0].abs() < 68.0;
    let throat_zone = |p: [f32; 3]| p[1] < chin_y - 12.0 && p[0].abs() < 35.0;
    let mut beads: Vec<([u32; 3], [f64; 3], [f32; 3])> = Vec::new();
    for (name, &v) in fdp.iter().filter(|(k, _)| !k.starts_with("8.")) {
        let p = skin.positions[v as usize];
        if in_face(p) && beads.len() < counts.beads {
            if let Some((c, w)) = at_vertex(skin, v) {
                beads.push((c, w, p));
                layout
                    .feature_points
                    .push((name.clone(), format!("B{:03}", beads.len())));
            }
        }
    }
    let on_lips = |c: [f32; 3]| {
        lip_vertices
            .iter()
            .any(|&v| dist2(skin.positions[v as usize], c) < 9.0)
    };
    let (tris, cents) = triangles(skin, |c| {
        (in_face(c) && (c[1] >= chin_y - 12.0 || throat_zone(c))) && !on_lips(c)
    });
    let seeds: Vec<[f32; 3]> = beads
        .iter()
        .map(|b| b.2)
        .chain(seeds_of(&layout.lips, skin))
        .collect();
    let more = counts.beads.saturating_sub(beads.len());
    for i in farthest(&cents, &seeds, more, &mut rng) {
        beads.push((tris[i], jittered(&mut rng), cents[i]));
    }
    for (i, (corners, weights, p)) in beads.into_iter().enumerate() {
        let label = format!("B{:03}", i + 1);
        if throat_zone(p) {
            layout.throat.push(label.clone());
        }
        layout.beads.push(Marker {
            label,
            part: si,
            corners,
            weights,
            lift_mm: 0.0,
            outward: 1.0,
        });
    }

    // Lower teeth: the front of the crowns.
    let lower = &parts[li];
    let (tris, cents) = triangles(lower, |c| c[2] > -22.0);
    for (i, t) in farthest(&cents, &[], counts.lower_teeth, &mut rng)
        .into_iter()
        .enumerate()
    {
        let w = jittered(&mut rng);
        layout.teeth.push(Marker {
            label: format!("LT{:02}", i + 1),
            part: li,
            corners: tris[t],
            weights: w,
            lift_mm: 0.0,
            outward: 1.0,
        });
    }

    // Skull: forehead, temples and a head band (above the brows, where no gesture reaches),
    // then the three upper-teeth markers of the bite plane.
    let (tris, cents) = triangles(skin, |c| c[1] > 85.0 && c[2] > -150.0);
    for (i, t) in farthest(&cents, &[], counts.skull, &mut rng)
        .into_iter()
        .enumerate()
    {
        let w = jittered(&mut rng);
        layout.skull.push(Marker {
            label: format!("SK{:02}", i + 1),
            part: si,
            corners: tris[t],
            weights: w,
            lift_mm: 0.0,
            outward: 1.0,
        });
    }
    let upper = &parts[ui];
    let pick = |score: &dyn Fn([f32; 3]) -> f32| {
        (0..upper.vertex_count() as u32)
            .max_by(|&a, &b| {
                score(upper.positions[a as usize]).total_cmp(&score(upper.positions[b as usize]))
            })
            .unwrap_or(0)
    };
    let incisor = pick(&|p| -dist2(p, [0.0, 0.0, 0.0]));
    let left = pick(&|p| -p[2] + 0.5 * p[0] - 2.0 * p[1].abs());
    let right = pick(&|p| -p[2] - 0.5 * p[0] - 2.0 * p[1].abs());
    for (label, v) in [("UT1", incisor), ("UT2", left), ("UT3", right)] {
        if let Some((corners, weights)) = at_vertex(upper, v) {
            layout.skull.push(Marker {
                label: label.into(),
                part: ui,
                corners,
                weights,
                lift_mm: 0.0,
                outward: 1.0,
            });
        }
    }
    // Feature-point markers stuck near, not on, their landmarks (their own random sequence, so
    // that the layout of a spec without offsets stays as it was).
    if counts.landmark_offset_mm.1 > 0.0 {
        let mut off = Rng::new(seed ^ 0x00FF_50E7);
        let fdp_labels: Vec<String> = layout
            .feature_points
            .iter()
            .map(|(_, m)| m.clone())
            .collect();
        for m in layout.lips.iter_mut().chain(layout.beads.iter_mut()) {
            if m.weights == [1.0, 0.0, 0.0] && fdp_labels.contains(&m.label) {
                if let Some((corners, weights)) = near_landmark(
                    &parts[m.part],
                    m.corners[0],
                    counts.landmark_offset_mm,
                    &mut off,
                ) {
                    m.corners = corners;
                    m.weights = weights;
                }
            }
        }
    }
    if counts.radius_mm > 0.0 {
        for group in [
            &mut layout.skull,
            &mut layout.teeth,
            &mut layout.lips,
            &mut layout.beads,
        ] {
            set_radius(group, parts, counts.radius_mm);
        }
    }
    layout
}

fn seeds_of<'a>(markers: &'a [Marker], skin: &'a Part) -> impl Iterator<Item = [f32; 3]> + 'a {
    markers
        .iter()
        .map(move |m| skin.positions[m.corners[0] as usize])
}
