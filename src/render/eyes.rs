//! Round eyeballs for drawing.
//!
//! The generic head's eyeballs are coarse spheres (80 vertices each, triangles 5–10 mm across on
//! a 15 mm radius). The face pass draws the iris and the pupil where the eyeball's interpolated
//! normal faces forward, and over triangles that large the interpolated normal turns away from
//! the sphere's: the iris came out as a lopsided polygon with the pupil at its lower edge. For
//! drawing, each eyeball is replaced by a finer sphere of the same centre and radius, denser
//! around the middle of the eye's opening in the skin (the eyelids' rim), and its normals are
//! the sphere's turned so that the opening's middle faces straight ahead: the iris sits in the
//! middle of the lids, as an eye at rest looks, not wherever the modelled eyeball happened to
//! face (a few degrees down on the generic head). Whatever moves an eyeball
//! (a morph target, a Face Unit's gaze) is carried over as the rigid motion that best matches
//! what it does to the original eyeball's vertices: an eyeball turns, it does not bend.
//!
//! The clone's files keep their eyeballs; only the renderers' copy of the mesh changes, the same
//! in the GPU and CPU renderers.

use std::borrow::Cow;

use glam::DVec3;

use crate::linalg::rigid::rigid;
use crate::model::mesh::{MeshSet, MorphTarget, Part};

use super::units::{FaceUnits, EYES};
use crate::model::clone::SKIN;

/// Polar angles (degrees from straight ahead) of the rings of a drawn eyeball: every 3° over
/// the iris (whose edge the face pass puts at 20°, the pupil's at 7.7°), coarser behind it,
/// where the eyelids and the head hide the eyeball.
const RINGS_DEG: [f64; 15] = [
    3.0, 6.0, 9.0, 12.0, 15.0, 18.0, 21.0, 24.0, 30.0, 40.0, 55.0, 70.0, 90.0, 130.0, 180.0,
];

/// Vertices around each ring.
const SEGMENTS: usize = 24;

/// The most that an eyeball's drawn front may turn from straight ahead towards its opening in
/// the skin; an opening farther off is not this eye's.
const MAX_TURN_DEG: f64 = 30.0;

/// An eyeball whose vertices lie farther than this share of its radius from the fitted sphere
/// is not a sphere, and is drawn as it is.
const SPHERE_TOLERANCE: f64 = 0.05;

/// The mesh and Face Units that the renderers draw for `mesh`: the same, with the eyeballs of
/// the part named `eyes` replaced by round ones (when they are spheres).
pub(crate) fn drawn<'a>(
    mesh: &'a MeshSet,
    units: Option<&'a FaceUnits>,
) -> (Cow<'a, MeshSet>, Option<Cow<'a, FaceUnits>>) {
    let unchanged = (Cow::Borrowed(mesh), units.map(Cow::Borrowed));
    let Some(pi) = mesh.parts.iter().position(|p| p.name == EYES) else {
        return unchanged;
    };
    let part = &mesh.parts[pi];
    let balls = components(part);
    let spheres: Option<Vec<(DVec3, f64)>> = balls.iter().map(|b| sphere(part, b)).collect();
    let Some(spheres) = spheres.filter(|s| !s.is_empty()) else {
        return unchanged;
    };
    let mut out = Part {
        name: part.name.clone(),
        base_color: part.base_color,
        ..Part::default()
    };
    let uv = part.uvs.first().copied();
    let skin = mesh.part(SKIN);
    let mut counts = Vec::with_capacity(spheres.len());
    for &(centre, radius) in &spheres {
        let first = out.positions.len() as u32;
        let ahead = skin
            .and_then(|skin| opening(skin, centre, radius))
            .filter(|a| a.z > MAX_TURN_DEG.to_radians().cos())
            .unwrap_or(DVec3::Z);
        let (positions, normals, indices) = tessellated(centre, radius, ahead);
        counts.push(positions.len());
        out.indices.extend(indices.iter().map(|i| i + first));
        out.positions.extend(positions);
        out.normals.extend(normals);
    }
    if let Some(uv) = uv {
        out.uvs = vec![uv; out.positions.len()];
    }
    // Carries one set of deltas on the original eyeballs over to the drawn ones.
    let positions = out.positions.clone();
    let carried = |deltas: &[[f32; 3]]| -> Vec<[f32; 3]> {
        let mut moved = Vec::with_capacity(positions.len());
        let mut v = 0;
        for (ball, &count) in balls.iter().zip(&counts) {
            let still = ball
                .iter()
                .all(|&i| deltas.get(i).is_none_or(|d| d.iter().all(|x| *x == 0.0)));
            let from: Vec<[f64; 3]> = ball
                .iter()
                .map(|&i| part.positions[i].map(f64::from))
                .collect();
            let to: Vec<[f64; 3]> = ball
                .iter()
                .map(|&i| {
                    let d = deltas.get(i).copied().unwrap_or([0.0; 3]);
                    std::array::from_fn(|c| f64::from(part.positions[i][c] + d[c]))
                })
                .collect();
            let motion = if still { None } else { rigid(&from, &to).ok() };
            for p in &positions[v..v + count] {
                let p = p.map(f64::from);
                let d = motion.as_ref().map_or([0.0; 3], |m| {
                    let q = m.apply(p);
                    std::array::from_fn(|c| q[c] - p[c])
                });
                moved.push(d.map(|x| x as f32));
            }
            v += count;
        }
        moved
    };
    out.targets = part
        .targets
        .iter()
        .map(|t| MorphTarget {
            name: t.name.clone(),
            deltas: carried(&t.deltas),
        })
        .collect();
    let mut new_mesh = mesh.clone();
    new_mesh.parts[pi] = out;
    let new_units = units.map(|u| {
        let mut u = u.clone();
        for (name, per_unit) in u.parts.iter_mut() {
            if name == EYES {
                for d in per_unit.iter_mut().flatten() {
                    *d = carried(d);
                }
            }
        }
        Cow::Owned(u)
    });
    (Cow::Owned(new_mesh), new_units)
}

/// Cells across the square about an eyeball in which its opening is found.
const OPENING_GRID: usize = 48;

/// The direction from `centre` to the middle of what a viewer straight in front sees of the
/// eyeball (radius `radius`) between the lids: the mean, over a grid of lines of sight along
/// −z across the eyeball, of those that meet the eyeball before any skin, taken back onto the
/// sphere. `None` when the skin hides it all.
fn opening(skin: &Part, centre: DVec3, radius: f64) -> Option<DVec3> {
    let g = OPENING_GRID;
    let cell = 2.0 * radius / g as f64;
    let x0 = centre.x - radius;
    let y0 = centre.y - radius;
    // The frontmost skin over each cell's middle.
    let mut front = vec![f64::NEG_INFINITY; g * g];
    let at = |i: u32| DVec3::from(skin.positions[i as usize].map(f64::from));
    for t in skin.indices.chunks_exact(3) {
        let [a, b, c] = [at(t[0]), at(t[1]), at(t[2])];
        let cells = |lo: f64, hi: f64, origin: f64| {
            let first = ((lo - origin) / cell - 0.5).ceil().max(0.0) as usize;
            let last = ((hi - origin) / cell - 0.5).floor().min(g as f64 - 1.0);
            (first, last)
        };
        let (i0, i1) = cells(a.x.min(b.x).min(c.x), a.x.max(b.x).max(c.x), x0);
        let (j0, j1) = cells(a.y.min(b.y).min(c.y), a.y.max(b.y).max(c.y), y0);
        if i1 < 0.0 || j1 < 0.0 {
            continue;
        }
        let area = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
        if area.abs() < 1e-12 {
            continue;
        }
        for j in j0..=j1 as usize {
            for i in i0..=i1 as usize {
                let (x, y) = (x0 + (i as f64 + 0.5) * cell, y0 + (j as f64 + 0.5) * cell);
                let wa = ((b.x - x) * (c.y - y) - (c.x - x) * (b.y - y)) / area;
                let wb = ((c.x - x) * (a.y - y) - (a.x - x) * (c.y - y)) / area;
                let wc = 1.0 - wa - wb;
                if wa >= 0.0 && wb >= 0.0 && wc >= 0.0 {
                    let z = wa * a.z + wb * b.z + wc * c.z;
                    let f = &mut front[j * g + i];
                    *f = f.max(z);
                }
            }
        }
    }
    let (mut sum, mut seen) = (glam::DVec2::ZERO, 0usize);
    for j in 0..g {
        for i in 0..g {
            let d = glam::DVec2::new(
                (i as f64 + 0.5) * cell - radius,
                (j as f64 + 0.5) * cell - radius,
            );
            let depth2 = radius * radius - d.length_squared();
            if depth2 > 0.0 && centre.z + depth2.sqrt() > front[j * g + i] {
                sum += d;
                seen += 1;
            }
        }
    }
    if seen < 8 {
        return None;
    }
    let m = sum / seen as f64;
    let depth2 = radius * radius - m.length_squared();
    (depth2 > 0.0).then(|| DVec3::new(m.x, m.y, depth2.sqrt()).normalize())
}

/// The vertices of each connected piece of `part` (by shared corners, and by shared positions:
/// UV seams repeat a vertex), in vertex order.
fn components(part: &Part) -> Vec<Vec<usize>> {
    let seams = super::deform::welded(&part.positions)
        .into_iter()
        .enumerate();
    let edges = part
        .indices
        .chunks_exact(3)
        .flat_map(|t| (0..3).map(move |e| (t[e] as usize, t[(e + 1) % 3] as usize)));
    let label = crate::model::mesh::components(part.vertex_count(), seams.chain(edges));
    let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
    for (v, &r) in label.iter().enumerate() {
        match groups.iter_mut().find(|g| g.0 == r) {
            Some(g) => g.1.push(v),
            None => groups.push((r, vec![v])),
        }
    }
    groups.into_iter().map(|g| g.1).collect()
}

/// The least-squares sphere through `ball`'s vertices (`|p|² = 2c·p + k`, linear in `c` and
/// `k`), if they lie on one.
fn sphere(part: &Part, ball: &[usize]) -> Option<(DVec3, f64)> {
    if ball.len() < 8 {
        return None;
    }
    let pts: Vec<DVec3> = ball
        .iter()
        .map(|&i| DVec3::from(part.positions[i].map(f64::from)))
        .collect();
    // The normal equations of the 4 unknowns, about the vertices' mean for conditioning.
    let mean = pts.iter().sum::<DVec3>() / pts.len() as f64;
    let mut a = [0.0; 16];
    let mut b = [[0.0; 1]; 4];
    for p in &pts {
        let q = *p - mean;
        let row = [2.0 * q.x, 2.0 * q.y, 2.0 * q.z, 1.0];
        for i in 0..4 {
            b[i][0] += row[i] * q.length_squared();
            for j in 0..4 {
                a[4 * i + j] += row[i] * row[j];
            }
        }
    }
    crate::linalg::solve_spd::<1>(4, &a, 1e-12, &mut b);
    let c = DVec3::new(b[0][0], b[1][0], b[2][0]);
    let r2 = b[3][0] + c.length_squared();
    if r2.is_nan() || r2 <= 0.0 {
        return None;
    }
    let r = r2.sqrt();
    let worst = pts
        .iter()
        .map(|p| ((*p - mean - c).length() - r).abs())
        .fold(0.0, f64::max);
    (worst <= SPHERE_TOLERANCE * r).then_some((mean + c, r))
}

/// A sphere about `centre` with its pole towards `ahead` (a unit vector), rings at
/// [`RINGS_DEG`]: its positions, normals and triangles (counter-clockwise seen from outside).
/// The normals are the sphere's turned by the rotation that takes `ahead` to straight ahead
/// (+z), so that the pole faces forward.
fn tessellated(
    centre: DVec3,
    radius: f64,
    ahead: DVec3,
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<u32>) {
    let to_ahead = glam::DQuat::from_rotation_arc(DVec3::Z, ahead);
    let dir = |polar_deg: f64, azimuth: f64| {
        let (s, c) = polar_deg.to_radians().sin_cos();
        DVec3::new(s * azimuth.cos(), s * azimuth.sin(), c)
    };
    let mut dirs = vec![DVec3::Z];
    for &polar in &RINGS_DEG[..RINGS_DEG.len() - 1] {
        for k in 0..SEGMENTS {
            dirs.push(dir(
                polar,
                k as f64 * std::f64::consts::TAU / SEGMENTS as f64,
            ));
        }
    }
    dirs.push(-DVec3::Z);
    let last = dirs.len() as u32 - 1;
    let ring = |r: usize, k: usize| 1 + (r * SEGMENTS + k % SEGMENTS) as u32;
    let mut tris: Vec<[u32; 3]> = Vec::new();
    let rings = RINGS_DEG.len() - 1;
    for k in 0..SEGMENTS {
        tris.push([0, ring(0, k), ring(0, k + 1)]);
        for r in 0..rings - 1 {
            tris.push([ring(r, k), ring(r + 1, k), ring(r + 1, k + 1)]);
            tris.push([ring(r, k), ring(r + 1, k + 1), ring(r, k + 1)]);
        }
        tris.push([ring(rings - 1, k), last, ring(rings - 1, k + 1)]);
    }
    // Counter-clockwise seen from outside: the face's normal points away from the centre.
    for t in tris.iter_mut() {
        let [a, b, c] = t.map(|i| dirs[i as usize]);
        if (b - a).cross(c - a).dot(a + b + c) < 0.0 {
            t.swap(1, 2);
        }
    }
    let positions = dirs
        .iter()
        .map(|d| (centre + to_ahead * *d * radius).as_vec3().to_array())
        .collect();
    let normals = dirs.iter().map(|d| d.as_vec3().to_array()).collect();
    (positions, normals, tris.concat())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_clone::test_clone_mesh;

    #[test]
    fn drawn_eyeballs_are_round_spheres_where_the_originals_were() {
        let mesh = test_clone_mesh();
        let original = mesh.part(EYES).expect("the test clone has eyes");
        let (drawn_mesh, _) = drawn(&mesh, None);
        let eyes = drawn_mesh.part(EYES).unwrap();
        let balls = components(original);
        assert_eq!(balls.len(), 2);
        assert_eq!(components(eyes).len(), 2);
        for ball in &balls {
            let (centre, radius) = sphere(original, ball).expect("a sphere");
            // Every drawn vertex of the nearest drawn ball lies on the original's sphere, and its
            // normals are the sphere's turned by one rotation (which keeps the angle between
            // any two of them) that takes the ball's pole to straight ahead.
            let on: Vec<(DVec3, DVec3)> = eyes
                .positions
                .iter()
                .zip(&eyes.normals)
                .map(|(p, n)| {
                    (
                        DVec3::from(p.map(f64::from)) - centre,
                        DVec3::from(n.map(f64::from)),
                    )
                })
                .filter(|(d, _)| d.length() < 2.0 * radius)
                .collect();
            assert_eq!(on.len(), eyes.vertex_count() / 2);
            let pole = on
                .iter()
                .find(|(_, n)| n.z > 1.0 - 1e-6)
                .expect("a vertex faces straight ahead");
            for (d, n) in &on {
                assert!((d.length() - radius).abs() < 1e-3 * radius, "{d:?}");
                assert!((n.length() - 1.0).abs() < 1e-5, "{n:?}");
                let (along, turned) = (d.normalize().dot(pole.0.normalize()), n.dot(pole.1));
                assert!((along - turned).abs() < 1e-4, "{along} {turned}");
            }
        }
        // Outward triangles only: each faces away from the centre of its ball.
        let balls: Vec<DVec3> = balls
            .iter()
            .map(|b| sphere(original, b).unwrap().0)
            .collect();
        for t in eyes.indices.chunks_exact(3) {
            let [a, b, c] =
                [t[0], t[1], t[2]].map(|i| DVec3::from(eyes.positions[i as usize].map(f64::from)));
            let mid = (a + b + c) / 3.0;
            let centre = balls
                .iter()
                .min_by(|p, q| p.distance(mid).total_cmp(&q.distance(mid)))
                .unwrap();
            assert!((b - a).cross(c - a).dot(mid - *centre) > 0.0);
        }
        // The other parts are as they were.
        for (p, q) in mesh.parts.iter().zip(&drawn_mesh.parts) {
            if p.name != EYES {
                assert_eq!(p, q);
            }
        }
    }

    #[test]
    fn a_turned_eyeball_turns_the_drawn_one_alike() {
        let mut mesh = test_clone_mesh();
        let pi = mesh.parts.iter().position(|p| p.name == EYES).unwrap();
        let balls = components(&mesh.parts[pi]);
        let (centre, _) = sphere(&mesh.parts[pi], &balls[0]).unwrap();
        // Turn the first eyeball by 10° about the vertical through its centre.
        let turn = glam::DQuat::from_rotation_y(10f64.to_radians());
        let mut deltas = vec![[0.0f32; 3]; mesh.parts[pi].vertex_count()];
        for &v in &balls[0] {
            let p = DVec3::from(mesh.parts[pi].positions[v].map(f64::from));
            let q = centre + turn * (p - centre);
            deltas[v] = (q - p).as_vec3().to_array();
        }
        mesh.parts[pi].targets.push(MorphTarget {
            name: "look".into(),
            deltas,
        });
        let (drawn_mesh, _) = drawn(&mesh, None);
        let eyes = drawn_mesh.part(EYES).unwrap();
        let t = eyes.target("look").expect("the target is carried over");
        let mut turned = 0;
        for (p, d) in eyes.positions.iter().zip(&t.deltas) {
            let p = DVec3::from(p.map(f64::from));
            let want = if (p - centre).length() < 20.0 {
                turned += 1;
                centre + turn * (p - centre) - p
            } else {
                DVec3::ZERO
            };
            assert!(
                (DVec3::from(d.map(f64::from)) - want).length() < 1e-3,
                "{d:?} {want:?}"
            );
        }
        assert_eq!(turned, eyes.vertex_count() / 2);
    }

    #[test]
    fn the_drawn_front_faces_the_middle_of_the_lids() {
        // An eyeball of radius 12 behind a sheet of skin at z = 13 with a 10 mm square hole
        // whose middle is 3 mm above the eyeball's centre and 2 mm to its left.
        let (centre, radius) = (DVec3::new(30.0, 50.0, 0.0), 12.0);
        let mut skin = Part {
            name: SKIN.into(),
            ..Part::default()
        };
        for j in -20..20 {
            for i in -20..20 {
                let (x, y) = (i as f32 + 0.5, j as f32 + 0.5);
                if (x - 2.0).abs() < 5.0 && (y - 3.0).abs() < 5.0 {
                    continue;
                }
                let first = skin.positions.len() as u32;
                for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                    skin.positions
                        .push([30.0 + i as f32 + dx, 50.0 + j as f32 + dy, 13.0]);
                }
                skin.indices
                    .extend([first, first + 1, first + 2, first, first + 2, first + 3]);
            }
        }
        let ahead = opening(&skin, centre, radius).expect("the eyeball shows through the hole");
        let on_sphere = ahead * radius;
        assert!((on_sphere.x - 2.0).abs() < 0.3, "{on_sphere:?}");
        assert!((on_sphere.y - 3.0).abs() < 0.3, "{on_sphere:?}");
        // Without the hole the skin hides the eyeball.
        skin.indices.clear();
        skin.positions = vec![
            [0.0, 0.0, 13.0],
            [60.0, 0.0, 13.0],
            [60.0, 100.0, 13.0],
            [0.0, 100.0, 13.0],
        ];
        skin.indices = vec![0, 1, 2, 0, 2, 3];
        assert_eq!(opening(&skin, centre, radius), None);
    }
}
