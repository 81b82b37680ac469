//! The lip seal: soft lips that meet at the middle meet across the whole mouth.
//!
//! A speaker's linear model `P = M + A·a` closes the midline at a bilabial (the contact solve of
//! [`super::mouth::ContactModel`] sees to that), but six parameters cannot also bring every
//! point of the slit together: to the sides the inner lips of a fitted clone stay up to a
//! millimetre apart, a bright line of teeth between closed lips. Real lips are soft and press
//! into each other along the whole slit once they touch. The seal adds that contact at
//! deformation time, as a function of the six parameters alone: when the midline gap (in the
//! midsagittal plane) is within [`SEAL_FULL_MM`] the lips are brought together at every inner-lip pair (each lip half the
//! way, vertically and in depth, spread over the lip as far as [`LIP_RADIUS_MM`] from its inner
//! edge), fading out as the midline opens to [`SEAL_NONE_MM`]. An open mouth is untouched.
//!
//! It is linear in its own weights: 2 × [`STATIONS`] displacement fields ("seal units", one per
//! station for the vertical and one for the depth offset), each weighted per frame by the pair's
//! gap times the seal's strength. The GPU pass adds them like targets; [`LipSeal::apply`] is the
//! same on the CPU. Viewers that only read the glTF's six morph targets show the midline contact
//! without the lateral seal.

use glam::Vec3;

use super::mesh::{MeshSet, Part};
use super::mouth::{Affine3, MouthRig, STATIONS};
use crate::params::Params;

/// Radius (mm) of a lip's share of the seal around its inner edge.
pub const LIP_RADIUS_MM: f32 = 6.0;

/// Midline gaps (mm) at and below which the lips seal fully, and at and above which not at all.
pub const SEAL_FULL_MM: f64 = 0.3;
pub const SEAL_NONE_MM: f64 = 1.5;

/// Number of seal units: one vertical and one in depth per station.
pub const N_SEAL: usize = 2 * STATIONS.len();

/// A clone's lip seal (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct LipSeal {
    /// The skin part's name and vertex count.
    skin_vertices: usize,
    /// Per skin vertex: its share (upper lip +, lower lip −, faded towards the corners) and the
    /// two stations it lies between with their interpolation weights.
    share: Vec<f32>,
    stations: Vec<([usize; 2], [f32; 2])>,
    /// Per station, its inner-lip pair (upper, lower vertex), and the midline's (FDP 2.2, 2.3).
    pairs: Vec<(Affine3, Affine3)>,
    midline: (Affine3, Affine3),
    /// Row-major, stations × stations: the unit weights that change each pair's gap (or depth
    /// offset) by a given amount: the inverse of how much each unit moves each pair (the pairs'
    /// vertices lie near but not on their stations, so a unit reaches its neighbours' pairs).
    unmix: Vec<f64>,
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
        let n = skin.vertex_count();
        let sides = rig.lip_sides(open);
        let p = |v: usize| Vec3::from(open[v]);
        let (u, l) = (p(rig.upper_mid), p(rig.lower_mid));
        let mid_x = 0.5 * (u.x + l.x);
        let half = (0.5 * (p(rig.corners[0]).x - p(rig.corners[1]).x).abs()).max(1.0);
        let upper_edge: Vec<Vec3> = rig.pairs.iter().map(|&(a, _)| p(a)).collect();
        let lower_edge: Vec<Vec3> = rig.pairs.iter().map(|&(_, b)| p(b)).collect();
        let r2 = LIP_RADIUS_MM * LIP_RADIUS_MM;
        let mut share = vec![0.0f32; n];
        let mut stations = vec![([0, 0], [0.0, 0.0]); n];
        for v in 0..n {
            let q = p(v);
            let s = (q.x - mid_x) / half;
            stations[v] = basis(s);
            let edge = match sides[v] {
                1 => &upper_edge,
                -1 => &lower_edge,
                _ => continue,
            };
            let d2 = edge
                .iter()
                .map(|e| e.distance_squared(q))
                .fold(f32::INFINITY, f32::min);
            let fade = 1.0 - ((s.abs() - 0.85) / 0.45).clamp(0.0, 1.0);
            share[v] = sides[v] as f32 * (-d2 / r2).exp() * fade;
        }
        for &(a, b) in &rig.pairs {
            share[a] = 1.0;
            share[b] = -1.0;
        }
        let a = |v: usize| Affine3::of(skin, v);
        let pairs: Vec<(Affine3, Affine3)> = rig.pairs.iter().map(|&(u, l)| (a(u), a(l))).collect();
        // How far unit s moves pair i's gap: half through each of its two vertices.
        let m = STATIONS.len();
        let weight_at = |v: usize, st: usize| -> f64 {
            let (idx, t) = stations[v];
            (0..2).filter(|&i| idx[i] == st).map(|i| t[i] as f64).sum()
        };
        let mut mix = vec![0.0; m * m];
        for (i, &(a, b)) in rig.pairs.iter().enumerate() {
            for st in 0..m {
                mix[i * m + st] = 0.5 * (weight_at(a, st) + weight_at(b, st));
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
        Some(LipSeal {
            unmix,
            skin_vertices: n,
            share,
            stations,
            pairs,
            midline: (a(rig.upper_mid), a(rig.lower_mid)),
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

    /// The seal units' weights at `a`: those that close every open pair (vertically) and align
    /// every pair in depth, times the strength, leaving crossed pairs as they are; all zero with
    /// the mouth open.
    pub fn weights(&self, a: &Params) -> [f32; N_SEAL] {
        let mut w = [0.0f32; N_SEAL];
        let k = self.strength(a);
        if k <= 0.0 {
            return w;
        }
        let m = STATIONS.len();
        let (mut close, mut align) = (Vec::with_capacity(m), Vec::with_capacity(m));
        for (u, l) in &self.pairs {
            let (u, l) = (u.at(a), l.at(a));
            close.push(-(u[1] - l[1]).max(0.0) * k);
            align.push((l[2] - u[2]) * k);
        }
        for r in 0..m {
            let row = &self.unmix[r * m..(r + 1) * m];
            w[r] = row.iter().zip(&close).map(|(u, c)| u * c).sum::<f64>() as f32;
            w[m + r] = row.iter().zip(&align).map(|(u, c)| u * c).sum::<f64>() as f32;
        }
        w
    }

    /// The displacement of skin vertex `v` for seal unit `j` (per unit weight, mm).
    pub fn delta(&self, j: usize, v: usize) -> [f32; 3] {
        let m = STATIONS.len();
        let (idx, t) = self.stations[v];
        let s = j % m;
        let b: f32 = (0..2).filter(|&i| idx[i] == s).map(|i| t[i]).sum();
        let h = 0.5 * self.share[v] * b;
        if j < m {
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
/// and their weights; past the outermost stations the weight fades to 0 at the corners.
fn basis(s: f32) -> ([usize; 2], [f32; 2]) {
    let st: Vec<f32> = STATIONS.iter().map(|&x| x as f32).collect();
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
            .filter(|&k| STATIONS[i[k]] == 0.0)
            .map(|k| t[k])
            .sum();
        assert!((at_zero - 1.0).abs() < 1e-6, "{i:?} {t:?}");
        let (i, t) = basis(0.07);
        assert_eq!(i, [4, 5]);
        assert!((t[0] + t[1] - 1.0).abs() < 1e-6);
        let (_, t) = basis(1.0);
        assert!(t[0].abs() < 1e-6, "at the corner the seal is gone: {t:?}");
        let (_, t) = basis(-2.0);
        assert_eq!(t, [0.0, 0.0]);
    }
}
