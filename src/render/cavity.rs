//! How deep inside the mouth each vertex lies (0 = open air, 1 = deep in the cavity), computed
//! once on the CPU from the neutral mesh, so the face pass can darken the mouth's inside: little
//! light gets past the lips, and an open mouth should read as a dark opening.
//!
//! Skin: in a box around the mouth (the bite-plane origin is at the upper incisors, so the box is
//! the same for every speaker), a vertex is inside when the neutral skin seen from the front hides
//! it; the deeper behind the front surface, the darker. The outer mouth corners, though behind the
//! incisors, are seen from the front and stay lit. Teeth and tongue darken with depth behind the
//! incisors (z < 0), the tongue more steeply (it lies in the teeth's shadow).

use crate::model::{MeshSet, Part};

/// Mouth box in the bite-plane frame (mm): |x| below this …
const HALF_WIDTH: f32 = 36.0;
/// … y in this range …
const Y_RANGE: (f32, f32) = (-45.0, 25.0);
/// … and z above this (the back of the skull stays outside).
const Z_MIN: f32 = -120.0;
/// Grid step of the front-view depth buffer (mm).
const CELL: f32 = 1.0;

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The cavity factor of every vertex of `mesh`, parts in order (the renderer's vertex order).
pub fn cavity_factors(mesh: &MeshSet) -> Vec<f32> {
    let front = mesh.part("skin").map(FrontDepth::of);
    let mut out = Vec::new();
    for part in &mesh.parts {
        match part.name.as_str() {
            "skin" => {
                let front = front.as_ref().expect("the skin exists");
                out.extend(part.positions.iter().map(|&p| front.skin_cavity(p)));
            }
            "upper_teeth" | "lower_teeth" | "teeth" => {
                out.extend(part.positions.iter().map(|p| smoothstep(3.0, -35.0, p[2])));
            }
            // The tongue lies low and behind the teeth: in their shadow from its tip on.
            "tongue" => {
                out.extend(part.positions.iter().map(|p| smoothstep(5.0, -25.0, p[2])));
            }
            _ => out.extend(std::iter::repeat_n(0.0, part.vertex_count())),
        }
    }
    out
}

/// The largest z of the skin over a grid covering the mouth box, seen along -z.
struct FrontDepth {
    nx: usize,
    ny: usize,
    z: Vec<f32>,
}

impl FrontDepth {
    fn cell(&self, x: f32, y: f32) -> Option<usize> {
        let i = ((x + HALF_WIDTH) / CELL).floor();
        let j = ((y - Y_RANGE.0) / CELL).floor();
        if i < 0.0 || j < 0.0 || i as usize >= self.nx || j as usize >= self.ny {
            return None;
        }
        Some(j as usize * self.nx + i as usize)
    }

    fn of(skin: &Part) -> FrontDepth {
        let nx = (2.0 * HALF_WIDTH / CELL).ceil() as usize;
        let ny = ((Y_RANGE.1 - Y_RANGE.0) / CELL).ceil() as usize;
        let mut d = FrontDepth {
            nx,
            ny,
            z: vec![f32::NEG_INFINITY; nx * ny],
        };
        for t in skin.indices.chunks_exact(3) {
            let [a, b, c] = [0, 1, 2].map(|k| skin.positions[t[k] as usize]);
            let lo_x = a[0].min(b[0]).min(c[0]).max(-HALF_WIDTH);
            let hi_x = a[0].max(b[0]).max(c[0]).min(HALF_WIDTH - 1e-3);
            let lo_y = a[1].min(b[1]).min(c[1]).max(Y_RANGE.0);
            let hi_y = a[1].max(b[1]).max(c[1]).min(Y_RANGE.1 - 1e-3);
            if lo_x > hi_x || lo_y > hi_y {
                continue;
            }
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
            if area.abs() < 1e-9 {
                continue;
            }
            let (i0, i1) = (
                ((lo_x + HALF_WIDTH) / CELL).floor() as usize,
                ((hi_x + HALF_WIDTH) / CELL).floor() as usize,
            );
            let (j0, j1) = (
                ((lo_y - Y_RANGE.0) / CELL).floor() as usize,
                ((hi_y - Y_RANGE.0) / CELL).floor() as usize,
            );
            for j in j0..=j1.min(ny - 1) {
                for i in i0..=i1.min(nx - 1) {
                    let x = -HALF_WIDTH + (i as f32 + 0.5) * CELL;
                    let y = Y_RANGE.0 + (j as f32 + 0.5) * CELL;
                    let w1 = ((x - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (y - a[1])) / area;
                    let w2 = ((b[0] - a[0]) * (y - a[1]) - (x - a[0]) * (b[1] - a[1])) / area;
                    let w0 = 1.0 - w1 - w2;
                    if w0 < -1e-4 || w1 < -1e-4 || w2 < -1e-4 {
                        continue;
                    }
                    let z = w0 * a[2] + w1 * b[2] + w2 * c[2];
                    let cell = &mut d.z[j * nx + i];
                    *cell = cell.max(z);
                }
            }
        }
        d
    }

    fn skin_cavity(&self, p: [f32; 3]) -> f32 {
        let [x, y, z] = p;
        if z < Z_MIN {
            return 0.0;
        }
        let Some(cell) = self.cell(x, y) else {
            return 0.0;
        };
        let hidden = self.z[cell] - z;
        // Fade out towards the box's sides so no edge shows.
        let edge = smoothstep(HALF_WIDTH, HALF_WIDTH - 8.0, x.abs())
            * smoothstep(Y_RANGE.0, Y_RANGE.0 + 8.0, y)
            * smoothstep(Y_RANGE.1, Y_RANGE.1 - 8.0, y);
        smoothstep(2.0, 14.0, hidden) * edge
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_clone::test_clone_mesh;

    #[test]
    fn the_inside_of_the_mouth_is_dark_and_the_face_is_not() {
        let mesh = test_clone_mesh();
        let c = cavity_factors(&mesh);
        let skin = mesh.part("skin").unwrap();
        // The front of the face (near the bite-plane origin, facing forward) is open air.
        let (front, _) = skin
            .positions
            .iter()
            .enumerate()
            .filter(|(_, p)| p[1].abs() < 20.0 && p[0].abs() < 20.0)
            .max_by(|a, b| a.1[2].total_cmp(&b.1[2]))
            .unwrap();
        assert_eq!(c[front], 0.0);
        // The back of the skull is outside the mouth box.
        let back = skin.positions.iter().position(|p| p[2] < -170.0).unwrap();
        assert_eq!(c[back], 0.0);
        // The tongue's back is deep in the mouth; the incisors' front is not.
        let offset: usize = mesh
            .parts
            .iter()
            .take_while(|p| p.name != "tongue")
            .map(Part::vertex_count)
            .sum();
        let tongue = mesh.part("tongue").unwrap();
        let deepest = tongue
            .positions
            .iter()
            .enumerate()
            .min_by(|a, b| a.1[2].total_cmp(&b.1[2]))
            .unwrap()
            .0;
        assert!(c[offset + deepest] > 0.9);
    }
}
