//! Photos to shape-free textures: the session's pinhole camera, a perspective-correct software
//! depth buffer of each configuration, and the texels it sees, sampled bilinearly.

use super::*;

/// The camera as plain numbers: 3×4 pose rows and [fx, fy, cx, cy].
#[derive(Clone, Copy)]
pub(super) struct Pinhole {
    pub(super) pose: [[f64; 4]; 3],
    pub(super) k: [f64; 4],
    pub(super) size: (u32, u32),
}

impl Pinhole {
    pub(super) fn of(c: &CameraCalibration) -> Result<Pinhole, AppearanceError> {
        if c.intrinsics.len() != 4
            || c.pose.len() != 16
            || c.size.len() != 2
            || c.intrinsics[0] == 0.0
            || c.intrinsics[1] == 0.0
            || c.size[0] == 0
            || c.size[1] == 0
            || c.intrinsics.iter().chain(&c.pose).any(|v| !v.is_finite())
        {
            return Err(AppearanceError::Camera);
        }
        let mut pose = [[0.0; 4]; 3];
        for (r, row) in pose.iter_mut().enumerate() {
            row.copy_from_slice(&c.pose[4 * r..4 * r + 4]);
        }
        Ok(Pinhole {
            pose,
            k: [
                c.intrinsics[0],
                c.intrinsics[1],
                c.intrinsics[2],
                c.intrinsics[3],
            ],
            size: (c.size[0], c.size[1]),
        })
    }

    pub(super) fn camera_frame(&self, p: [f64; 3]) -> [f64; 3] {
        self.pose
            .map(|r| r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + r[3])
    }

    /// Pixel coordinates (continuous, pixel (0, 0) spans [0, 1]²) of a camera-frame point.
    pub(super) fn pixel(&self, c: [f64; 3]) -> [f64; 2] {
        [
            self.k[0] * c[0] / c[2] + self.k[2],
            self.k[1] * c[1] / c[2] + self.k[3],
        ]
    }
}

/// Nearest depth per pixel (camera z, mm; +∞ where nothing was drawn), sampled at pixel
/// centres, perspective-correct.
pub(super) struct DepthBuffer {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) depth: Vec<f32>,
}

/// Nearest plane in front of the camera (mm); triangles reaching closer are skipped.
pub(super) const NEAR_MM: f64 = 1.0;

impl DepthBuffer {
    pub(super) fn new(width: usize, height: usize) -> DepthBuffer {
        DepthBuffer {
            width,
            height,
            depth: vec![f32::INFINITY; width * height],
        }
    }

    /// Draws triangles given camera-frame vertices.
    pub(super) fn draw(&mut self, cam: &Pinhole, verts: &[[f64; 3]], indices: &[u32]) {
        // (x, y) pixel coordinates and 1/z per vertex.
        let proj: Vec<[f64; 3]> = verts
            .iter()
            .map(|&c| {
                let p = cam.pixel(c);
                [p[0], p[1], 1.0 / c[2]]
            })
            .collect();
        for tri in indices.chunks_exact(3) {
            let t = [tri[0] as usize, tri[1] as usize, tri[2] as usize];
            if t.iter().any(|&i| i >= verts.len() || verts[i][2] < NEAR_MM) {
                continue;
            }
            let [a, b, c] = t.map(|i| proj[i]);
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            if area.abs() < 1e-12 || !area.is_finite() {
                continue;
            }
            // Pixel centres at j + ½: column j is covered when j + ½ ∈ [min, max].
            let lo_x = (a[0].min(b[0]).min(c[0]) - 0.5).ceil().max(0.0);
            let hi_x = (a[0].max(b[0]).max(c[0]) - 0.5)
                .floor()
                .min(self.width as f64 - 1.0);
            let lo_y = (a[1].min(b[1]).min(c[1]) - 0.5).ceil().max(0.0);
            let hi_y = (a[1].max(b[1]).max(c[1]) - 0.5)
                .floor()
                .min(self.height as f64 - 1.0);
            if hi_x < lo_x || hi_y < lo_y {
                continue;
            }
            for row in lo_y as usize..=hi_y as usize {
                let py = row as f64 + 0.5;
                for col in lo_x as usize..=hi_x as usize {
                    let px = col as f64 + 0.5;
                    let w0 = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) / area;
                    let w1 = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9 {
                        continue;
                    }
                    let z = (1.0 / (w0 * a[2] + w1 * b[2] + w2 * c[2])) as f32;
                    let k = row * self.width + col;
                    if z < self.depth[k] {
                        self.depth[k] = z;
                    }
                }
            }
        }
    }

    /// Whether every pixel within `radius` pixels of `p` is covered, at a depth within `tol` mm
    /// of `depth`.
    pub(super) fn smooth_around(&self, p: [f64; 2], radius: i64, depth: f64, tol: f64) -> bool {
        let (cx, cy) = (p[0].floor() as i64, p[1].floor() as i64);
        for r in cy - radius..=cy + radius {
            for c in cx - radius..=cx + radius {
                if r < 0 || c < 0 || r >= self.height as i64 || c >= self.width as i64 {
                    return false;
                }
                let d = self.depth[r as usize * self.width + c as usize] as f64;
                if !d.is_finite() || (d - depth).abs() > tol {
                    return false;
                }
            }
        }
        true
    }

    /// The nearest depth over the 2×2 pixel centres around continuous pixel coordinate `p`
    /// (the bilinear footprint); `None` when the footprint leaves the buffer.
    pub(super) fn footprint_min(&self, p: [f64; 2]) -> Option<f32> {
        let (x, y) = (p[0] - 0.5, p[1] - 0.5);
        if !(x >= 0.0 && y >= 0.0 && x <= (self.width - 1) as f64 && y <= (self.height - 1) as f64)
        {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let d = |c: usize, r: usize| self.depth[r * self.width + c];
        Some(d(x0, y0).min(d(x1, y0)).min(d(x0, y1)).min(d(x1, y1)))
    }
}

/// Bilinear sample of an image's RGB at continuous pixel coordinates (pixel centres at j + ½),
/// clamped at the borders.
pub(super) fn bilinear(img: &RgbaImage, p: [f64; 2]) -> [f32; 3] {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let x = (p[0] - 0.5).clamp(0.0, (w - 1) as f64);
    let y = (p[1] - 0.5).clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let raw = img.as_raw();
    let px = |c: usize, r: usize, ch: usize| raw[4 * (r * w + c) + ch] as f32;
    [0, 1, 2].map(|ch| {
        let top = px(x0, y0, ch) * (1.0 - fx) + px(x1, y0, ch) * fx;
        let bottom = px(x0, y1, ch) * (1.0 - fx) + px(x1, y1, ch) * fx;
        top * (1.0 - fy) + bottom * fy
    })
}

/// How close (8-bit levels, per channel) to the backdrop's colour a texel must be to be taken for
/// the backdrop.
pub const BACKDROP_LEVELS: f32 = 12.0;

/// The photo's backdrop: the per-channel median of its border pixels (the head is framed inside
/// the picture).
fn backdrop_colour(img: &RgbaImage) -> [f32; 3] {
    let (w, h) = img.dimensions();
    let mut border: Vec<[u8; 3]> = Vec::new();
    for x in 0..w {
        for y in [0, h - 1] {
            let p = img.get_pixel(x, y);
            border.push([p[0], p[1], p[2]]);
        }
    }
    for y in 0..h {
        for x in [0, w - 1] {
            let p = img.get_pixel(x, y);
            border.push([p[0], p[1], p[2]]);
        }
    }
    [0, 1, 2].map(|ch| {
        let mut v: Vec<u8> = border.iter().map(|p| p[ch]).collect();
        v.sort_unstable();
        v[v.len() / 2] as f32
    })
}

/// One configuration's shape-free texture, unfilled: hidden texels are black and flagged.
///
/// With a camera, each texel's point on `config.skin_positions` is projected into the photo;
/// without, the image is itself a shape-free texture and is resampled to `size` (every texel
/// inside the UV islands visible). `map` is [`texel_map`] of the skin at `size`.
pub fn shape_free_texture(
    skin: &Part,
    occluders: &[(&[u32], usize)],
    config: &ConfigurationImage,
    camera: Option<&CameraCalibration>,
    map: &[Option<(u32, [f32; 3])>],
    size: usize,
) -> Result<ShapeFree, AppearanceError> {
    let mut rgb = vec![[0.0f32; 3]; size * size];
    let mut visible = vec![false; size * size];
    let img = config.image;
    if img.width() == 0 || img.height() == 0 {
        return Err(AppearanceError::EmptyImage {
            label: config.label.to_string(),
        });
    }
    let Some(camera) = camera else {
        let (w, h) = (img.width() as f64, img.height() as f64);
        for (k, m) in map.iter().enumerate() {
            if m.is_some() {
                let (col, row) = (k % size, k / size);
                let uv = [
                    (col as f64 + 0.5) / size as f64,
                    (row as f64 + 0.5) / size as f64,
                ];
                rgb[k] = bilinear(img, [uv[0] * w, uv[1] * h]);
                visible[k] = true;
            }
        }
        let oblique = vec![false; visible.len()];
        return Ok(ShapeFree {
            rgb,
            visible,
            oblique,
        });
    };
    let cam = Pinhole::of(camera)?;
    if img.dimensions() != cam.size {
        return Err(AppearanceError::ImageSize {
            label: config.label.to_string(),
            got: img.dimensions(),
            expected: cam.size,
        });
    }
    let skin_cam: Vec<[f64; 3]> = config
        .skin_positions
        .iter()
        .map(|&p| cam.camera_frame(p))
        .collect();
    let mut zbuf = DepthBuffer::new(cam.size.0 as usize, cam.size.1 as usize);
    zbuf.draw(&cam, &skin_cam, &skin.indices);
    for ((indices, _part), positions) in occluders.iter().zip(&config.other_positions) {
        let verts: Vec<[f64; 3]> = positions.iter().map(|&p| cam.camera_frame(p)).collect();
        zbuf.draw(&cam, &verts, indices);
    }
    // Outward normals (counter-clockwise triangles) in the camera frame.
    let normals: Vec<DVec3> = skin
        .indices
        .chunks_exact(3)
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| DVec3::from(skin_cam[i as usize]));
            (b - a).cross(c - a)
        })
        .collect();
    let pixel_angle = 1.0 / cam.k[0].abs().min(cam.k[1].abs());
    // Seen texels towards the silhouette, with their cosine.
    let mut oblique: Vec<usize> = Vec::new();
    for (k, m) in map.iter().enumerate() {
        let Some((t, w)) = *m else { continue };
        let tri = &skin.indices[3 * t as usize..3 * t as usize + 3];
        let mut c = [0.0; 3];
        for (j, &v) in tri.iter().enumerate() {
            let q = skin_cam[v as usize];
            for d in 0..3 {
                c[d] += w[j] as f64 * q[d];
            }
        }
        if c[2] < NEAR_MM {
            continue;
        }
        let n = normals[t as usize];
        let cv = DVec3::from(c);
        // Cosine between the normal and the direction towards the camera (at the origin).
        let dist = cv.length();
        let cos = -n.dot(cv) / (n.length() * dist);
        // Grazing texels are smeared over a pixel and mix with whatever lies beside them.
        if cos.is_nan() || cos < MIN_COS {
            continue;
        }
        let p = cam.pixel(c);
        let Some(front) = zbuf.footprint_min(p) else {
            continue;
        };
        // A pixel spans `dist·pixel_angle` mm across the line of sight; on a surface tilted by
        // θ that is tan θ of depth per pixel: allow two pixels of it.
        let slope = (1.0 - cos * cos).max(0.0).sqrt() / cos.max(0.1);
        let tol = DEPTH_TOLERANCE_MM + 2.0 * dist * pixel_angle * slope;
        if c[2] > front as f64 + tol {
            continue;
        }
        // Near a silhouette or an occluding edge the photo's pixels mix this surface with the
        // background or another surface (antialiasing, blur): keep only texels whose pixels
        // within EDGE_PIXELS all show this surface's neighbourhood.
        if !zbuf.smooth_around(p, EDGE_PIXELS, c[2], EDGE_DEPTH_MM + 2.0 * tol) {
            continue;
        }
        rgb[k] = bilinear(img, p);
        visible[k] = true;
        if cos < SILHOUETTE_COS {
            oblique.push(k);
        }
    }
    // Towards the silhouette, a matched surface a millimetre off the true one (where no marker
    // holds it: the neck, behind the jaw) projects onto the photo's background or onto a
    // shadowed fold beside it: such texels, far darker or brighter than the skin seen, are left
    // to the fill like those no photo saw.
    let mut seen: Vec<f32> = (0..rgb.len())
        .filter(|&k| visible[k])
        .map(|k| luminance(&rgb[k]))
        .collect();
    if !seen.is_empty() {
        seen.sort_by(f32::total_cmp);
        let median = seen[seen.len() / 2];
        for &k in &oblique {
            let l = luminance(&rgb[k]);
            if l < SEED_LUMINANCE.0 * median || l > SEED_LUMINANCE.1 * median {
                visible[k] = false;
                rgb[k] = [0.0; 3];
            }
        }
        // Anywhere, a dark texel of the backdrop's colour is the backdrop seen past an edge of
        // the skin (the neck's cut, matched a little low), not skin.
        let backdrop = backdrop_colour(img);
        for k in 0..rgb.len() {
            if visible[k]
                && luminance(&rgb[k]) < SEED_LUMINANCE.0 * median
                && (0..3).all(|ch| (rgb[k][ch] - backdrop[ch]).abs() <= BACKDROP_LEVELS)
            {
                visible[k] = false;
                rgb[k] = [0.0; 3];
            }
        }
    }
    let mut is_oblique = vec![false; visible.len()];
    for &k in &oblique {
        is_oblique[k] = visible[k];
    }
    Ok(ShapeFree {
        rgb,
        visible,
        oblique: is_oblique,
    })
}

/// How far (mm) from the neck's cut a texel's point must be for a photo's colour of it to be
/// trusted. The matched neck's lower border lies a few millimetres from the true one (no marker
/// holds it along the neck), so near it a photo's pixel mixes the skin with the backdrop.
pub const NECK_CUT_MM: f64 = 4.0;

/// The texels whose point on the skin lies within `within_mm` of the neck's cut: the loop of the
/// skin's open border ([`crate::render::deform::open_edges`], UV seams welded) that lies lowest.
pub fn near_neck_cut(
    positions: &[[f32; 3]],
    indices: &[u32],
    map: &[Option<(u32, [f32; 3])>],
    within_mm: f64,
) -> Vec<bool> {
    let edges = crate::render::deform::open_edges(
        positions,
        indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]),
    );
    // The border's loops: connected pieces of its edges.
    let loop_of = crate::model::mesh::components(
        positions.len(),
        edges.iter().map(|&(a, b)| (a as usize, b as usize)),
    );
    let at = |v: u32| DVec3::from(positions[v as usize].map(f64::from));
    // Per loop: the sum of its edges' midpoint heights and their count.
    let mut height: std::collections::BTreeMap<u32, (f64, usize)> = Default::default();
    for &(a, b) in &edges {
        let e = height.entry(loop_of[a as usize] as u32).or_default();
        e.0 += 0.5 * (at(a).y + at(b).y);
        e.1 += 1;
    }
    let Some(cut) = height
        .iter()
        .min_by(|x, y| (x.1 .0 / x.1 .1 as f64).total_cmp(&(y.1 .0 / y.1 .1 as f64)))
        .map(|(&r, _)| r)
    else {
        return vec![false; map.len()];
    };
    let segments: Vec<(DVec3, DVec3)> = edges
        .iter()
        .filter(|&&(a, _)| loop_of[a as usize] as u32 == cut)
        .map(|&(a, b)| (at(a), at(b)))
        .collect();
    let (lowest, highest) = segments
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (a, b)| {
            (lo.min(a.y).min(b.y), hi.max(a.y).max(b.y))
        });
    let near = |p: DVec3| {
        segments.iter().any(|&(a, b)| {
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
            (a + t * ab).distance_squared(p) < within_mm * within_mm
        })
    };
    map.iter()
        .map(|m| {
            let Some((t, w)) = *m else { return false };
            let tri = &indices[3 * t as usize..3 * t as usize + 3];
            let p: DVec3 = tri.iter().zip(w).map(|(&v, w)| w as f64 * at(v)).sum();
            p.y < highest + within_mm && p.y > lowest - within_mm && near(p)
        })
        .collect()
}
