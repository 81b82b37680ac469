//! The mouth measured on a head's own geometry: the inner-lip contour, the gap between the lips
//! along it, the lower lip against the upper incisors' edge, mouth width, protrusion and jaw
//! opening, and the contacts that speech needs (lips closed for [p b m], lower lip on the upper
//! incisors for [f v], lips that never cross).
//!
//! # Geometry
//! Everything is in millimetres in the bite-plane frame (x to the speaker's left, y up, z
//! forward). A [`MouthRig`] is found once on a neutral mesh from its MPEG-4 feature points:
//! 2.2 and 2.3 (inner lip, upper and lower midpoints), 8.3 and 8.4 (mouth corners) and 8.1, 8.2
//! (outer lip midpoints). The mouth slit is the parabola through the corners and the middle of
//! 2.2–2.3. At a few stations across the mouth width, the *inner-lip pair* is the upper-lip
//! vertex just above the slit and the lower-lip vertex just below it, each picked on its own
//! (they mark which lip a vertex belongs to). The *seam* is denser and is what a viewer sees
//! meet: at each of its stations the upper lip's vertex nearest the slit, and the lower lip's
//! vertex nearest the slit and that upper vertex across the mouth. The signed gap of a seam pair
//! is the upper vertex's height above the lower's along the slit ([`slit_gap`]), so a negative
//! gap is lips crossed (or compressed, when small); the lips' gaps and crossings are measured
//! and kept on the seam. The
//! upper incisors' edge is the polyline through the lowest vertex of each column of the front
//! teeth, across the mouth (the teeth mesh is coarse: one column per tooth).
//!
//! # Contacts as functions of the parameters
//! A clone is `P = M + A·a`, so every vertex, and every gap, is an affine function of the six
//! parameters. [`ContactModel`] holds those functions for the mouth's vertices and solves the
//! contacts in closed form: the smallest change of `a` (in a metric that lets the lips move
//! freely, the jaw a little and nothing else) that closes the midline gap or brings the lower lip
//! onto the incisors' edge while no pair of the seam crosses (a small quadratic programme with the
//! pairs as inequalities), or that lifts every crossed pair back to contact. The trajectory applies
//! these corrections, so what the screen shows is also what a trajectory CSV, a FAP stream or a
//! glTF animation of the same script carries: the clone itself stays linear.
//!
//! *Length.* About 900 lines: finding the rig and solving its contacts use the same stations, pairs
//! and gap functions, so they stay side by side.

use std::collections::BTreeMap;

use glam::DVec3;

use crate::params::{dot, Params, N_PARAMS};

use super::mesh::{MeshSet, Part};

/// The mouth's MPEG-4 feature points (FDP 8.1–8.4: mid upper lip, mid lower lip, left and right
/// lip corners) around which the lower-face region is taken (the speaker comparison, the ARKit
/// solve).
pub const MOUTH_FDPS: [&str; 4] = ["8.1", "8.2", "8.3", "8.4"];

/// Default radius of the lower-face region around them, mm.
pub const LOWER_FACE_RADIUS_MM: f64 = 45.0;

/// Where, across the mouth, inner-lip pairs are taken: fractions of the half-width from the
/// middle towards each corner.
pub const STATIONS: [f64; 9] = [-0.75, -0.55, -0.35, -0.15, 0.0, 0.15, 0.35, 0.55, 0.75];

/// Where, across the mouth, the [seam](MouthRig::seam) is taken: fractions of the half-width
/// from the middle towards each corner, close enough together that the lips cannot bow open
/// between two of them, and out to where the corners begin.
pub const SEAM_STATIONS: [f64; 15] = [
    -0.95, -0.85, -0.75, -0.6, -0.45, -0.3, -0.15, 0.0, 0.15, 0.3, 0.45, 0.6, 0.75, 0.85, 0.95,
];

/// How far below zero a pair's gap may go: lips in contact press into each other.
pub const COMPRESSION_MM: f64 = 0.5;

/// The midline vertical gap aimed at for a bilabial closure: the lips touching (the pairs beside
/// the midline may press up to [`COMPRESSION_MM`] into each other).
pub const CLOSURE_GAP_MM: f64 = 0.0;

/// Why a mesh has no usable mouth.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MouthError {
    #[error("no feature point {0} (needed to find the mouth)")]
    MissingFeaturePoint(&'static str),
    #[error("feature point {fdp} is vertex {index}, but the skin has {count} vertices")]
    BadFeaturePoint {
        fdp: &'static str,
        index: u32,
        count: usize,
    },
    #[error("no `{0}` part (needed for the teeth contacts)")]
    MissingPart(&'static str),
    #[error("no {side} lip vertex near the mouth slit at {fraction:+.2} of the half-width")]
    NoLipVertex { side: &'static str, fraction: f64 },
    #[error("the upper teeth have no front vertices near the midline")]
    NoIncisors,
}

/// The mouth's vertices, found on a neutral mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct MouthRig {
    /// Skin vertices of FDP 2.2 and 2.3.
    pub upper_mid: usize,
    pub lower_mid: usize,
    /// Skin vertices of FDP 8.3 and 8.4 (mouth corners).
    pub corners: [usize; 2],
    /// Skin vertices of FDP 8.1 and 8.2 (outer lip midpoints).
    pub outer: [usize; 2],
    /// Inner-lip pairs (upper, lower skin vertex) at [`STATIONS`].
    pub pairs: Vec<(usize, usize)>,
    /// The seam where the lips meet: at each of [`SEAM_STATIONS`], the upper lip's vertex
    /// nearest the slit and the station, and the lower lip's vertex nearest the slit and that
    /// upper vertex across the mouth (at the midline, FDP 2.2 and 2.3), with the slit's slope
    /// (dy/dx) there. The [`pairs`](Self::pairs), each vertex picked on its own, lie up to 5 mm
    /// apart across the mouth, and not always on the lip's edge; the seam's pairs are what a
    /// viewer in front sees meet, so the lips' gaps and crossings are measured on them (along
    /// the slit, [`slit_gap`]), and the lip seal closes them.
    pub seam: Vec<(usize, usize)>,
    pub seam_slopes: Vec<f64>,
    /// Lower-lip skin vertices near the midline that can meet the upper incisors.
    pub lower_lip: Vec<usize>,
    /// Upper-teeth vertices along the incisors' edge, in order across the mouth.
    pub incisor_edge: Vec<usize>,
    /// The lower-teeth vertex at the top of the lower incisors.
    pub lower_incisor: usize,
    /// Skin triangles of the lips and the face around the mouth: what a tooth would have to
    /// pass through to show outside the mouth.
    pub shield: Vec<[u32; 3]>,
    /// Vertex counts of the skin, upper and lower teeth it was found on.
    pub counts: [usize; 3],
}

/// What the mouth does at one configuration, in mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measures {
    /// Signed distance between FDP 2.2 and 2.3 in the midsagittal plane (y and z; negative:
    /// upper below lower).
    pub inner_gap: f64,
    /// Smallest and largest signed gap of the seam's pairs.
    pub min_pair_gap: f64,
    pub max_pair_gap: f64,
    /// Distance between the mouth corners.
    pub width: f64,
    /// z of the outer lip midpoints (mean of 8.1 and 8.2), ahead of the upper incisors' edge.
    pub protrusion: f64,
    /// Distance from the closest lower-lip vertex to the upper incisors' edge (a polyline).
    pub lip_to_incisor: f64,
    /// Vertical distance from the upper incisors' edge down to the lower incisors' tip.
    pub jaw_opening: f64,
}

fn fdp(fp: &BTreeMap<String, u32>, name: &'static str, count: usize) -> Result<usize, MouthError> {
    let &index = fp.get(name).ok_or(MouthError::MissingFeaturePoint(name))?;
    if index as usize >= count {
        return Err(MouthError::BadFeaturePoint {
            fdp: name,
            index,
            count,
        });
    }
    Ok(index as usize)
}

/// The signed gap of a seam pair: how far the upper vertex `u` lies above the lower `l`,
/// measured along a slit of slope `slope` (dy/dx), so that two vertices a little apart across
/// the mouth on a slanting slit have no gap when both lie on it.
pub fn slit_gap(u: [f64; 3], l: [f64; 3], slope: f64) -> f64 {
    (u[1] - slope * u[0]) - (l[1] - slope * l[0])
}

fn f64s(p: [f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

/// The mouth slit: y and z as parabolas in x through the two corners and the middle point.
struct Slit {
    mid: [f64; 3],
    half_width: f64,
    cy: [f64; 2],
    cz: [f64; 2],
}

impl Slit {
    fn new(left: [f64; 3], right: [f64; 3], mid: [f64; 3]) -> Slit {
        let half_width = 0.5 * (left[0] - right[0]).abs().max(1.0);
        // y(x) = mid_y + b·u + c·u², u = (x − mid_x) / half_width, through both corners.
        let (ul, ur) = (
            (left[0] - mid[0]) / half_width,
            (right[0] - mid[0]) / half_width,
        );
        let fit = |yl: f64, yr: f64, m: f64| {
            // Solve b·ul + c·ul² = yl − m, b·ur + c·ur² = yr − m.
            let det = ul * ur * ur - ur * ul * ul;
            if det.abs() < 1e-9 {
                return [0.0, 0.0];
            }
            let (rl, rr) = (yl - m, yr - m);
            [
                (rl * ur * ur - rr * ul * ul) / det,
                (ul * rr - ur * rl) / det,
            ]
        };
        Slit {
            mid,
            half_width,
            cy: fit(left[1], right[1], mid[1]),
            cz: fit(left[2], right[2], mid[2]),
        }
    }

    /// dy/dx at `u`.
    fn slope(&self, u: f64) -> f64 {
        (self.cy[0] + 2.0 * self.cy[1] * u) / self.half_width
    }

    fn at(&self, u: f64) -> [f64; 3] {
        [
            self.mid[0] + u * self.half_width,
            self.mid[1] + self.cy[0] * u + self.cy[1] * u * u,
            self.mid[2] + self.cz[0] * u + self.cz[1] * u * u,
        ]
    }
}

/// The [seam](MouthRig::seam)'s pairs on `skin`, whose lips are apart around `slit`.
fn seam_pairs(
    skin: &Part,
    slit: &Slit,
    upper_mid: usize,
    lower_mid: usize,
) -> Result<Vec<(usize, usize)>, MouthError> {
    let p = |v: usize| f64s(skin.positions[v]);
    let (mid_x, half) = (slit.mid[0], slit.half_width);
    // Each vertex's place across the mouth (fraction of the half-width) and its offset from the
    // slit in height and depth.
    let place: Vec<(f64, f64, f64)> = (0..skin.vertex_count())
        .map(|v| {
            let q = p(v);
            let s = (q[0] - mid_x) / half;
            let c = slit.at(s);
            (s, q[1] - c[1], q[2] - c[2])
        })
        .collect();
    let pick = |station: f64, above: bool, near_x: f64| -> Option<usize> {
        (0..place.len())
            .filter_map(|v| {
                let (s, dy, dz) = place[v];
                let within =
                    (s - station).abs() < 0.12 && s.abs() < 1.0 && dy.abs() < 8.0 && dz.abs() < 4.0;
                (within && (dy > 0.0) == above)
                    .then(|| (v, dy.abs() + 0.3 * dz.abs() + (p(v)[0] - near_x).abs()))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(v, _)| v)
    };
    SEAM_STATIONS
        .iter()
        .map(|&f| {
            if f == 0.0 {
                return Ok((upper_mid, lower_mid));
            }
            let missing = |side| MouthError::NoLipVertex { side, fraction: f };
            let up = pick(f, true, mid_x + f * half).ok_or(missing("upper"))?;
            let lo = pick(f, false, p(up)[0]).ok_or(missing("lower"))?;
            Ok((up, lo))
        })
        .collect()
}

impl MouthRig {
    /// Finds the mouth on a neutral skin and its teeth, from the skin's feature points.
    pub fn find(
        skin: &Part,
        upper_teeth: &Part,
        lower_teeth: &Part,
        feature_points: &BTreeMap<String, u32>,
    ) -> Result<MouthRig, MouthError> {
        let n = skin.vertex_count();
        let upper_mid = fdp(feature_points, "2.2", n)?;
        let lower_mid = fdp(feature_points, "2.3", n)?;
        let corners = [
            fdp(feature_points, "8.3", n)?,
            fdp(feature_points, "8.4", n)?,
        ];
        let outer = [
            fdp(feature_points, "8.1", n)?,
            fdp(feature_points, "8.2", n)?,
        ];
        let p = |v: usize| f64s(skin.positions[v]);
        let (u, l) = (p(upper_mid), p(lower_mid));
        let mid = [
            0.5 * (u[0] + l[0]),
            0.5 * (u[1] + l[1]),
            0.5 * (u[2] + l[2]),
        ];
        let slit = Slit::new(p(corners[0]), p(corners[1]), mid);
        let mut pairs = Vec::with_capacity(STATIONS.len());
        for &f in &STATIONS {
            if f == 0.0 {
                pairs.push((upper_mid, lower_mid));
                continue;
            }
            let s = slit.at(f);
            let slab = 0.12 * slit.half_width;
            let pick = |above: bool| -> Option<usize> {
                (0..n)
                    .filter(|&v| {
                        let q = p(v);
                        (q[0] - s[0]).abs() < slab
                            && (q[2] - s[2]).abs() < 4.0
                            && (q[1] - s[1]).abs() < 8.0
                            && ((q[1] > s[1]) == above)
                    })
                    .min_by(|&a, &b| {
                        let da = (p(a)[1] - s[1]).abs() + 0.3 * (p(a)[2] - s[2]).abs();
                        let db = (p(b)[1] - s[1]).abs() + 0.3 * (p(b)[2] - s[2]).abs();
                        da.total_cmp(&db)
                    })
            };
            let up = pick(true).ok_or(MouthError::NoLipVertex {
                side: "upper",
                fraction: f,
            })?;
            let lo = pick(false).ok_or(MouthError::NoLipVertex {
                side: "lower",
                fraction: f,
            })?;
            pairs.push((up, lo));
        }
        let seam = seam_pairs(skin, &slit, upper_mid, lower_mid)?;
        let seam_slopes = SEAM_STATIONS.iter().map(|&f| slit.slope(f)).collect();
        // The upper incisors: front upper-teeth vertices within 5 mm of the midline; their edge
        // is the lowest of them in each 1 mm slab of x.
        let teeth: Vec<[f64; 3]> = upper_teeth.positions.iter().map(|&q| f64s(q)).collect();
        let front_z = teeth
            .iter()
            .filter(|q| q[0].abs() < 5.0)
            .map(|q| q[2])
            .fold(f64::NEG_INFINITY, f64::max);
        if !front_z.is_finite() {
            return Err(MouthError::NoIncisors);
        }
        // The edge: the front teeth's lowest vertices (each the lowest of its column), in order
        // across the mouth. A coarse teeth mesh has one column per tooth, so the edge is the
        // polyline through them, not a set of points.
        let front: Vec<usize> = (0..teeth.len())
            .filter(|&v| teeth[v][0].abs() < 10.0 && teeth[v][2] > front_z - 3.0)
            .collect();
        let mut incisor_edge: Vec<usize> = front
            .iter()
            .copied()
            .filter(|&v| {
                front.iter().all(|&w| {
                    (teeth[w][0] - teeth[v][0]).abs() >= 1.0 || teeth[w][1] >= teeth[v][1]
                })
            })
            .collect();
        incisor_edge.sort_by(|&a, &b| teeth[a][0].total_cmp(&teeth[b][0]));
        if incisor_edge.is_empty() {
            return Err(MouthError::NoIncisors);
        }
        let lower: Vec<[f64; 3]> = lower_teeth.positions.iter().map(|&q| f64s(q)).collect();
        let lower_front = lower
            .iter()
            .filter(|q| q[0].abs() < 5.0)
            .map(|q| q[2])
            .fold(f64::NEG_INFINITY, f64::max);
        let lower_incisor = (0..lower.len())
            .filter(|&v| lower[v][0].abs() < 3.0 && lower[v][2] > lower_front - 3.0)
            .max_by(|&a, &b| lower[a][1].total_cmp(&lower[b][1]))
            .ok_or(MouthError::NoIncisors)?;
        // Lower-lip vertices that can reach the incisors: the lower lip near the midline, from
        // the slit down to the outer lip's lower edge, in front of the teeth's back.
        let outer_low = p(outer[1]);
        let lower_lip = (0..n)
            .filter(|&v| {
                let q = p(v);
                (q[0] - mid[0]).abs() < 9.0
                    && q[1] < mid[1] + 1.0
                    && q[1] > outer_low[1] - 6.0
                    && q[2] > front_z - 8.0
                    && q[2] < outer_low[2] + 3.0
            })
            .collect::<Vec<_>>();
        let shield = skin
            .indices
            .chunks_exact(3)
            .filter(|t| {
                t.iter().all(|&v| {
                    let q = p(v as usize);
                    (q[0] - mid[0]).abs() < 1.6 * slit.half_width
                        && q[1] < mid[1] + 20.0
                        && q[1] > mid[1] - 40.0
                })
            })
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        let mut rig = MouthRig {
            upper_mid,
            lower_mid,
            corners,
            outer,
            pairs,
            seam,
            seam_slopes,
            lower_lip,
            incisor_edge,
            lower_incisor,
            shield,
            counts: [
                skin.vertex_count(),
                upper_teeth.vertex_count(),
                lower_teeth.vertex_count(),
            ],
        };
        // The box above also takes in the inside of the upper lip where it curls down behind
        // the lower one: only the lower lip's own vertices (told along the surface) meet the
        // incisors at a labiodental.
        let sides = rig.lip_sides_along(&skin.positions, &skin.indices, &rig.seam);
        rig.lower_lip.retain(|&v| sides[v] != 1);
        Ok(rig)
    }

    /// Finds the mouth on a mesh set's skin and teeth.
    pub fn find_in(
        mesh: &MeshSet,
        feature_points: &BTreeMap<String, u32>,
    ) -> Result<MouthRig, MouthError> {
        let part = |name: &'static str| mesh.part(name).ok_or(MouthError::MissingPart(name));
        MouthRig::find(
            part("skin")?,
            part("upper_teeth")?,
            part("lower_teeth")?,
            feature_points,
        )
    }

    /// The measures of one configuration, from the positions of the skin, upper and lower teeth.
    pub fn measure(&self, skin: &[[f32; 3]], upper: &[[f32; 3]], lower: &[[f32; 3]]) -> Measures {
        let s = |v: usize| f64s(skin[v]);
        let (u, l) = (s(self.upper_mid), s(self.lower_mid));
        // In the midsagittal plane: the two vertices sit on the midline only to within a few
        // tenths of a millimetre, and a lip's surface runs on across it, so their offset
        // across the face is no opening.
        let d = (u[1] - l[1]).hypot(u[2] - l[2]);
        let inner_gap = if u[1] >= l[1] { d } else { -d };
        let gaps: Vec<f64> = self
            .seam
            .iter()
            .zip(&self.seam_slopes)
            .map(|(&(a, b), &k)| slit_gap(s(a), s(b), k))
            .collect();
        let edge: Vec<[f64; 3]> = self.incisor_edge.iter().map(|&v| f64s(upper[v])).collect();
        let lip_to_incisor = self
            .lower_lip
            .iter()
            .map(|&v| closest_on_edge(&edge, s(v)).1)
            .fold(f64::INFINITY, f64::min);
        let edge_y = edge.iter().map(|e| e[1]).fold(f64::INFINITY, f64::min);
        let edge_z = edge.iter().map(|e| e[2]).fold(f64::NEG_INFINITY, f64::max);
        Measures {
            inner_gap,
            min_pair_gap: gaps.iter().copied().fold(f64::INFINITY, f64::min),
            max_pair_gap: gaps.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            width: DVec3::from(s(self.corners[0])).distance(s(self.corners[1]).into()),
            protrusion: 0.5 * (s(self.outer[0])[2] + s(self.outer[1])[2]) - edge_z,
            lip_to_incisor,
            jaw_opening: edge_y - f64s(lower[self.lower_incisor])[1],
        }
    }
}

impl MouthRig {
    /// The tooth (or tongue) points that show outside the mouth: seen from the front (a ray
    /// towards the viewer, +z, crosses none of the skin around the mouth), but not through the
    /// mouth opening (outside the polygon of the corners and the inner-lip pairs, by more than
    /// 1 mm). A tooth that came out through a lip is such a point; roots inside the jaw
    /// and teeth seen between parted lips are not. `skin` is the deformed skin; `points` the
    /// deformed teeth and tongue.
    pub fn intrusions(&self, skin: &[[f32; 3]], points: &[[f32; 3]]) -> Vec<usize> {
        const MARGIN_MM: f32 = 1.5;
        let grid = ShieldGrid::new(skin, &self.shield);
        // The opening: corner, upper pairs, other corner, lower pairs back.
        let mut upper: Vec<[f32; 2]> = self
            .pairs
            .iter()
            .map(|&(a, _)| [skin[a][0], skin[a][1]])
            .collect();
        let mut lower: Vec<[f32; 2]> = self
            .pairs
            .iter()
            .map(|&(_, b)| [skin[b][0], skin[b][1]])
            .collect();
        upper.sort_by(|p, q| p[0].total_cmp(&q[0]));
        lower.sort_by(|p, q| q[0].total_cmp(&p[0]));
        let mut corners = self.corners.map(|c| [skin[c][0], skin[c][1]]);
        corners.sort_by(|p, q| p[0].total_cmp(&q[0]));
        let mut polygon = vec![corners[0]];
        polygon.extend(upper);
        polygon.push(corners[1]);
        polygon.extend(lower);
        // Points around the lips: within the mouth's width and from the nose to the chin's
        // crease (the shield reaches farther, so that a ray from there always meets it).
        let mid = [
            0.5 * (skin[self.upper_mid][0] + skin[self.lower_mid][0]),
            0.5 * (skin[self.upper_mid][1] + skin[self.lower_mid][1]),
        ];
        let half = 0.5 * (skin[self.corners[0]][0] - skin[self.corners[1]][0]).abs();
        let (lo, hi) = (
            [mid[0] - 0.7 * half, mid[1] - 25.0],
            [mid[0] + 0.7 * half, mid[1] + 12.0],
        );
        points
            .iter()
            .enumerate()
            .filter(|(_, t)| {
                if t[0] < lo[0] || t[0] > hi[0] || t[1] < lo[1] || t[1] > hi[1] {
                    return false;
                }
                grid.first_hit(**t).is_none() && !inside_or_near(&polygon, [t[0], t[1]], MARGIN_MM)
            })
            .map(|(i, _)| i)
            .collect()
    }
}

/// Whether `p` is inside the polygon, or within `margin` of its boundary.
fn inside_or_near(poly: &[[f32; 2]], p: [f32; 2], margin: f32) -> bool {
    let n = poly.len();
    let mut inside = false;
    let mut near = f32::INFINITY;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        let t = if len2 > 0.0 {
            (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (qx, qy) = (a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
        near = near.min((qx * qx + qy * qy).sqrt());
    }
    inside || near <= margin
}

/// The shield's triangles binned by (x, y) for rays along +z.
struct ShieldGrid<'a> {
    skin: &'a [[f32; 3]],
    tris: &'a [[u32; 3]],
    extent: ([f32; 2], [f32; 2]),
    cell: f32,
    nx: usize,
    ny: usize,
    /// The triangles of bin `b` are `tri_of[start[b]..start[b + 1]]` (one allocation for all
    /// bins: the grid is built for every configuration the guard checks).
    start: Vec<u32>,
    tri_of: Vec<u32>,
}

impl<'a> ShieldGrid<'a> {
    fn new(skin: &'a [[f32; 3]], tris: &'a [[u32; 3]]) -> ShieldGrid<'a> {
        let cell = 2.0f32;
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for t in tris {
            for &v in t {
                let q = skin[v as usize];
                for k in 0..2 {
                    lo[k] = lo[k].min(q[k]);
                    hi[k] = hi[k].max(q[k]);
                }
            }
        }
        if tris.is_empty() {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        let nx = ((hi[0] - lo[0]) / cell) as usize + 1;
        let ny = ((hi[1] - lo[1]) / cell) as usize + 1;
        // The bins each triangle's (x, y) box covers, counted, then filled in triangle order.
        let cells = |t: &[u32; 3]| {
            let (mut a, mut b) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
            for &v in t {
                let q = skin[v as usize];
                for k in 0..2 {
                    a[k] = a[k].min(q[k]);
                    b[k] = b[k].max(q[k]);
                }
            }
            let (i0, i1) = (
                ((a[0] - lo[0]) / cell) as usize,
                (((b[0] - lo[0]) / cell) as usize).min(nx - 1),
            );
            let (j0, j1) = (
                ((a[1] - lo[1]) / cell) as usize,
                (((b[1] - lo[1]) / cell) as usize).min(ny - 1),
            );
            (j0..=j1).flat_map(move |j| (i0..=i1).map(move |ii| j * nx + ii))
        };
        let mut start = vec![0u32; nx * ny + 1];
        for t in tris {
            for b in cells(t) {
                start[b + 1] += 1;
            }
        }
        for b in 0..nx * ny {
            start[b + 1] += start[b];
        }
        let mut fill = start.clone();
        let mut tri_of = vec![0u32; start[nx * ny] as usize];
        for (i, t) in tris.iter().enumerate() {
            for b in cells(t) {
                tri_of[fill[b] as usize] = i as u32;
                fill[b] += 1;
            }
        }
        ShieldGrid {
            skin,
            tris,
            extent: (lo, hi),
            cell,
            nx,
            ny,
            start,
            tri_of,
        }
    }

    /// The nearest triangle a ray from `o` along +z crosses: whether it faces forward.
    fn first_hit(&self, o: [f32; 3]) -> Option<bool> {
        let (lo, _) = self.extent;
        let i = ((o[0] - lo[0]) / self.cell) as usize;
        let j = ((o[1] - lo[1]) / self.cell) as usize;
        if i >= self.nx || j >= self.ny {
            return None;
        }
        let mut best: Option<(f32, bool)> = None;
        let b = j * self.nx + i;
        for &ti in &self.tri_of[self.start[b] as usize..self.start[b + 1] as usize] {
            let t = self.tris[ti as usize];
            let [a, b, c] = t.map(|v| self.skin[v as usize]);
            // The triangle's (x, y) projection contains o's, by barycentric coordinates.
            let d = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1]);
            if d.abs() < 1e-12 {
                continue;
            }
            let l1 = ((b[1] - c[1]) * (o[0] - c[0]) + (c[0] - b[0]) * (o[1] - c[1])) / d;
            let l2 = ((c[1] - a[1]) * (o[0] - c[0]) + (a[0] - c[0]) * (o[1] - c[1])) / d;
            let l3 = 1.0 - l1 - l2;
            if l1 < 0.0 || l2 < 0.0 || l3 < 0.0 {
                continue;
            }
            let z = l1 * a[2] + l2 * b[2] + l3 * c[2];
            if z <= o[2] {
                continue;
            }
            // Facing: the z component of the triangle's normal (counter-clockwise winding).
            let nz = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            if best.is_none_or(|(bz, _)| z < bz) {
                best = Some((z, nz > 0.0));
            }
        }
        best.map(|(_, f)| f)
    }
}

impl MouthRig {
    /// For each skin vertex of the mesh the rig was found on: +1 on the upper lip, −1 on the
    /// lower lip, 0 elsewhere. A lip vertex is within 10 mm of its lip's inner edge (the pairs)
    /// and nearer to it than to the other lip's edge; use it on a head whose lips are apart.
    pub fn lip_sides(&self, skin: &[[f32; 3]]) -> Vec<i8> {
        let d2 = |a: [f32; 3], b: [f32; 3]| -> f32 { (0..3).map(|k| (a[k] - b[k]).powi(2)).sum() };
        let upper: Vec<[f32; 3]> = self.pairs.iter().map(|&(a, _)| skin[a]).collect();
        let lower: Vec<[f32; 3]> = self.pairs.iter().map(|&(_, b)| skin[b]).collect();
        skin.iter()
            .map(|&q| {
                let du = upper
                    .iter()
                    .map(|&e| d2(q, e))
                    .fold(f32::INFINITY, f32::min);
                let dl = lower
                    .iter()
                    .map(|&e| d2(q, e))
                    .fold(f32::INFINITY, f32::min);
                if du.min(dl) > 100.0 {
                    0
                } else if du < dl {
                    1
                } else {
                    -1
                }
            })
            .collect()
    }

    /// Which lip each skin vertex lies on: +1 the upper, −1 the lower, 0 neither (more than
    /// 10 mm from both lips' inner edges, as [`MouthRig::lip_sides`] tells). The lip is the one
    /// whose inner edge (the upper and the lower vertices of `pairs`) is nearer along the
    /// surface: the inside of a lip curls in towards the other lip and, on a head whose lips
    /// nearly meet, lies nearer in space to the other lip's edge than to its own (and may lie on
    /// the other lip's side of the slit); along the surface the other lip is reached only round
    /// the mouth corners. `positions` and `indices` are a skin of the rig's topology, lips apart.
    pub fn lip_sides_along(
        &self,
        positions: &[[f32; 3]],
        indices: &[u32],
        pairs: &[(usize, usize)],
    ) -> Vec<i8> {
        use std::cmp::Reverse;
        use std::collections::BinaryHeap;
        let near = self.lip_sides(positions);
        let positions: Vec<[f64; 3]> = positions.iter().map(|p| p.map(f64::from)).collect();
        let (unique, n) = super::mesh::weld(&positions);
        let mut neighbours: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for t in indices.chunks_exact(3) {
            for e in 0..3 {
                let (a, b) = (t[e] as usize, t[(e + 1) % 3] as usize);
                let (ua, ub) = (unique[a], unique[b]);
                if ua != ub {
                    let d = DVec3::from(positions[a]).distance(positions[b].into());
                    neighbours[ua].push((ub, d));
                    neighbours[ub].push((ua, d));
                }
            }
        }
        // Distances along the edges from the nearest source (Dijkstra; non-negative f64s order
        // as their bits do).
        let along = |sources: &mut dyn Iterator<Item = usize>| -> Vec<f64> {
            let mut dist = vec![f64::INFINITY; n];
            let mut heap = BinaryHeap::new();
            for s in sources {
                dist[unique[s]] = 0.0;
                heap.push(Reverse((0u64, unique[s])));
            }
            while let Some(Reverse((bits, v))) = heap.pop() {
                let d = f64::from_bits(bits);
                if d > dist[v] {
                    continue;
                }
                for &(u, w) in &neighbours[v] {
                    if d + w < dist[u] {
                        dist[u] = d + w;
                        heap.push(Reverse(((d + w).to_bits(), u)));
                    }
                }
            }
            dist
        };
        let upper = along(&mut pairs.iter().map(|&(a, _)| a));
        let lower = along(&mut pairs.iter().map(|&(_, b)| b));
        near.iter()
            .enumerate()
            .map(|(v, &side)| match side {
                0 => 0,
                _ if upper[unique[v]] < lower[unique[v]] => 1,
                _ => -1,
            })
            .collect()
    }
}

/// The part of a polyline ordered along x that lies within `half` of `mid` in x, cut where it
/// crosses the band's sides; the whole polyline if none of it does.
fn clip_to_band(edge: &[[f64; 3]], mid: f64, half: f64) -> Vec<[f64; 3]> {
    let (lo, hi) = (mid - half, mid + half);
    let cut = |a: [f64; 3], b: [f64; 3], x: f64| -> [f64; 3] {
        let t = ((x - a[0]) / (b[0] - a[0])).clamp(0.0, 1.0);
        std::array::from_fn(|k| a[k] + t * (b[k] - a[k]))
    };
    let mut out: Vec<[f64; 3]> = Vec::new();
    for w in edge.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b[0] < lo || a[0] > hi || b[0] <= a[0] {
            continue;
        }
        let start = if a[0] < lo { cut(a, b, lo) } else { a };
        let end = if b[0] > hi { cut(a, b, hi) } else { b };
        if out.last() != Some(&start) {
            out.push(start);
        }
        out.push(end);
    }
    if out.is_empty() {
        edge.to_vec()
    } else {
        out
    }
}

/// The closest point to `p` of the incisors' edge, the polyline through `edge` (its points in
/// order across the mouth), and its distance: a curve, so that how densely the teeth are
/// sampled along it does not count as distance.
pub(crate) fn closest_on_edge(edge: &[[f64; 3]], p: [f64; 3]) -> ([f64; 3], f64) {
    let p = DVec3::from(p);
    let mut best = (edge[0], p.distance(edge[0].into()));
    for w in edge.windows(2) {
        let (a, b) = (DVec3::from(w[0]), DVec3::from(w[1]));
        let ab = b - a;
        let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
        let q = a + t * ab;
        let d = p.distance(q);
        if d < best.1 {
            best = (q.to_array(), d);
        }
    }
    best
}

/// The closest point of triangle `abc` to `p`, and its barycentric coordinates (Ericson,
/// Real-Time Collision Detection, 5.1.5).
pub fn closest_on_triangle(
    p: [f64; 3],
    a: [f64; 3],
    b: [f64; 3],
    c: [f64; 3],
) -> ([f64; 3], [f64; 3]) {
    let (p, a, b, c) = (
        DVec3::from(p),
        DVec3::from(a),
        DVec3::from(b),
        DVec3::from(c),
    );
    let at = |w: [f64; 3]| ((a * w[0] + b * w[1] + c * w[2]).to_array(), w);
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return at([1.0, 0.0, 0.0]);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return at([0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return at([1.0 - v, v, 0.0]);
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return at([0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return at([1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return at([0.0, 1.0 - w, w]);
    }
    let den = 1.0 / (va + vb + vc);
    let (v, w) = (vb * den, vc * den);
    at([1.0 - v - w, v, w])
}

/// The mouth of the generic head (`assets/generic`), found once; `None` when it cannot be read.
pub fn generic_rig() -> Option<&'static MouthRig> {
    generic_rig_and_skin().map(|(rig, _)| rig)
}

/// [`generic_rig`] and the generic head's skin positions (its lips apart), found once.
pub fn generic_rig_and_skin() -> Option<(&'static MouthRig, &'static [[f32; 3]])> {
    type Found = Option<(MouthRig, Vec<[f32; 3]>)>;
    static RIG: std::sync::OnceLock<Found> = std::sync::OnceLock::new();
    RIG.get_or_init(|| {
        let dir = super::clone::assets_dir().join("generic");
        let generic = super::generic::GenericHead::load(&dir).ok()?;
        let rig = MouthRig::find_in(&generic.mesh, &generic.file.feature_points).ok()?;
        let skin = generic.mesh.part("skin")?.positions.clone();
        Some((rig, skin))
    })
    .as_ref()
    .map(|(rig, skin)| (rig, skin.as_slice()))
}

impl MouthRig {
    /// Whether `mesh` has the topology the rig was found on (same vertex counts of skin,
    /// upper and lower teeth: a clone of the same head).
    pub fn fits(&self, mesh: &MeshSet) -> bool {
        let count = |name: &str| mesh.part(name).map_or(0, Part::vertex_count);
        self.counts == [count("skin"), count("upper_teeth"), count("lower_teeth")]
    }
}

/// A point as an affine function of the parameters: `base + Σ a_k·d_k`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine3 {
    pub base: [f64; 3],
    pub d: [[f64; 3]; N_PARAMS],
}

impl Affine3 {
    /// Vertex `v` of `part` as a function of the six parameters (its targets' deltas).
    pub(crate) fn of(part: &Part, v: usize) -> Affine3 {
        let mut d = [[0.0; 3]; N_PARAMS];
        for (k, name) in crate::params::NAMES.iter().enumerate() {
            if let Some(t) = part.target(name) {
                d[k] = f64s(t.deltas[v]);
            }
        }
        Affine3 {
            base: f64s(part.positions[v]),
            d,
        }
    }

    pub fn at(&self, a: &Params) -> [f64; 3] {
        let mut p = self.base;
        for (ak, dk) in a.iter().zip(&self.d) {
            for (pc, dc) in p.iter_mut().zip(dk) {
                *pc += ak * dc;
            }
        }
        p
    }

    /// The gradient of coordinate `c` with respect to the parameters.
    fn grad(&self, c: usize) -> Params {
        std::array::from_fn(|k| self.d[k][c])
    }
}

/// How freely each parameter may move to make a contact: the lips freely, the jaw a little,
/// the larynx not at all.
const FREEDOM: Params = [0.25, 0.15, 0.3, 1.0, 0.6, 0.0];

/// Half-width (mm) of the band about the mouth's middle where a labiodental's lower lip meets
/// the upper incisors: the central incisors' edge. Outside it the edge curves back along the
/// arch, and a lower lip drawn onto it there would be pulled up on one side only.
const CENTRAL_INCISORS_MM: f64 = 4.0;

/// Damping (mm² per unit²) of the two-equation contact solves: a direction the lips can hardly
/// move in is given up rather than bought with a large change of the parameters.
const DAMPING: f64 = 1e-4;

/// A speaker's contacts as functions of its six parameters (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct ContactModel {
    pub rig: MouthRig,
    upper_mid: Affine3,
    lower_mid: Affine3,
    /// The seam's pairs with the slit's slope at each.
    pairs: Vec<(Affine3, Affine3, f64)>,
    /// The lower lip's vertices within [`CENTRAL_INCISORS_MM`] of the middle, and the upper
    /// incisors' edge clipped to that band: the two that a labiodental brings together.
    lower_lip: Vec<Affine3>,
    edge: Vec<[f64; 3]>,
    /// The skin, and what must stay inside it (teeth, tongue), with their six targets.
    skin: Part,
    inside: Vec<Part>,
    /// The signed midline gap of the neutral.
    pub neutral_gap: f64,
    /// The lip seal the renderer adds (a clone of the generic head; see [`super::seal`]).
    pub seal: Option<super::seal::LipSeal>,
}

impl ContactModel {
    /// The contact model of a clone's mesh (skin, upper and lower teeth with the six targets).
    pub fn new(
        mesh: &MeshSet,
        feature_points: &BTreeMap<String, u32>,
    ) -> Result<ContactModel, MouthError> {
        // A clone of the generic head shares its topology: its lips' vertices are the generic
        // head's, found where the lips are well apart (a speaker's own neutral may rest with
        // them closed or pressed, where above and below the slit no longer tell them apart).
        let rig = match generic_rig() {
            Some(g) if g.fits(mesh) => g.clone(),
            _ => MouthRig::find_in(mesh, feature_points)?,
        };
        let skin = mesh.part("skin").ok_or(MouthError::MissingPart("skin"))?;
        let upper = mesh
            .part("upper_teeth")
            .ok_or(MouthError::MissingPart("upper_teeth"))?;
        let a = |v: usize| Affine3::of(skin, v);
        let pairs = rig
            .seam
            .iter()
            .zip(&rig.seam_slopes)
            .map(|(&(u, l), &k)| (a(u), a(l), k))
            .collect();
        let (um, lm) = (a(rig.upper_mid), a(rig.lower_mid));
        let mid_x = 0.5 * (um.base[0] + lm.base[0]);
        let all_lower: Vec<Affine3> = rig.lower_lip.iter().map(|&v| a(v)).collect();
        let central: Vec<Affine3> = all_lower
            .iter()
            .filter(|v| (v.base[0] - mid_x).abs() <= CENTRAL_INCISORS_MM)
            .cloned()
            .collect();
        let lower_lip = if central.is_empty() {
            all_lower
        } else {
            central
        };
        let full_edge: Vec<[f64; 3]> = rig
            .incisor_edge
            .iter()
            .map(|&v| f64s(upper.positions[v]))
            .collect();
        let edge = clip_to_band(&full_edge, mid_x, CENTRAL_INCISORS_MM);
        let inside = ["upper_teeth", "lower_teeth", "tongue"]
            .iter()
            .filter_map(|n| mesh.part(n).cloned())
            .collect();
        let neutral_gap = um.base[1] - lm.base[1];
        Ok(ContactModel {
            upper_mid: um,
            lower_mid: lm,
            pairs,
            lower_lip,
            edge,
            skin: skin.clone(),
            inside,
            neutral_gap,
            seal: super::seal::of_mesh(mesh),
            rig,
        })
    }

    /// The signed vertical gap at the midline (FDP 2.2 above 2.3).
    pub fn midline_gap(&self, a: &Params) -> f64 {
        self.upper_mid.at(a)[1] - self.lower_mid.at(a)[1]
    }

    /// The signed gaps of the seam's pairs, along the slit ([`slit_gap`]).
    pub fn pair_gaps(&self, a: &Params) -> Vec<f64> {
        self.pairs
            .iter()
            .map(|(u, l, k)| slit_gap(u.at(a), l.at(a), *k))
            .collect()
    }

    /// The gradient of a pair's [`slit_gap`].
    fn pair_grad(u: &Affine3, l: &Affine3, slope: f64) -> Params {
        let (gy, gx) = (Self::diff_grad(u, l, 1), Self::diff_grad(u, l, 0));
        std::array::from_fn(|k| gy[k] - slope * gx[k])
    }

    /// The smallest change `δ` (metric [`FREEDOM`]) with `g·(a + δ) = g·a + r`.
    fn step(g: &Params, r: f64) -> Params {
        let wg: Params = std::array::from_fn(|k| FREEDOM[k] * g[k]);
        let den = dot(g, &wg);
        if den < 1e-9 {
            return [0.0; N_PARAMS];
        }
        std::array::from_fn(|k| wg[k] * r / den)
    }

    /// `a` moved a fraction `k` of the way to a bilabial closure: FDP 2.2 onto 2.3 (vertical
    /// gap [`CLOSURE_GAP_MM`], no offset in depth), the rest of the lips following, crossing or
    /// not (the rest of a pause; [`ContactModel::close_lips_uncrossed`] keeps them apart).
    pub fn close_lips(&self, a: &Params, k: f64) -> Params {
        if k <= 0.0 {
            return *a;
        }
        let eqs = self.closure_eqs(a);
        let d = Self::min_norm_step(&[&eqs[0], &eqs[1]]).map_or([0.0; N_PARAMS], |(d, _)| d);
        std::array::from_fn(|i| a[i] + k * d[i])
    }

    /// The closure's two equations at `a`: FDP 2.2 onto 2.3 in height and in depth.
    fn closure_eqs(&self, a: &Params) -> [(Params, f64); 2] {
        let (u, l) = (self.upper_mid.at(a), self.lower_mid.at(a));
        [
            (
                Self::diff_grad(&self.upper_mid, &self.lower_mid, 1),
                CLOSURE_GAP_MM - (u[1] - l[1]),
            ),
            (
                Self::diff_grad(&self.upper_mid, &self.lower_mid, 2),
                -(u[2] - l[2]),
            ),
        ]
    }

    /// The gradient of `u[c] − l[c]`.
    fn diff_grad(u: &Affine3, l: &Affine3, c: usize) -> Params {
        let (gu, gl) = (u.grad(c), l.grad(c));
        std::array::from_fn(|k| gu[k] - gl[k])
    }

    /// The smallest change `δ` (metric [`FREEDOM`], lightly damped) with `g·δ = r` for every
    /// row `(g, r)`, and the rows' multipliers; `None` when the rows are dependent.
    fn min_norm_step(rows: &[&(Params, f64)]) -> Option<(Params, Vec<f64>)> {
        let w = |q: &Params| -> Params { std::array::from_fn(|j| FREEDOM[j] * q[j]) };
        let n = rows.len();
        let mut m = vec![0.0; n * n];
        for (i, ri) in rows.iter().enumerate() {
            let wi = w(&ri.0);
            for (j, rj) in rows.iter().enumerate() {
                m[i * n + j] = dot(&wi, &rj.0) + if i == j { DAMPING } else { 0.0 };
            }
        }
        let r: Vec<f64> = rows.iter().map(|q| q.1).collect();
        let mu = crate::linalg::solve(n, &m, &r)?;
        let mut delta = [0.0; N_PARAMS];
        for (q, mu) in rows.iter().zip(&mu) {
            let wq = w(&q.0);
            (0..N_PARAMS).for_each(|j| delta[j] += mu * wq[j]);
        }
        Some((delta, mu))
    }

    /// The smallest change `δ` (metric [`FREEDOM`], lightly damped) that meets the equations
    /// `g·δ = r` of `eqs` and keeps every seam pair of `a` from crossing (gap ≥
    /// −[`COMPRESSION_MM`]): a small quadratic programme, solved by active sets. The model is
    /// linear, so this is exact: no alternation between the contact and the pairs that it
    /// would push through each other.
    fn step_uncrossed(&self, a: &Params, eqs: &[(Params, f64)]) -> Params {
        let limit = -COMPRESSION_MM + 0.05;
        let ineqs: Vec<(Params, f64)> = self
            .pairs
            .iter()
            .map(|(u, l, k)| {
                (
                    Self::pair_grad(u, l, *k),
                    limit - slit_gap(u.at(a), l.at(a), *k),
                )
            })
            .collect();
        let mut active: Vec<usize> = Vec::new();
        let mut delta = [0.0; N_PARAMS];
        for _ in 0..4 * (ineqs.len() + 1) {
            let rows: Vec<&(Params, f64)> = eqs
                .iter()
                .chain(active.iter().map(|&i| &ineqs[i]))
                .collect();
            let Some((step, mu)) = Self::min_norm_step(&rows) else {
                // Dependent constraints: the last one added says nothing new.
                active.pop();
                break;
            };
            delta = step;
            // A pair held at the limit that pulls the wrong way is let go; otherwise the most
            // crossed pair joins the active ones.
            let release = (0..active.len())
                .map(|k| (k, mu[eqs.len() + k]))
                .filter(|&(_, m)| m < 0.0)
                .min_by(|x, y| x.1.total_cmp(&y.1));
            if let Some((k, _)) = release {
                active.remove(k);
                continue;
            }
            let worst = (0..ineqs.len())
                .filter(|i| !active.contains(i))
                .map(|i| (i, dot(&ineqs[i].0, &delta) - ineqs[i].1))
                .filter(|&(_, s)| s < -1e-6)
                .min_by(|x, y| x.1.total_cmp(&y.1));
            match worst {
                Some((i, _)) if active.len() + eqs.len() < N_PARAMS => active.push(i),
                _ => break,
            }
        }
        delta
    }

    /// `a` moved a fraction `k` of the way to a closure that keeps every seam pair from
    /// crossing: FDP 2.2 onto 2.3 (vertical gap [`CLOSURE_GAP_MM`], no offset in depth), the
    /// rest of the lips following, pressed together at most by [`COMPRESSION_MM`].
    pub fn close_lips_uncrossed(&self, a: &Params, k: f64) -> Params {
        if k <= 0.0 {
            return *a;
        }
        let d = self.step_uncrossed(a, &self.closure_eqs(a));
        self.uncross(&std::array::from_fn(|i| a[i] + k * d[i]))
    }

    /// `a` moved a fraction `k` of the way to a labiodental contact that keeps the lips from
    /// crossing: the lower lip onto the central incisors' edge. Any of the lip's vertices near
    /// the middle may be the one that meets it; the one whose landing on its nearest point of
    /// the edge (in the sagittal plane) asks the smallest change of the parameters (each
    /// weighted by how freely it may move to make a contact) is chosen, so that a lip already
    /// close in one place is not dragged onto the edge by another. A few rounds, since the
    /// uncrossing limits can cut a step short.
    pub fn labiodental_uncrossed(&self, a: &Params, k: f64) -> Params {
        if k <= 0.0 {
            return *a;
        }
        let cost = |d: &Params| -> f64 {
            (0..N_PARAMS)
                .filter(|&j| FREEDOM[j] > 0.0)
                .map(|j| d[j] * d[j] / FREEDOM[j])
                .sum()
        };
        let mut x = *a;
        for _ in 0..4 {
            match self.lip_to_central_edge(&x) {
                Some(d) if d >= 0.2 => {}
                _ => break,
            }
            let best = self
                .lower_lip
                .iter()
                .map(|v| {
                    let p = v.at(&x);
                    let (e, _) = closest_on_edge(&self.edge, p);
                    let eqs = [(v.grad(1), e[1] - p[1]), (v.grad(2), e[2] - p[2])];
                    self.step_uncrossed(&x, &eqs)
                })
                .min_by(|s, t| cost(s).total_cmp(&cost(t)));
            let Some(step) = best else { break };
            (0..N_PARAMS).for_each(|j| x[j] += step[j]);
        }
        self.uncross(&std::array::from_fn(|j| a[j] + k * (x[j] - a[j])))
    }

    /// The distance from the lower lip's central vertices to the central incisors' edge (None
    /// without lower-lip vertices).
    fn lip_to_central_edge(&self, a: &Params) -> Option<f64> {
        self.lower_lip
            .iter()
            .map(|v| closest_on_edge(&self.edge, v.at(a)).1)
            .min_by(f64::total_cmp)
    }

    /// `a` with every crossed seam pair lifted back to contact (gap ≥ −[`COMPRESSION_MM`]):
    /// cyclic projections onto the violated half-spaces, which converge to a point that
    /// satisfies them all.
    pub fn uncross(&self, a: &Params) -> Params {
        let mut x = *a;
        let limit = -COMPRESSION_MM + 0.05;
        for _ in 0..8 {
            let mut moved = false;
            for (u, l, k) in &self.pairs {
                let gap = slit_gap(u.at(&x), l.at(&x), *k);
                if gap < -COMPRESSION_MM {
                    let d = Self::step(&Self::pair_grad(u, l, *k), limit - gap);
                    (0..N_PARAMS).for_each(|j| x[j] += d[j]);
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
        x
    }

    /// `a` with the lips uncrossed and every tooth and the tongue inside the mouth (no vertex
    /// of theirs [`MouthRig::intrusions`] finds): what the trajectory shows at every instant.
    pub fn guard(&self, a: &Params) -> Params {
        let x = self.uncross(a);
        if self.intrusions(&x).is_empty() {
            return x;
        }
        // A tooth out through the lips or cheeks is an extreme of the linear model (a jaw wide
        // open under lips pressed shut, a jaw pushed forward through the lower lip): the face is
        // drawn back towards the neutral, which has every tooth inside, just far enough
        // (bisection on the fraction). The larynx stays.
        let neutral: Params = std::array::from_fn(|k| if k == N_PARAMS - 1 { x[k] } else { 0.0 });
        let at = |t: f64| -> Params { std::array::from_fn(|k| x[k] + t * (neutral[k] - x[k])) };
        if !self.intrusions(&neutral).is_empty() {
            return x;
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..10 {
            let mid = 0.5 * (lo + hi);
            if self.intrusions(&at(mid)).is_empty() {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        self.uncross(&at(hi))
    }

    /// The teeth and tongue vertices that show outside the mouth at `a` ([`MouthRig::intrusions`]
    /// on this clone's deformed skin).
    pub fn intrusions(&self, a: &Params) -> Vec<usize> {
        let skin = super::mesh::deform(&self.skin, a);
        let inside: Vec<[f32; 3]> = self
            .inside
            .iter()
            .flat_map(|p| super::mesh::deform(p, a))
            .collect();
        self.rig.intrusions(&skin, &inside)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_edge_is_clipped_to_the_band_where_it_crosses_its_sides() {
        // An arch: x from −10 to 10, y rising and z falling away from the middle.
        let edge: Vec<[f64; 3]> = (-5..=5)
            .map(|i| {
                let x = 2.0 * i as f64;
                [x, 0.05 * x * x, -0.1 * x * x]
            })
            .collect();
        let clipped = clip_to_band(&edge, 0.5, 3.0);
        let (first, last) = (clipped[0], *clipped.last().unwrap());
        assert!((first[0] + 2.5).abs() < 1e-12, "{first:?}");
        assert!((last[0] - 3.5).abs() < 1e-12, "{last:?}");
        // Cut on the segment from x = −4 to −2: a quarter of the way from −2's end.
        let at = |x: f64| [x, 0.05 * x * x, -0.1 * x * x];
        let (a, b) = (at(-4.0), at(-2.0));
        let want: [f64; 3] = std::array::from_fn(|k| a[k] + 0.75 * (b[k] - a[k]));
        assert!(
            (0..3).all(|k| (first[k] - want[k]).abs() < 1e-12),
            "{first:?}"
        );
        assert!(clipped.iter().all(|p| (p[0] - 0.5).abs() <= 3.0 + 1e-12));
        assert!(clipped.windows(2).all(|w| w[1][0] > w[0][0]));
        // A band the edge never reaches leaves it whole.
        assert_eq!(clip_to_band(&edge, 40.0, 3.0), edge);
    }
}
