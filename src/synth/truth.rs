//! The true speaker: the generic head shaped by the spec's anatomy and an individual smooth
//! deformation (bumps no target spans), its six-parameter linear model built from the Face Units
//! the spec recruits (the lower teeth and tongue rigid with the jaw, the larynx lifting the front
//! of the neck), and each configuration's true mesh, which adds what the model cannot say: lip
//! contact that saturates, skin that bulges where it is compressed, and the jaw's true rotation.

use crate::model::generic::GenericHead;
use crate::model::mesh::{MeshSet, Part};
use crate::model::mouth::MouthRig;
use crate::params::{Param, Params, NAMES, N_PARAMS};

use super::contact::Lips;
use super::spec::SynthSpec;
use crate::rng::Rng;

/// The inner-lip gap (mm) the neutral rests at: lightly closed.
pub const REST_GAP_MM: f32 = 0.0;

/// Parts moved rigidly by the jaw.
pub const JAW_PARTS: [&str; 2] = ["lower_teeth", "tongue"];

/// A rigid jaw motion per +1 of a parameter: rotation about the x axis through the pivot
/// (radians) and a translation (mm).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JawMotion {
    pub angle: f64,
    pub shift: [f64; 3],
}

/// The contact a configuration's consonant makes, beyond the linear mix.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Contact {
    None,
    /// [p b m]: the lips meet across the whole mouth.
    Bilabial,
    /// [f v]: the lower lip on the upper incisors' edge.
    Labiodental,
}

/// The true speaker.
pub struct TrueSpeaker {
    /// The neutral mesh (anatomy + bumps), no morph targets.
    pub neutral: MeshSet,
    /// Skin deltas per +1 of each parameter in the phonetic table's units, mm.
    pub skin_model: Vec<Vec<[f64; 3]>>,
    /// Jaw motion per +1 of each parameter (table units).
    pub jaw: [JawMotion; N_PARAMS],
    pub pivot: [f64; 3],
    /// The lips, for contacts (found on the neutral).
    pub lips: Lips,
    neutral_area: Vec<f64>,
    neutral_normals: Vec<[f32; 3]>,
    compression_mm: f64,
}

/// One configuration's true geometry.
pub struct TrueConfiguration {
    /// Positions per part (order of `neutral.parts`), mm, bite-plane frame.
    pub positions: Vec<Vec<[f32; 3]>>,
    /// Per skin vertex: area lost (1 − area / neutral area, 0 where it grew).
    pub compression: Vec<f64>,
    /// Per skin vertex: area gained (area / neutral area − 1, 0 where it shrank).
    pub stretch: Vec<f64>,
}

fn add(a: [f32; 3], d: [f64; 3], k: f64) -> [f32; 3] {
    [
        a[0] + (d[0] * k) as f32,
        a[1] + (d[1] * k) as f32,
        a[2] + (d[2] * k) as f32,
    ]
}

/// Per-vertex one-ring area (sum of incident triangle areas).
pub fn vertex_areas(positions: &[[f32; 3]], indices: &[u32]) -> Vec<f64> {
    let mut area = vec![0.0; positions.len()];
    for t in indices.chunks_exact(3) {
        let p = |i: u32| {
            let v = positions[i as usize];
            [v[0] as f64, v[1] as f64, v[2] as f64]
        };
        let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let x = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let s = 0.5 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt() / 3.0;
        for &i in t {
            area[i as usize] += s;
        }
    }
    area
}

/// Least-squares rigid jaw motion (small rotation about x through `pivot`, plus a shift) that
/// best explains a Face Unit's deltas on the lower teeth.
fn fit_jaw_motion(positions: &[[f32; 3]], deltas: &[[f32; 3]], pivot: [f64; 3]) -> JawMotion {
    // Unknowns (θ, tx, ty, tz); d ≈ θ·(0, −(z − pz), y − py) + t.
    let mut n = [[0.0f64; 4]; 4];
    let mut r = [0.0f64; 4];
    for (p, d) in positions.iter().zip(deltas) {
        let g = [0.0, -(p[2] as f64 - pivot[2]), p[1] as f64 - pivot[1]];
        for k in 0..3 {
            let mut row = [g[k], 0.0, 0.0, 0.0];
            row[1 + k] = 1.0;
            for i in 0..4 {
                r[i] += row[i] * d[k] as f64;
                for j in 0..4 {
                    n[i][j] += row[i] * row[j];
                }
            }
        }
    }
    let x = solve4(n, r);
    JawMotion {
        angle: x[0],
        shift: [x[1], x[2], x[3]],
    }
}

/// The solution of a 4×4 system (row-major rows), zeros when it is singular.
pub fn solve4(a: [[f64; 4]; 4], b: [f64; 4]) -> [f64; 4] {
    let a: Vec<f64> = a.iter().flatten().copied().collect();
    crate::linalg::solve(4, &a, &b).map_or([0.0; 4], |x| std::array::from_fn(|i| x[i]))
}

impl TrueSpeaker {
    /// Builds the speaker of `spec` from the generic head and its anatomy targets.
    pub fn build(spec: &SynthSpec, generic: &GenericHead, anatomy: &MeshSet) -> TrueSpeaker {
        let mut rng = Rng::new(spec.seed ^ 0xB0B5);
        let mut neutral = generic.mesh.clone();
        for part in &mut neutral.parts {
            if let Some(anat) = anatomy.part(&part.name) {
                for (name, &w) in &spec.anatomy {
                    if let Some(t) = anat.target(name) {
                        for (p, d) in part.positions.iter_mut().zip(&t.deltas) {
                            *p = add(*p, [d[0] as f64, d[1] as f64, d[2] as f64], w);
                        }
                    }
                }
            }
        }
        // Individual bumps on the face and neck skin, along the normal.
        let skin_i = neutral
            .parts
            .iter()
            .position(|p| p.name == "skin")
            .expect("validated");
        {
            let skin = &mut neutral.parts[skin_i];
            let normals = Part::compute_normals(&skin.positions, &skin.indices);
            let front: Vec<usize> = (0..skin.positions.len())
                .filter(|&v| {
                    let p = skin.positions[v];
                    p[2] > -45.0 && p[1] > -90.0 && p[1] < 60.0 && p[0].abs() < 60.0
                })
                .collect();
            let b = &spec.bumps;
            for _ in 0..b.count {
                if front.is_empty() {
                    break;
                }
                let c = skin.positions[front[rng.below(front.len())]];
                let amp = rng.uniform(b.amplitude_mm.0, b.amplitude_mm.1) * rng.sign();
                let r = rng.uniform(b.radius_mm.0, b.radius_mm.1);
                for (p, n) in skin.positions.iter_mut().zip(&normals) {
                    let d2: f32 = (0..3).map(|k| (p[k] - c[k]).powi(2)).sum();
                    let w = amp * (-(d2 as f64) / (2.0 * r * r)).exp();
                    *p = add(*p, [n[0] as f64, n[1] as f64, n[2] as f64], w);
                }
            }
        }
        // The lips at rest: lightly closed, and in front of the teeth.
        let lips = {
            let part = |name: &str| {
                neutral.part(name).cloned().unwrap_or_else(|| Part {
                    name: name.into(),
                    ..Part::default()
                })
            };
            let (upper, lower) = (part("upper_teeth"), part("lower_teeth"));
            let skin = &neutral.parts[skin_i];
            // The lips' vertices are found on the generic head, whose mouth is well formed
            // (an anatomy or a bump may leave the speaker's lips crossed before they are
            // closed); the speaker has the same topology.
            let rig = MouthRig::find_in(&generic.mesh, &generic.file.feature_points)
                .expect("validated: the generic head has its mouth's feature points and teeth");
            let lips = Lips::new(skin, &upper, &lower, rig);
            let skin = &mut neutral.parts[skin_i];
            lips.close_to(&mut skin.positions, REST_GAP_MM);
            lips.settle(&mut skin.positions, 0.0);
            lips.keep_before_teeth(&mut skin.positions, &upper.positions, &lower.positions);
            lips
        };
        for part in &mut neutral.parts {
            part.targets.clear();
            part.normals = Part::compute_normals(&part.positions, &part.indices);
        }
        let pivot = generic.file.jaw_pivot;
        let gskin = generic.skin();
        let n = gskin.vertex_count();
        let mut skin_model = vec![vec![[0.0f64; 3]; n]; N_PARAMS];
        let mut jaw = [JawMotion::default(); N_PARAMS];
        let glower = generic.mesh.part("lower_teeth");
        for (k, name) in NAMES.iter().enumerate() {
            let Some(units) = spec.gestures.get(*name) else {
                continue;
            };
            for (u, &w) in units {
                if let Some(t) = gskin.target(u) {
                    for (m, d) in skin_model[k].iter_mut().zip(&t.deltas) {
                        for c in 0..3 {
                            m[c] += w * d[c] as f64;
                        }
                    }
                }
                if let Some(lt) = glower.and_then(|p| p.target(u)) {
                    let j = fit_jaw_motion(&glower.expect("checked").positions, &lt.deltas, pivot);
                    jaw[k].angle += w * j.angle;
                    for c in 0..3 {
                        jaw[k].shift[c] += w * j.shift[c];
                    }
                }
            }
        }
        // The larynx lifts the front of the neck: a smooth bump around the laryngeal prominence.
        let larynx = Param::Larynx.index();
        let skin = &neutral.parts[skin_i];
        for (v, m) in skin_model[larynx].iter_mut().enumerate() {
            let p = skin.positions[v];
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            let w = (-(x / 22.0).powi(2) - ((y + 75.0) / 22.0).powi(2)).exp()
                * ((z + 70.0) / 20.0).clamp(0.0, 1.0);
            m[1] += spec.larynx_mm * w;
        }
        let neutral_area = vertex_areas(&skin.positions, &skin.indices);
        let neutral_normals = skin.normals.clone();
        TrueSpeaker {
            neutral,
            skin_model,
            jaw,
            pivot,
            lips,
            neutral_area,
            neutral_normals,
            compression_mm: spec.nonlinear.compression_mm,
        }
    }

    pub fn skin_index(&self) -> usize {
        self.neutral
            .parts
            .iter()
            .position(|p| p.name == "skin")
            .expect("validated")
    }

    /// The linear model's jaw displacement of `p` per +1 of parameter `k` (the rigid motion's
    /// derivative at rest).
    pub fn jaw_delta(&self, k: usize, p: [f32; 3]) -> [f64; 3] {
        let j = self.jaw[k];
        let (y, z) = (p[1] as f64 - self.pivot[1], p[2] as f64 - self.pivot[2]);
        [
            j.shift[0],
            j.shift[1] - j.angle * z,
            j.shift[2] + j.angle * y,
        ]
    }

    /// The true mesh for parameters `a` in the phonetic table's units: the linear mix, then the
    /// contacts (lips that meet flatten against each other, lips stay in front of the teeth),
    /// then the bulge of compressed skin, then the contacts again.
    pub fn configure(&self, a: &Params) -> TrueConfiguration {
        self.configure_as(a, Contact::None)
    }

    /// [`TrueSpeaker::configure`] with the contact that a consonant makes after the linear mix:
    /// a bilabial's lips brought together across the whole mouth, a labiodental's lower lip
    /// tucked onto the upper incisors' edge.
    pub fn configure_as(&self, a: &Params, contact: Contact) -> TrueConfiguration {
        let si = self.skin_index();
        let mut positions: Vec<Vec<[f32; 3]>> = Vec::with_capacity(self.neutral.parts.len());
        for (pi, part) in self.neutral.parts.iter().enumerate() {
            if pi == si {
                let mut pos: Vec<[f32; 3]> = part.positions.clone();
                for (v, p) in pos.iter_mut().enumerate() {
                    for k in 0..N_PARAMS {
                        *p = add(*p, self.skin_model[k][v], a[k]);
                    }
                }
                positions.push(pos);
            } else if JAW_PARTS.contains(&part.name.as_str()) {
                let angle: f64 = (0..N_PARAMS).map(|k| self.jaw[k].angle * a[k]).sum();
                let mut shift = [0.0; 3];
                for k in 0..N_PARAMS {
                    for c in 0..3 {
                        shift[c] += self.jaw[k].shift[c] * a[k];
                    }
                }
                let (s, c) = angle.sin_cos();
                let pos = part
                    .positions
                    .iter()
                    .map(|p| {
                        let (y, z) = (p[1] as f64 - self.pivot[1], p[2] as f64 - self.pivot[2]);
                        [
                            (p[0] as f64 + shift[0]) as f32,
                            (self.pivot[1] + c * y - s * z + shift[1]) as f32,
                            (self.pivot[2] + s * y + c * z + shift[2]) as f32,
                        ]
                    })
                    .collect();
                positions.push(pos);
            } else {
                positions.push(part.positions.clone());
            }
        }
        let teeth = |name: &str, positions: &[Vec<[f32; 3]>]| -> Vec<[f32; 3]> {
            self.neutral
                .parts
                .iter()
                .position(|p| p.name == name)
                .map(|i| positions[i].clone())
                .unwrap_or_default()
        };
        let (upper, lower) = (
            teeth("upper_teeth", &positions),
            teeth("lower_teeth", &positions),
        );
        let part = &self.neutral.parts[si];
        let pos = &mut positions[si];
        match contact {
            Contact::Labiodental => {
                // Lips pushed apart where they met undo part of the tuck: tuck again.
                for _ in 0..3 {
                    self.lips.tuck_under_incisors(pos, &upper);
                    self.lips.settle(pos, 0.0);
                }
            }
            Contact::Bilabial => {
                // The linear mix presses the lips together at the middle; to the sides they may
                // still stand apart: they meet along the whole slit.
                self.lips.settle(pos, 0.0);
                self.lips.close_to(pos, 0.0);
            }
            Contact::None => {}
        }
        self.lips.settle(pos, 0.0);
        self.lips.keep_before_teeth(pos, &upper, &lower);
        let area = vertex_areas(pos, &part.indices);
        let compression: Vec<f64> = area
            .iter()
            .zip(&self.neutral_area)
            .map(|(a, n)| {
                if *n > 0.0 {
                    (1.0 - a / n).max(0.0)
                } else {
                    0.0
                }
            })
            .collect();
        let stretch: Vec<f64> = area
            .iter()
            .zip(&self.neutral_area)
            .map(|(a, n)| {
                if *n > 0.0 {
                    (a / n - 1.0).max(0.0)
                } else {
                    0.0
                }
            })
            .collect();
        for ((p, n), c) in pos.iter_mut().zip(&self.neutral_normals).zip(&compression) {
            let k = self.compression_mm * c;
            *p = add(*p, [n[0] as f64, n[1] as f64, n[2] as f64], k);
        }
        self.lips.settle(pos, 0.0);
        if contact == Contact::Bilabial {
            // The bulge of the pressed lips opens them a little to the sides again.
            self.lips.close_to(pos, 0.0);
        }
        self.lips.keep_before_teeth(pos, &upper, &lower);
        TrueConfiguration {
            positions,
            compression,
            stretch,
        }
    }

    /// The midline inner-lip gap (mm) of the linear mix alone at `a` (table units), before
    /// contacts: negative when the mix would pass one lip through the other.
    pub fn linear_gap(&self, a: &Params) -> f64 {
        let skin = &self.neutral.parts[self.skin_index()];
        let y = |v: usize| {
            skin.positions[v][1] as f64
                + (0..N_PARAMS)
                    .map(|k| self.skin_model[k][v][1] * a[k])
                    .sum::<f64>()
        };
        y(self.lips.rig.upper_mid) - y(self.lips.rig.lower_mid)
    }

    /// The distance from the lower lip to the upper incisors' edge at the midline.
    pub fn lip_to_midline_incisors(&self, c: &TrueConfiguration) -> f64 {
        let (si, ui) = (
            self.skin_index(),
            self.neutral
                .parts
                .iter()
                .position(|p| p.name == "upper_teeth"),
        );
        match ui {
            Some(ui) => self
                .lips
                .lip_to_midline_incisors(&c.positions[si], &c.positions[ui]),
            None => f64::INFINITY,
        }
    }

    /// The mouth's measures of a configuration (see [`MouthRig::measure`]).
    pub fn measure(&self, c: &TrueConfiguration) -> crate::model::mouth::Measures {
        let get = |name: &str| {
            self.neutral
                .parts
                .iter()
                .position(|p| p.name == name)
                .map(|i| c.positions[i].as_slice())
                .unwrap_or(&[])
        };
        self.lips
            .rig
            .measure(get("skin"), get("upper_teeth"), get("lower_teeth"))
    }

    /// The linear model's deltas for part `pi` per +1 of each parameter (table units).
    pub fn part_model(&self, pi: usize) -> Vec<Vec<[f64; 3]>> {
        let part = &self.neutral.parts[pi];
        if pi == self.skin_index() {
            self.skin_model.clone()
        } else if JAW_PARTS.contains(&part.name.as_str()) {
            (0..N_PARAMS)
                .map(|k| {
                    part.positions
                        .iter()
                        .map(|&p| self.jaw_delta(k, p))
                        .collect()
                })
                .collect()
        } else {
            vec![vec![[0.0; 3]; part.vertex_count()]; N_PARAMS]
        }
    }
}
