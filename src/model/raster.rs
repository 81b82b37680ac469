//! A tiny CPU orthographic z-buffer: which surface is seen first along −z (a front view) or
//! along any axis after rotating the points. Used to pick feature points by visibility (the eye
//! openings) and to draw quick geometric previews before the GPU renderer exists; and the same
//! rasterisation in UV space ([`uv_position_map`]), to paint shape-free textures by anatomy.

use super::mesh::Part;

/// The nearest surface per pixel: depth (larger = nearer the viewer) and (part, triangle).
pub struct ZBuffer {
    pub width: usize,
    pub height: usize,
    /// World x, y of pixel (0, 0)'s centre and the pixel size (mm); y grows upwards in the world,
    /// downwards in rows.
    pub origin: [f32; 2],
    pub pixel_mm: f32,
    pub depth: Vec<f32>,
    pub hit: Vec<Option<(usize, u32)>>,
}

impl ZBuffer {
    /// An empty buffer covering x ∈ [x0, x0 + width·pixel), y ∈ (ytop − height·pixel, ytop].
    pub fn new(width: usize, height: usize, x0: f32, ytop: f32, pixel_mm: f32) -> ZBuffer {
        ZBuffer {
            width,
            height,
            origin: [x0, ytop],
            pixel_mm,
            depth: vec![f32::NEG_INFINITY; width * height],
            hit: vec![None; width * height],
        }
    }

    /// World (x, y) of a pixel centre.
    pub fn world(&self, col: usize, row: usize) -> [f32; 2] {
        [
            self.origin[0] + (col as f32 + 0.5) * self.pixel_mm,
            self.origin[1] - (row as f32 + 0.5) * self.pixel_mm,
        ]
    }

    /// Draws a triangle list (positions already in view space: x right, y up, z towards the
    /// viewer), tagging its pixels with `part` and the triangle index.
    pub fn draw(&mut self, part: usize, positions: &[[f32; 3]], indices: &[u32]) {
        let to_px = |p: [f32; 3]| {
            [
                (p[0] - self.origin[0]) / self.pixel_mm - 0.5,
                (self.origin[1] - p[1]) / self.pixel_mm - 0.5,
                p[2],
            ]
        };
        for (t, tri) in indices.chunks_exact(3).enumerate() {
            let a = to_px(positions[tri[0] as usize]);
            let b = to_px(positions[tri[1] as usize]);
            let c = to_px(positions[tri[2] as usize]);
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            if area.abs() < 1e-12 {
                continue;
            }
            let lo_x = a[0].min(b[0]).min(c[0]).floor().max(0.0) as usize;
            let hi_x = (a[0].max(b[0]).max(c[0]).ceil() as isize).min(self.width as isize - 1);
            let lo_y = a[1].min(b[1]).min(c[1]).floor().max(0.0) as usize;
            let hi_y = (a[1].max(b[1]).max(c[1]).ceil() as isize).min(self.height as isize - 1);
            if hi_x < 0 || hi_y < 0 {
                continue;
            }
            for row in lo_y..=hi_y as usize {
                for col in lo_x..=hi_x as usize {
                    let (px, py) = (col as f32, row as f32);
                    let w0 = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) / area;
                    let w1 = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                        continue;
                    }
                    let z = w0 * a[2] + w1 * b[2] + w2 * c[2];
                    let k = row * self.width + col;
                    if z > self.depth[k] {
                        self.depth[k] = z;
                        self.hit[k] = Some((part, t as u32));
                    }
                }
            }
        }
    }
}

/// Where each texel of a part's UV space lies: (triangle, barycentric weights), or `None`
/// outside the UV islands. Row 0 is v = 0 (glTF's top-left origin), texel centres at
/// `(col + ½)/size`.
pub fn texel_map(part: &Part, size: usize) -> Vec<Option<(u32, [f32; 3])>> {
    let mut out = vec![None; size * size];
    // The best (least negative) barycentric weight so far, so that the tolerance band around a
    // triangle never overwrites a texel that lies properly inside its neighbour.
    let mut best = vec![f32::NEG_INFINITY; size * size];
    let s = size as f32;
    for (t, tri) in part.indices.chunks_exact(3).enumerate() {
        let idx = [tri[0] as usize, tri[1] as usize, tri[2] as usize];
        let uv = idx.map(|i| [part.uvs[i][0] * s - 0.5, part.uvs[i][1] * s - 0.5]);
        let area = (uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1])
            - (uv[1][1] - uv[0][1]) * (uv[2][0] - uv[0][0]);
        if area.abs() < 1e-12 || !area.is_finite() {
            continue;
        }
        let fold =
            |f: fn(f32, f32) -> f32, init: f32, k: usize| uv.iter().map(|q| q[k]).fold(init, f);
        let lo_x = fold(f32::min, f32::MAX, 0).floor().max(0.0) as usize;
        let lo_y = fold(f32::min, f32::MAX, 1).floor().max(0.0) as usize;
        let hi_x = fold(f32::max, f32::MIN, 0).ceil();
        let hi_y = fold(f32::max, f32::MIN, 1).ceil();
        if hi_x < 0.0 || hi_y < 0.0 {
            continue;
        }
        let hi_x = (hi_x as usize).min(size - 1);
        let hi_y = (hi_y as usize).min(size - 1);
        for row in lo_y..=hi_y {
            for col in lo_x..=hi_x {
                let (x, y) = (col as f32, row as f32);
                let w0 = ((uv[1][0] - x) * (uv[2][1] - y) - (uv[1][1] - y) * (uv[2][0] - x)) / area;
                let w1 = ((uv[2][0] - x) * (uv[0][1] - y) - (uv[2][1] - y) * (uv[0][0] - x)) / area;
                let w2 = 1.0 - w0 - w1;
                let m = w0.min(w1).min(w2);
                // A small tolerance closes hairline cracks between neighbouring triangles.
                let k = row * size + col;
                if m < -1e-3 || m <= best[k] {
                    continue;
                }
                best[k] = m;
                out[k] = Some((t as u32, [w0, w1, w2]));
            }
        }
    }
    out
}

/// For each texel of a `size`² texture (row 0 at v = 0, glTF's top-left origin), the part's
/// position (mm) interpolated over the triangle covering it in UV space ([`texel_map`]); `None`
/// outside the UV islands. This is how shape-free textures are painted by anatomy: a texel knows
/// where on the neutral face it lies.
pub fn uv_position_map(part: &Part, size: usize) -> Vec<Option<[f32; 3]>> {
    texel_map(part, size)
        .into_iter()
        .map(|hit| {
            hit.map(|(t, w)| {
                let tri = &part.indices[3 * t as usize..3 * t as usize + 3];
                let p = [0, 1, 2].map(|k| part.positions[tri[k] as usize]);
                [0, 1, 2].map(|c| w[0] * p[0][c] + w[1] * p[1][c] + w[2] * p[2][c])
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearer_triangle_wins() {
        let mut zb = ZBuffer::new(10, 10, 0.0, 10.0, 1.0);
        let far = [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]];
        let near = [[0.0, 0.0, 1.0], [5.0, 0.0, 1.0], [0.0, 5.0, 1.0]];
        zb.draw(0, &far, &[0, 1, 2]);
        zb.draw(1, &near, &[0, 1, 2]);
        // Pixel (1, 8) is at world (1.5, 1.5): inside both, the near one wins.
        assert_eq!(zb.hit[8 * 10 + 1], Some((1, 0)));
        // World (6.5, 2.5) is only in the far triangle.
        assert_eq!(zb.hit[7 * 10 + 6], Some((0, 0)));
        // World (9.5, 9.5) is in neither.
        assert_eq!(zb.hit[9], None);
    }

    #[test]
    fn uv_map_interpolates_positions() {
        let part = Part {
            name: "skin".into(),
            positions: vec![[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]],
            uvs: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
            indices: vec![0, 1, 2],
            ..Default::default()
        };
        let map = uv_position_map(&part, 4);
        // Texel (col 0, row 0) centre is uv (0.125, 0.125) → position (1.25, 1.25, 0).
        let p = map[0].unwrap();
        assert!(
            (p[0] - 1.25).abs() < 1e-4 && (p[1] - 1.25).abs() < 1e-4,
            "{p:?}"
        );
        // Texel (3, 3) at uv (0.875, 0.875) is outside the triangle.
        assert!(map[15].is_none());
    }
}
