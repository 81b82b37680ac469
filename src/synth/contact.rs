//! Contacts in the true speaker's geometry, which the linear Face Unit mix alone cannot make:
//! lips that meet and flatten against each other instead of passing through, lips that stay in
//! front of the teeth, and a neutral whose lips rest lightly closed.
//!
//! The lips are found with [`MouthRig`] on the neutral. Every skin vertex near the mouth gets
//! a weight for the upper lip and one for the lower lip (a Gaussian of its distance to that
//! lip's inner edge, on its side of the mouth slit). A crossing of the pairs of the rig's
//! [seam](MouthRig::seam) is then undone by moving each lip half of the overlap away from the
//! other, interpolated across the mouth, so both edges end on a common contact line; the skin
//! that this squeezes bulges through the compression term of [`super::truth`]. Lip vertices that
//! were in front of the incisors in the neutral and end up behind their front surface are pushed
//! back in front of it.

use crate::model::mesh::Part;
use crate::model::mouth::{slit_gap, MouthRig, SEAM_STATIONS};

/// Radius (mm) of a lip's weight around its inner edge.
const LIP_RADIUS_MM: f64 = 6.0;

/// How far (mm) in front of the teeth a pushed lip vertex ends.
const TEETH_MARGIN_MM: f32 = 0.4;

/// The least a seam pair's gap may follow a correction at its own station (mm of gap per mm
/// asked): below it the pair is placed at its station (see [`Lips::new`]).
const MIN_RESPONSE: f32 = 0.3;

/// Cell size (mm) of the teeth's front-surface height field.
const CELL_MM: f32 = 1.0;

/// The lips of the true speaker, found on its neutral mesh.
pub struct Lips {
    pub rig: MouthRig,
    /// Per skin vertex: weight of the upper and of the lower lip (0 away from the mouth).
    upper_w: Vec<f32>,
    lower_w: Vec<f32>,
    /// Per skin vertex: its station coordinate (fraction of the half-width from the middle).
    station_u: Vec<f32>,
    /// Skin vertices in front of the upper (lower) teeth in the neutral, within their outline.
    before_upper: Vec<usize>,
    before_lower: Vec<usize>,
}

/// The front surface of a set of teeth: the largest z per (x, y) cell.
struct Front {
    x0: f32,
    y0: f32,
    nx: usize,
    ny: usize,
    z: Vec<f32>,
}

impl Front {
    fn of(points: &[[f32; 3]]) -> Front {
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let nx = (((hi[0] - lo[0]) / CELL_MM) as usize + 1).max(1);
        let ny = (((hi[1] - lo[1]) / CELL_MM) as usize + 1).max(1);
        let mut z = vec![f32::NEG_INFINITY; nx * ny];
        for p in points {
            let i = ((p[0] - lo[0]) / CELL_MM) as usize;
            let j = ((p[1] - lo[1]) / CELL_MM) as usize;
            let c = &mut z[j.min(ny - 1) * nx + i.min(nx - 1)];
            *c = c.max(p[2]);
        }
        Front {
            x0: lo[0],
            y0: lo[1],
            nx,
            ny,
            z,
        }
    }

    /// The front z at (x, y), or `None` outside the teeth's outline.
    fn at(&self, x: f32, y: f32) -> Option<f32> {
        let i = ((x - self.x0) / CELL_MM).floor();
        let j = ((y - self.y0) / CELL_MM).floor();
        if i < 0.0 || j < 0.0 || i as usize >= self.nx || j as usize >= self.ny {
            return None;
        }
        let z = self.z[j as usize * self.nx + i as usize];
        z.is_finite().then_some(z)
    }
}

impl Lips {
    /// Finds the lips on the neutral skin and teeth.
    pub fn new(skin: &Part, upper: &Part, lower: &Part, rig: MouthRig) -> Lips {
        let p = |v: usize| skin.positions[v];
        let (u, l) = (p(rig.upper_mid), p(rig.lower_mid));
        let mid_x = 0.5 * (u[0] + l[0]);
        let half_width = 0.5 * (p(rig.corners[0])[0] - p(rig.corners[1])[0]).abs().max(1.0);
        let edge_upper: Vec<[f32; 3]> = rig.seam.iter().map(|&(a, _)| p(a)).collect();
        let edge_lower: Vec<[f32; 3]> = rig.seam.iter().map(|&(_, b)| p(b)).collect();
        let n = skin.vertex_count();
        let (mut upper_w, mut lower_w, mut station_u) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let d2 = |a: [f32; 3], b: [f32; 3]| -> f32 { (0..3).map(|k| (a[k] - b[k]).powi(2)).sum() };
        let r2 = (LIP_RADIUS_MM * LIP_RADIUS_MM) as f32;
        for v in 0..n {
            let q = p(v);
            let uu = (q[0] - mid_x) / half_width;
            station_u[v] = uu;
            if uu.abs() > 1.3 {
                continue;
            }
            // Which side of the slit: nearer to the upper or the lower edge line.
            let du = edge_upper
                .iter()
                .map(|&e| d2(q, e))
                .fold(f32::INFINITY, f32::min);
            let dl = edge_lower
                .iter()
                .map(|&e| d2(q, e))
                .fold(f32::INFINITY, f32::min);
            let fade = 1.0 - ((uu.abs() - 0.85) / 0.45).clamp(0.0, 1.0);
            if du < dl {
                upper_w[v] = (-du / r2).exp() * fade;
            } else {
                lower_w[v] = (-dl / r2).exp() * fade;
            }
        }
        for &(a, b) in &rig.seam {
            upper_w[a] = upper_w[a].max(1.0 - 0.0);
            lower_w[b] = lower_w[b].max(1.0 - 0.0);
        }
        // A correction asked at a station must open or close that station's own pair. An
        // anatomy or a bump that moves the mouth's corners can move a pair's vertices out of
        // their station's span (a pair near the corner beyond the last station, where the
        // correction fades to nothing), or leave a vertex with both lips' weights; such a pair
        // would not follow its correction, and the passes of `close_to` and `settle` would
        // push its neighbours further at every pass. Such a pair is placed at its own station,
        // each vertex on its own lip only.
        for (i, &(a, b)) in rig.seam.iter().enumerate() {
            if Self::response(i, &rig, &upper_w, &lower_w, &station_u) >= MIN_RESPONSE {
                continue;
            }
            station_u[a] = SEAM_STATIONS[i] as f32;
            station_u[b] = SEAM_STATIONS[i] as f32;
            if a != b {
                lower_w[a] = 0.0;
                upper_w[b] = 0.0;
            }
        }
        let front_u = Front::of(&upper.positions);
        let front_l = Front::of(&lower.positions);
        let in_front = |front: &Front, w: &[f32]| -> Vec<usize> {
            (0..n)
                .filter(|&v| {
                    let q = p(v);
                    w[v] > 0.02 && front.at(q[0], q[1]).is_some_and(|z| q[2] > z)
                })
                .collect()
        };
        let before_upper = in_front(&front_u, &upper_w);
        let before_lower = in_front(&front_l, &lower_w);
        Lips {
            rig,
            upper_w,
            lower_w,
            station_u,
            before_upper,
            before_lower,
        }
    }

    /// How much seam pair `i`'s gap opens for a unit correction at its station alone.
    fn response(i: usize, rig: &MouthRig, upper_w: &[f32], lower_w: &[f32], u: &[f32]) -> f32 {
        let (a, b) = rig.seam[i];
        let mut unit = vec![0.0; rig.seam.len()];
        unit[i] = 1.0;
        let lip = |v: usize| 0.5 * Self::across(&unit, u[v]) * (upper_w[v] - lower_w[v]);
        lip(a) - lip(b)
    }

    /// The signed gaps of the seam's pairs in `pos`, along the slit.
    pub fn gaps(&self, pos: &[[f32; 3]]) -> Vec<f32> {
        let f = |q: [f32; 3]| q.map(f64::from);
        self.rig
            .seam
            .iter()
            .zip(&self.rig.seam_slopes)
            .map(|(&(a, b), &k)| slit_gap(f(pos[a]), f(pos[b]), k) as f32)
            .collect()
    }

    /// `values` (one per station) interpolated at station coordinate `u`, fading to 0 past the
    /// outermost stations towards the corners.
    fn across(values: &[f32], u: f32) -> f32 {
        let ([i, j], [wi, wj]) = crate::model::seal::basis(u);
        values[i] * wi + values[j] * wj
    }

    /// Moves the lips of `pos` so that no seam pair is closer than `gap` (mm): each lip
    /// takes half of the difference, spread over its weight. Pairs that this leaves in contact
    /// also meet in depth (the lips press face to face, neither slides behind the other).
    pub fn part_to(&self, pos: &mut [[f32; 3]], gap: f32) {
        let gaps = self.gaps(pos);
        let need: Vec<f32> = gaps.iter().map(|g| (gap - g).max(0.0)).collect();
        if need.iter().all(|&o| o <= 0.0) {
            return;
        }
        let depth: Vec<f32> = self
            .rig
            .seam
            .iter()
            .zip(&need)
            .map(|(&(a, b), &o)| if o > 0.0 { pos[b][2] - pos[a][2] } else { 0.0 })
            .collect();
        self.move_lips(pos, &need, &depth);
    }

    /// Moves each lip by half of `dy` and `dz` (given per station, interpolated across the mouth)
    /// in opposite directions: the upper lip up and forward, the lower lip down and back, for
    /// positive values, each vertex by its lip's weight.
    fn move_lips(&self, pos: &mut [[f32; 3]], dy: &[f32], dz: &[f32]) {
        for (v, p) in pos.iter_mut().enumerate() {
            let (wu, wl) = (self.upper_w[v], self.lower_w[v]);
            if wu <= 0.0 && wl <= 0.0 {
                continue;
            }
            let u = self.station_u[v];
            p[1] += 0.5 * Self::across(dy, u) * (wu - wl);
            p[2] += 0.5 * Self::across(dz, u) * (wu - wl);
        }
    }

    /// Moves the lips of `pos` towards each other until every seam pair is at most `gap`
    /// apart and the pairs meet in depth (a neutral resting lightly closed). A few passes: a
    /// station's move, interpolated across the mouth, reaches its neighbours' pairs too, which
    /// lie near but not on their stations.
    pub fn close_to(&self, pos: &mut [[f32; 3]], gap: f32) {
        for _ in 0..6 {
            let closing: Vec<f32> = self.gaps(pos).iter().map(|g| -(g - gap).max(0.0)).collect();
            if closing.iter().all(|&c| c > -0.02) {
                break;
            }
            let depth: Vec<f32> = self
                .rig
                .seam
                .iter()
                .map(|&(a, b)| pos[b][2] - pos[a][2])
                .collect();
            self.move_lips(pos, &closing, &depth);
        }
    }

    /// [`Lips::part_to`] repeated until the pairs settle (each pass's interpolation across the
    /// mouth leaves a little of the overlap at the pairs between stations).
    pub fn settle(&self, pos: &mut [[f32; 3]], gap: f32) {
        for _ in 0..4 {
            self.part_to(pos, gap);
        }
    }

    /// Pushes lip vertices that were in front of the teeth back in front of them: `upper` and
    /// `lower` are the teeth's positions in this configuration.
    pub fn keep_before_teeth(&self, pos: &mut [[f32; 3]], upper: &[[f32; 3]], lower: &[[f32; 3]]) {
        for (front, list) in [
            (Front::of(upper), &self.before_upper),
            (Front::of(lower), &self.before_lower),
        ] {
            for &v in list {
                let p = &mut pos[v];
                if let Some(z) = front.at(p[0], p[1]) {
                    if p[2] < z + TEETH_MARGIN_MM {
                        p[2] = z + TEETH_MARGIN_MM;
                    }
                }
            }
        }
    }

    /// The distance from the lower lip to the incisors' edge at the midline, where
    /// [`Lips::tuck_under_incisors`] puts it.
    pub fn lip_to_midline_incisors(&self, pos: &[[f32; 3]], upper: &[[f32; 3]]) -> f64 {
        let edge: Vec<[f32; 3]> = self.rig.incisor_edge.iter().map(|&v| upper[v]).collect();
        let Some(e) = edge_at_midline(&edge) else {
            return f64::INFINITY;
        };
        self.rig
            .lower_lip
            .iter()
            .map(|&v| {
                (0..3)
                    .map(|k| (pos[v][k] - e[k]).powi(2))
                    .sum::<f32>()
                    .sqrt() as f64
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// A labiodental: the lower lip's vertex nearest the upper incisors' edge at the midline is drawn onto the
    /// edge (just in front of and below it), the lower lip following within `LIP_RADIUS_MM`
    /// of it, and an upper lip hanging over the edge is lifted clear of it. `upper` is the
    /// upper teeth's positions.
    pub fn tuck_under_incisors(&self, pos: &mut [[f32; 3]], upper: &[[f32; 3]]) {
        let edge: Vec<[f32; 3]> = self.rig.incisor_edge.iter().map(|&v| upper[v]).collect();
        let d2 = |a: [f32; 3], b: [f32; 3]| -> f32 { (0..3).map(|k| (a[k] - b[k]).powi(2)).sum() };
        // The lip tucks under the central incisors: the edge (a polyline across the mouth, in
        // order of x) where it crosses the midline.
        let Some(e) = edge_at_midline(&edge) else {
            return;
        };
        let Some(lv) = self
            .rig
            .lower_lip
            .iter()
            .copied()
            .min_by(|&x, &y| d2(pos[x], e).total_cmp(&d2(pos[y], e)))
        else {
            return;
        };
        let target = [e[0], e[1] - 0.2, e[2] + 0.5];
        let anchor = pos[lv];
        let shift = [0, 1, 2].map(|k| target[k] - anchor[k]);
        let w0 = self.lower_w[lv].max(1e-3);
        let r2 = (2.0 * LIP_RADIUS_MM * LIP_RADIUS_MM) as f32;
        let edge_y = edge.iter().map(|e| e[1]).fold(f32::INFINITY, f32::min);
        let lift = (edge_y + 1.5 - pos[self.rig.upper_mid][1]).max(0.0);
        for v in 0..pos.len() {
            let (wu, wl) = (self.upper_w[v], self.lower_w[v]);
            if wl > 0.0 {
                let w = (wl / w0).min(1.0) * (-d2(pos[v], anchor) / r2).exp();
                for k in 0..3 {
                    pos[v][k] += w * shift[k];
                }
            }
            if wu > 0.0 && lift > 0.0 {
                let u = self.station_u[v].abs();
                pos[v][1] += lift * wu * (1.0 - (u / 0.6).min(1.0)).max(0.0);
            }
        }
    }
}

/// The point of the incisors' edge (points in order of x) at x = 0, or the end nearest to it.
fn edge_at_midline(edge: &[[f32; 3]]) -> Option<[f32; 3]> {
    let first = *edge.first()?;
    if first[0] >= 0.0 {
        return Some(first);
    }
    for w in edge.windows(2) {
        let (a, b) = (w[0], w[1]);
        if a[0] <= 0.0 && b[0] >= 0.0 {
            let t = if b[0] > a[0] {
                -a[0] / (b[0] - a[0])
            } else {
                0.0
            };
            return Some([0.0, a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])]);
        }
    }
    edge.last().copied()
}
