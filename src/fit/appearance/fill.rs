//! Colour for the texels no photo saw: the seen skin nearest on the surface, then push-pull for
//! whatever lies outside the UV islands.

/// Seen texels whose luminance is within these fractions of the seen skin's median seed the
/// colour of the unseen ones.
pub const SEED_LUMINANCE: (f32, f32) = (0.5, 1.5);

/// Rec. 709 luminance of an RGB texel (the channels' scale, here 0–255).
pub fn luminance(v: &[f32; 3]) -> f32 {
    0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2]
}

/// Gives every texel inside the UV islands that `known` lacks the colour of the seen skin
/// nearest to its point on the surface: seen texels are binned into 4 mm cells of 3D space, the
/// cell colours spread to all cells (breadth-first, then smoothed), and each unseen texel takes
/// the trilinear interpolation at its 3D point. Marks them known.
pub fn fill_on_surface(
    values: &mut [[f32; 3]],
    known: &mut [bool],
    map: &[Option<(u32, [f32; 3])>],
    positions: &[[f64; 3]],
    indices: &[u32],
) {
    const CELL: f64 = 4.0;
    let point = |k: usize| -> Option<[f64; 3]> {
        let (t, w) = map[k]?;
        let tri = indices.get(3 * t as usize..3 * t as usize + 3)?;
        let mut p = [0.0; 3];
        for (j, &v) in tri.iter().enumerate() {
            let q = positions.get(v as usize)?;
            for d in 0..3 {
                p[d] += w[j] as f64 * q[d];
            }
        }
        Some(p)
    };
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for q in positions {
        for d in 0..3 {
            lo[d] = lo[d].min(q[d]);
            hi[d] = hi[d].max(q[d]);
        }
    }
    if !(lo[0].is_finite() && hi[0].is_finite()) {
        return;
    }
    let dims: [usize; 3] = [0, 1, 2].map(|d| ((hi[d] - lo[d]) / CELL).ceil() as usize + 2);
    let n = dims[0] * dims[1] * dims[2];
    let id = |c: [usize; 3]| (c[0] * dims[1] + c[1]) * dims[2] + c[2];
    let cell_of =
        |p: [f64; 3]| [0, 1, 2].map(|d| (((p[d] - lo[d]) / CELL) as usize).min(dims[d] - 1));
    // Seeds are the seen texels of ordinary skin brightness: a shadowed fold or a background
    // pixel at a silhouette, spread over everything no photo saw, would paint a dark band.
    let mut seen_lum: Vec<f32> = (0..values.len())
        .filter(|&k| known[k])
        .map(|k| luminance(&values[k]))
        .collect();
    seen_lum.sort_by(f32::total_cmp);
    let median = seen_lum.get(seen_lum.len() / 2).copied().unwrap_or(0.0);
    let ordinary = |v: &[f32; 3]| {
        let l = luminance(v);
        l >= SEED_LUMINANCE.0 * median && l <= SEED_LUMINANCE.1 * median
    };
    let mut sum = vec![[0.0f64; 3]; n];
    let mut count = vec![0u32; n];
    for k in 0..values.len() {
        if known[k] && ordinary(&values[k]) {
            if let Some(p) = point(k) {
                let c = id(cell_of(p));
                for ch in 0..3 {
                    sum[c][ch] += values[k][ch] as f64;
                }
                count[c] += 1;
            }
        }
    }
    let mut colour: Vec<Option<[f64; 3]>> = (0..n)
        .map(|c| (count[c] > 0).then(|| sum[c].map(|v| v / count[c] as f64)))
        .collect();
    let seeded: Vec<bool> = colour.iter().map(Option::is_some).collect();
    let mut queue: std::collections::VecDeque<usize> = (0..n).filter(|&c| seeded[c]).collect();
    if queue.is_empty() {
        return;
    }
    let neighbours = |c: usize| {
        let (x, y, z) = (
            c / (dims[1] * dims[2]),
            (c / dims[2]) % dims[1],
            c % dims[2],
        );
        let mut out = Vec::with_capacity(6);
        if x > 0 {
            out.push(id([x - 1, y, z]));
        }
        if x + 1 < dims[0] {
            out.push(id([x + 1, y, z]));
        }
        if y > 0 {
            out.push(id([x, y - 1, z]));
        }
        if y + 1 < dims[1] {
            out.push(id([x, y + 1, z]));
        }
        if z > 0 {
            out.push(id([x, y, z - 1]));
        }
        if z + 1 < dims[2] {
            out.push(id([x, y, z + 1]));
        }
        out
    };
    while let Some(c) = queue.pop_front() {
        let v = colour[c];
        for m in neighbours(c) {
            if colour[m].is_none() {
                colour[m] = v;
                queue.push_back(m);
            }
        }
    }
    // Smooth the spread colours (seeded cells stay), so that the fill has no blocks or streaks.
    let mut field: Vec<[f64; 3]> = colour.iter().map(|c| c.unwrap_or([0.0; 3])).collect();
    for _ in 0..12 {
        let prev = field.clone();
        for c in 0..n {
            if seeded[c] {
                continue;
            }
            let nb = neighbours(c);
            let mut acc = prev[c];
            for &m in &nb {
                for ch in 0..3 {
                    acc[ch] += prev[m][ch];
                }
            }
            field[c] = acc.map(|v| v / (nb.len() + 1) as f64);
        }
    }
    let sample = |p: [f64; 3]| -> [f32; 3] {
        let f: [f64; 3] =
            [0, 1, 2].map(|d| ((p[d] - lo[d]) / CELL - 0.5).clamp(0.0, (dims[d] - 1) as f64));
        let i0: [usize; 3] = [0, 1, 2].map(|d| (f[d].floor() as usize).min(dims[d] - 1));
        let i1: [usize; 3] = [0, 1, 2].map(|d| (i0[d] + 1).min(dims[d] - 1));
        let t: [f64; 3] = [0, 1, 2].map(|d| f[d] - i0[d] as f64);
        let mut out = [0.0f64; 3];
        for corner in 0..8 {
            let pick = |d: usize| (corner >> d) & 1 == 1;
            let c = [0, 1, 2].map(|d| if pick(d) { i1[d] } else { i0[d] });
            let w: f64 = (0..3)
                .map(|d| if pick(d) { t[d] } else { 1.0 - t[d] })
                .product();
            for ch in 0..3 {
                out[ch] += w * field[id(c)][ch];
            }
        }
        out.map(|v| v as f32)
    };
    for k in 0..values.len() {
        if !known[k] {
            if let Some(p) = point(k) {
                values[k] = sample(p);
                known[k] = true;
            }
        }
    }
}

/// Fills the texels where `known` is false by push-pull (a pyramid of weighted means, pulled
/// back with bilinear interpolation), leaving the known ones untouched. Nothing happens when no
/// texel is known.
pub fn push_pull(values: &mut [[f32; 3]], known: &[bool], size: usize) {
    // Level 0: premultiplied values and weights.
    let mut levels: Vec<(usize, Vec<[f32; 3]>, Vec<f32>)> = Vec::new();
    let w0: Vec<f32> = known.iter().map(|&k| if k { 1.0 } else { 0.0 }).collect();
    let v0: Vec<[f32; 3]> = values
        .iter()
        .zip(&w0)
        .map(|(v, &w)| v.map(|c| c * w))
        .collect();
    if !w0.iter().any(|&w| w > 0.0) {
        return;
    }
    levels.push((size, v0, w0));
    while levels.last().map(|l| l.0).unwrap_or(1) > 1 {
        let (s, v, w) = levels.last().unwrap();
        let s = *s;
        let n = s.div_ceil(2);
        let mut nv = vec![[0.0f32; 3]; n * n];
        let mut nw = vec![0.0f32; n * n];
        for r in 0..s {
            for c in 0..s {
                let k = (r / 2) * n + c / 2;
                let wk = w[r * s + c];
                nw[k] += wk;
                for ch in 0..3 {
                    nv[k][ch] += v[r * s + c][ch];
                }
            }
        }
        // Renormalise so that a fully known coarse texel has weight 1 (premultiplied values).
        for (val, wt) in nv.iter_mut().zip(nw.iter_mut()) {
            if *wt > 1.0 {
                let f = 1.0 / *wt;
                *val = val.map(|x| x * f);
                *wt = 1.0;
            }
        }
        levels.push((n, nv, nw));
    }
    // Pull: each level's colour = own (premultiplied) + (1 − weight) · the coarser colour.
    let mut coarse: Vec<[f32; 3]> = {
        let (_, v, w) = levels.last().unwrap();
        vec![v[0].map(|x| x / w[0].max(1e-12))]
    };
    for l in (0..levels.len() - 1).rev() {
        let (s, v, w) = &levels[l];
        let s = *s;
        let cs = levels[l + 1].0;
        let mut out = vec![[0.0f32; 3]; s * s];
        for r in 0..s {
            for c in 0..s {
                let k = r * s + c;
                let up = sample_coarse(&coarse, cs, c, r);
                // Weights are at most 1 after renormalisation: v is w·colour.
                out[k] = [0, 1, 2].map(|ch| v[k][ch] + (1.0 - w[k].min(1.0)) * up[ch]);
            }
        }
        coarse = out;
    }
    for (k, v) in values.iter_mut().enumerate() {
        if !known[k] {
            *v = coarse[k];
        }
    }
}

/// Bilinear sample of a coarser level (side `cs`) at fine texel (c, r): the coarse texel j
/// covers fine texels 2j and 2j + 1, centre at fine coordinate 2j + ½.
fn sample_coarse(coarse: &[[f32; 3]], cs: usize, c: usize, r: usize) -> [f32; 3] {
    let x = ((c as f32 - 0.5) / 2.0).clamp(0.0, (cs - 1) as f32);
    let y = ((r as f32 - 0.5) / 2.0).clamp(0.0, (cs - 1) as f32);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(cs - 1), (y0 + 1).min(cs - 1));
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let p = |i: usize, j: usize| coarse[j * cs + i];
    [0, 1, 2].map(|ch| {
        (p(x0, y0)[ch] * (1.0 - fx) + p(x1, y0)[ch] * fx) * (1.0 - fy)
            + (p(x0, y1)[ch] * (1.0 - fx) + p(x1, y1)[ch] * fx) * fy
    })
}

/// How much the skin around each vertex is stretched or compressed in `positions` against
/// `neutral` (the same mesh): the largest relative change of length of its edges. Rigid motion,
/// of the head or of the jaw's skin carried along, changes no length.
pub fn vertex_strain(neutral: &[[f64; 3]], positions: &[[f64; 3]], indices: &[u32]) -> Vec<f64> {
    let mut strain = vec![0.0f64; neutral.len()];
    let len = |p: &[[f64; 3]], a: usize, b: usize| {
        ((p[a][0] - p[b][0]).powi(2) + (p[a][1] - p[b][1]).powi(2) + (p[a][2] - p[b][2]).powi(2))
            .sqrt()
    };
    for t in indices.chunks_exact(3) {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let (a, b) = (a as usize, b as usize);
            let rest = len(neutral, a, b);
            if rest <= 1e-9 {
                continue;
            }
            let s = (len(positions, a, b) / rest - 1.0).abs();
            strain[a] = strain[a].max(s);
            strain[b] = strain[b].max(s);
        }
    }
    strain
}

/// How much the skin around each vertex is compressed in `positions` against `neutral` (the same
/// mesh): one minus the ratio of the areas of its triangles, 0 where it keeps or gains area.
pub fn vertex_compression(
    neutral: &[[f64; 3]],
    positions: &[[f64; 3]],
    indices: &[u32],
) -> Vec<f64> {
    // Twice the triangle's area.
    let area = |p: &[[f64; 3]], t: &[u32]| {
        let [a, b, c] = [t[0], t[1], t[2]].map(|i| glam::DVec3::from(p[i as usize]));
        (b - a).cross(c - a).length()
    };
    let mut sums = vec![[0.0f64; 2]; neutral.len()];
    for t in indices.chunks_exact(3) {
        let (a0, a1) = (area(neutral, t), area(positions, t));
        for &i in t {
            sums[i as usize][0] += a0;
            sums[i as usize][1] += a1;
        }
    }
    sums.iter()
        .map(|[a0, a1]| {
            if *a0 > 0.0 {
                (1.0 - a1 / a0).max(0.0)
            } else {
                0.0
            }
        })
        .collect()
}
