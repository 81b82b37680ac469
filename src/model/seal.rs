//! The lip seal: soft lips that meet at the middle meet across the whole mouth.
//!
//! A speaker's linear model `P = M + A·a` closes the midline at a bilabial (the contact solve of
//! [`super::mouth::ContactModel`] sees to that), but six parameters cannot also bring every
//! point of the slit together: to the sides the inner lips of a fitted clone stay up to a
//! millimetre apart, a bright line of teeth between closed lips. Real lips are soft and press
//! into each other along the whole slit once they touch. The seal adds that contact at
//! deformation time, as a function of the six parameters alone.
//!
//! The seal works on the rig's [seam](MouthRig::seam): at each of [`SEAM_STATIONS`], from
//! near one corner to near the other, the two vertices where a viewer in front sees the lips
//! meet, their gap measured along the slit's slope. When the midline gap (in the midsagittal
//! plane) is within [`SEAL_FULL_MM`], every pair is closed until the lips overlap by
//! [`OVERLAP_MM`] (by [`MIDLINE_OVERLAP_MM`] at the midline) and brought to one depth, each lip
//! moving half the way; a lower lip that rests on the upper incisors' edge (within
//! [`ON_TEETH_MM`]) stays there and the upper lip does all the moving. Every move is spread over
//! the lip as far as [`LIP_RADIUS_MM`] from its inner edge. The seal fades out as the midline
//! opens to [`SEAL_NONE_MM`]; an open mouth is untouched, and pairs whose lips already overlap
//! are left as they are.
//!
//! It is linear in its own weights: 4 × [`SEAM_STATIONS`] displacement fields ("seal units": per
//! station, each lip's vertical and depth move), each interpolated across the mouth between
//! neighbouring stations and weighted per frame. The GPU pass adds them like targets;
//! [`LipSeal::apply`] is the same on the CPU. Viewers that only read the glTF's six morph targets
//! show the midline contact without the lateral seal.

use glam::Vec3;

use super::mesh::{MeshSet, Part};
use super::mouth::{closest_on_edge, slit_gap, Affine3, MouthRig, SEAM_STATIONS};
use crate::params::Params;

/// Radius (mm) of a lip's share of the seal around its inner edge.
pub const LIP_RADIUS_MM: f32 = 6.0;

/// Midline gaps (mm) at and below which the lips seal fully, and at and above which not at all.
pub const SEAL_FULL_MM: f64 = 0.3;
pub const SEAL_NONE_MM: f64 = 1.5;

/// Number of seal units: per station, one vertical and one in depth for each lip.
pub const N_SEAL: usize = 4 * SEAM_STATIONS.len();

/// Distances (mm) from the lower lip to the upper incisors' edge at and below which the lower
/// lip stays where it is while the seal closes the lips (the upper lip does all the moving), and
/// at and above which each lip takes half of the move.
pub const ON_TEETH_MM: f64 = 0.1;
pub const OFF_TEETH_MM: f64 = 0.5;

/// How far (mm) the sealed lips overlap in front view: pressed into each other, so that no
/// sliver of the teeth shows between two columns.
pub const OVERLAP_MM: f64 = 0.45;

/// The overlap at the midline, where the lips' two feature points (FDP 2.2, 2.3) meet: less,
/// so that a closure still measures as the lips touching there.
pub const MIDLINE_OVERLAP_MM: f64 = 0.2;

/// One station's pair of the seam: the upper and the lower lip's vertex as functions of the six
/// parameters, and the slit's slope there (dy/dx), along which their heights are compared.
#[derive(Clone, Debug, PartialEq)]
struct Pair {
    upper: Affine3,
    lower: Affine3,
    slope: f64,
}

/// A clone's lip seal (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct LipSeal {
    /// The skin part's vertex count.
    skin_vertices: usize,
    /// Per skin vertex: its share (upper lip +, lower lip −, faded towards the corners) and the
    /// two stations it lies between with their interpolation weights.
    share: Vec<f32>,
    stations: Vec<([usize; 2], [f32; 2])>,
    pairs: Vec<Pair>,
    /// Row-major, stations × stations: the unit weights that move each pair's vertices by a
    /// given amount: the inverse of how much each station's unit moves each pair (a pair's
    /// vertices lie near but not on its station, so a unit reaches its neighbours' pairs; the
    /// two vertices of a pair lie together across the mouth, so one inverse, of their mean,
    /// serves both lips' units, where one lip's own could be singular: two neighbouring pairs
    /// may share a lower-lip vertex).
    unmix: Vec<f64>,
    /// The midline's vertices (FDP 2.2, 2.3).
    midline: (Affine3, Affine3),
    /// The lower-lip vertices that can meet the upper incisors, and the incisors' edge (the
    /// upper teeth stay with the skull).
    lower_lip: Vec<Affine3>,
    incisor_edge: Vec<[f64; 3]>,
}

impl LipSeal {
    /// The seal of a clone of the generic head (`mesh`, whose skin the rig fits). Which lip a
    /// vertex belongs to is read on `open`, the skin of a head with its lips apart (the generic
    /// head), since a clone's own neutral may rest with them closed.
    pub fn new(mesh: &MeshSet, rig: &MouthRig, open: &[[f32; 3]]) -> Option<LipSeal> {
        let skin = mesh.part("skin")?;
        // A mesh without the six targets does not articulate (a true configuration's mesh, as
        // the synthetic photos show it): its lips stay where they are.
        let articulates = crate::params::NAMES
            .iter()
            .any(|n| skin.target(n).is_some());
        if !articulates || !rig.fits(mesh) || open.len() != skin.vertex_count() {
            return None;
        }
        let upper_teeth = mesh.part("upper_teeth")?;
        let n = skin.vertex_count();
        let p = |v: usize| Vec3::from(open[v]);
        let (u, l) = (p(rig.upper_mid), p(rig.lower_mid));
        let mid_x = 0.5 * (u.x + l.x);
        let half = 0.5 * (p(rig.corners[0]).x - p(rig.corners[1]).x).abs().max(1.0);
        // Each vertex's place across the mouth (a fraction of the half-width) and its lip, told
        // along the surface from the seam's two edges.
        let across = |q: Vec3| (q.x - mid_x) / half;
        let sides = rig.lip_sides_along(open, &skin.indices, &rig.seam);
        let upper_edge: Vec<Vec3> = rig.seam.iter().map(|m| p(m.0)).collect();
        let lower_edge: Vec<Vec3> = rig.seam.iter().map(|m| p(m.1)).collect();
        let r2 = LIP_RADIUS_MM * LIP_RADIUS_MM;
        let mut share = vec![0.0f32; n];
        let mut stations = vec![([0, 0], [0.0, 0.0]); n];
        for v in 0..n {
            let q = p(v);
            let s = across(q);
            stations[v] = basis(s);
            let (sign, edge) = match sides[v] {
                1 => (1.0, &upper_edge),
                -1 => (-1.0, &lower_edge),
                _ => continue,
            };
            let d2 = edge
                .iter()
                .map(|e| e.distance_squared(q))
                .fold(f32::INFINITY, f32::min);
            let fade = 1.0 - ((s.abs() - 0.9) / 0.4).clamp(0.0, 1.0);
            share[v] = sign * (-d2 / r2).exp() * fade;
        }
        for &(up, lo) in &rig.seam {
            share[up] = 1.0;
            share[lo] = -1.0;
        }
        // How far station st's units move pair i: the mean of its two vertices' weights there.
        let m = SEAM_STATIONS.len();
        let weight_at = |v: usize, st: usize| -> f64 {
            let (idx, t) = stations[v];
            (0..2).filter(|&i| idx[i] == st).map(|i| t[i] as f64).sum()
        };
        let mut mix = vec![0.0; m * m];
        for (i, &(up, lo)) in rig.seam.iter().enumerate() {
            for st in 0..m {
                mix[i * m + st] = 0.5 * (weight_at(up, st) + weight_at(lo, st));
            }
        }
        let mut unmix = vec![0.0; m * m];
        for col in 0..m {
            let e: Vec<f64> = (0..m).map(|r| if r == col { 1.0 } else { 0.0 }).collect();
            let x = crate::linalg::solve(m, &mix, &e)?;
            for r in 0..m {
                unmix[r * m + col] = x[r];
            }
        }
        let a = |v: usize| Affine3::of(skin, v);
        let pairs = rig
            .seam
            .iter()
            .zip(&rig.seam_slopes)
            .map(|(&(up, lo), &slope)| Pair {
                upper: a(up),
                lower: a(lo),
                slope,
            })
            .collect();
        Some(LipSeal {
            skin_vertices: n,
            share,
            stations,
            pairs,
            unmix,
            midline: (a(rig.upper_mid), a(rig.lower_mid)),
            lower_lip: rig.lower_lip.iter().map(|&v| a(v)).collect(),
            incisor_edge: rig
                .incisor_edge
                .iter()
                .map(|&v| upper_teeth.positions[v].map(f64::from))
                .collect(),
        })
    }

    /// How fully the lips seal at `a`: 1 with the midline closed, 0 with it open. The midline's
    /// distance is taken in the midsagittal plane, so that a lower lip tucked behind the upper
    /// one (a labiodental: close in height, millimetres apart in depth) does not seal.
    pub fn strength(&self, a: &Params) -> f64 {
        let (u, l) = (self.midline.0.at(a), self.midline.1.at(a));
        let d = (u[1] - l[1]).max(0.0).hypot(u[2] - l[2]);
        ((SEAL_NONE_MM - d) / (SEAL_NONE_MM - SEAL_FULL_MM)).clamp(0.0, 1.0)
    }

    /// Each pair's gap at `a` (the upper vertex's height above the lower's, along the slit's
    /// slope) and the two vertices' positions.
    fn gaps<'a>(&'a self, a: &'a Params) -> impl Iterator<Item = (f64, [f64; 3], [f64; 3])> + 'a {
        self.pairs.iter().map(move |c| {
            let (u, l) = (c.upper.at(a), c.lower.at(a));
            (slit_gap(u, l, c.slope), u, l)
        })
    }

    /// The seal units' weights at `a`: those that close every open pair until the lips overlap
    /// by [`OVERLAP_MM`] ([`MIDLINE_OVERLAP_MM`] at the midline) and bring each pair to one
    /// depth, times the strength, leaving overlapping pairs as they are; all zero with the mouth
    /// open.
    pub fn weights(&self, a: &Params) -> [f32; N_SEAL] {
        let mut w = [0.0f32; N_SEAL];
        let k = self.strength(a);
        if k <= 0.0 {
            return w;
        }
        let m = SEAM_STATIONS.len();
        let (mut close, mut align) = (Vec::with_capacity(m), Vec::with_capacity(m));
        for ((gap, u, l), st) in self.gaps(a).zip(SEAM_STATIONS) {
            let overlap = if st == 0.0 {
                MIDLINE_OVERLAP_MM
            } else {
                OVERLAP_MM
            };
            close.push(-(gap + overlap).max(0.0) * k);
            align.push((l[2] - u[2]) * k);
        }
        // The lower lip's share of the move: half, or none when it rests on the incisors' edge
        // (a labiodental whose lips also meet), where the seal must not lift it off.
        let on_teeth = self
            .lower_lip
            .iter()
            .map(|v| closest_on_edge(&self.incisor_edge, v.at(a)).1)
            .fold(f64::INFINITY, f64::min);
        let lower = 0.5 * ((on_teeth - ON_TEETH_MM) / (OFF_TEETH_MM - ON_TEETH_MM)).clamp(0.0, 1.0);
        let apply = |r: usize, by: &[f64], share: f64| -> f32 {
            let row = &self.unmix[r * m..(r + 1) * m];
            (share * row.iter().zip(by).map(|(u, c)| u * c).sum::<f64>()) as f32
        };
        for r in 0..m {
            w[r] = apply(r, &close, 1.0 - lower);
            w[m + r] = apply(r, &close, lower);
            w[2 * m + r] = apply(r, &align, 1.0 - lower);
            w[3 * m + r] = apply(r, &align, lower);
        }
        w
    }

    /// The displacement of skin vertex `v` for seal unit `j` (per unit weight, mm): the units
    /// are, station by station, the upper lip's vertical, the lower lip's vertical, the upper
    /// lip's and the lower lip's depth moves; each moves its own lip only, so that a pair's gap
    /// or depth offset changes by the unit's weight at the pair's vertex.
    pub fn delta(&self, j: usize, v: usize) -> [f32; 3] {
        let m = SEAM_STATIONS.len();
        let (idx, t) = self.stations[v];
        let s = j % m;
        let b: f32 = (0..2).filter(|&i| idx[i] == s).map(|i| t[i]).sum();
        let share = self.share[v];
        let h = match j / m {
            0 | 2 => share.max(0.0) * b,
            _ => share.min(0.0) * b,
        };
        if j / m < 2 {
            [0.0, h, 0.0]
        } else {
            [0.0, 0.0, h]
        }
    }

    /// The skin's vertex count this seal was made for.
    pub fn vertex_count(&self) -> usize {
        self.skin_vertices
    }

    /// The seal applied to deformed skin positions at `a` (the CPU form of the GPU pass).
    pub fn apply(&self, skin: &mut [[f32; 3]], a: &Params) {
        let w = self.weights(a);
        if w.iter().all(|&x| x == 0.0) || skin.len() != self.skin_vertices {
            return;
        }
        for (v, p) in skin.iter_mut().enumerate() {
            if self.share[v] == 0.0 {
                continue;
            }
            for (j, wj) in w.iter().enumerate() {
                if *wj != 0.0 {
                    let d = self.delta(j, v);
                    for c in 0..3 {
                        p[c] += wj * d[c];
                    }
                }
            }
        }
    }
}

/// The two stations around station coordinate `s` (fraction of the half-width from the middle)
/// and their weights; past the outermost stations the weight fades to 0 at the corners. What is
/// given per station is interpolated across the mouth with these weights (the seal's units here,
/// the synthetic speakers' lip contact in `synth`).
pub fn basis(s: f32) -> ([usize; 2], [f32; 2]) {
    let st: Vec<f32> = SEAM_STATIONS.iter().map(|&x| x as f32).collect();
    let last = st.len() - 1;
    if s <= st[0] {
        let t = ((st[0] - s) / (1.0 + st[0])).clamp(0.0, 1.0);
        return ([0, 0], [1.0 - t, 0.0]);
    }
    if s >= st[last] {
        let t = ((s - st[last]) / (1.0 - st[last])).clamp(0.0, 1.0);
        return ([last, last], [1.0 - t, 0.0]);
    }
    let i = st.partition_point(|&x| x <= s).clamp(1, last);
    let t = (s - st[i - 1]) / (st[i] - st[i - 1]);
    ([i - 1, i], [1.0 - t, t])
}

/// The seal of a clone of the generic head, `None` for a mesh of another topology.
pub fn of_mesh(mesh: &MeshSet) -> Option<LipSeal> {
    let (rig, open) = super::mouth::generic_rig_and_skin()?;
    LipSeal::new(mesh, rig, open)
}

/// `skin` (a part of `mesh`) deformed to `a` with the seal, when `mesh` has one.
pub fn deform_sealed(seal: Option<&LipSeal>, skin: &Part, a: &Params) -> Vec<[f32; 3]> {
    let mut out = super::mesh::deform(skin, a);
    if let Some(s) = seal {
        s.apply(&mut out, a);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_basis_interpolates_and_fades_at_the_corners() {
        let (i, t) = basis(0.0);
        let at_zero: f32 = (0..2)
            .filter(|&k| SEAM_STATIONS[i[k]] == 0.0)
            .map(|k| t[k])
            .sum();
        assert!((at_zero - 1.0).abs() < 1e-6, "{i:?} {t:?}");
        let (i, t) = basis(0.07);
        let zero = SEAM_STATIONS.iter().position(|&s| s == 0.0).unwrap();
        assert_eq!(i, [zero, zero + 1]);
        assert!((t[0] + t[1] - 1.0).abs() < 1e-6);
        let (_, t) = basis(1.0);
        assert!(t[0].abs() < 1e-6, "at the corner the seal is gone: {t:?}");
        let (_, t) = basis(-2.0);
        assert_eq!(t, [0.0, 0.0]);
    }
}
