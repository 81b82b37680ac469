//! A reader for the Wavefront OBJ subset MakeHuman's `base.obj` uses: `v`, `vt` and `f v/vt`
//! polygons (quads in hm08); groups, smoothing and materials are ignored (the vertex groups come
//! from `basemesh_vertex_groups.json`).

use super::ImportError;

/// Positions in the file's unit (MakeHuman decimetres), UVs, and polygons as (vertex, uv) pairs.
#[derive(Debug, Default)]
pub struct Obj {
    pub positions: Vec<[f64; 3]>,
    pub uvs: Vec<[f64; 2]>,
    /// Each face: its corners as (position index, uv index), 0-based.
    pub faces: Vec<Vec<(u32, u32)>>,
}

/// Parses OBJ text; `name` only names the source in errors.
pub fn parse_obj(text: &str, name: &str) -> Result<Obj, ImportError> {
    let mut obj = Obj::default();
    let bad = |line: usize, what: String| ImportError::Parse {
        file: name.to_string(),
        line,
        what,
    };
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let mut it = raw.split_whitespace();
        match it.next() {
            Some("v") => {
                let v = floats::<3>(&mut it)
                    .ok_or_else(|| bad(line, format!("expected `v x y z`, found `{raw}`")))?;
                obj.positions.push(v);
            }
            Some("vt") => {
                let v = floats::<2>(&mut it)
                    .ok_or_else(|| bad(line, format!("expected `vt u v`, found `{raw}`")))?;
                obj.uvs.push(v);
            }
            Some("f") => {
                let mut corners = Vec::new();
                for c in it {
                    let mut parts = c.split('/');
                    let v = parts.next().and_then(|s| s.parse::<u32>().ok());
                    let t = parts.next().and_then(|s| s.parse::<u32>().ok());
                    match (v, t) {
                        (Some(v), Some(t)) if v >= 1 && t >= 1 => corners.push((v - 1, t - 1)),
                        _ => {
                            return Err(bad(
                                line,
                                format!("expected face corners `v/vt`, found `{c}`"),
                            ))
                        }
                    }
                }
                if corners.len() < 3 {
                    return Err(bad(line, "a face needs at least 3 corners".to_string()));
                }
                obj.faces.push(corners);
            }
            _ => {}
        }
    }
    for (k, f) in obj.faces.iter().enumerate() {
        for &(v, t) in f {
            if v as usize >= obj.positions.len() || t as usize >= obj.uvs.len() {
                return Err(ImportError::Parse {
                    file: name.to_string(),
                    line: 0,
                    what: format!(
                        "face {k} refers to vertex {} / uv {} beyond the {} vertices / {} uvs",
                        v + 1,
                        t + 1,
                        obj.positions.len(),
                        obj.uvs.len()
                    ),
                });
            }
        }
    }
    Ok(obj)
}

fn floats<'a, const N: usize>(it: &mut impl Iterator<Item = &'a str>) -> Option<[f64; N]> {
    let mut out = [0.0; N];
    for o in out.iter_mut() {
        *o = it.next()?.parse().ok()?;
    }
    Some(out)
}

/// Parses a MakeHuman `.target`: lines `vertex_index dx dy dz` (file units), `#` comments.
pub fn parse_target(text: &str, name: &str) -> Result<Vec<(u32, [f64; 3])>, ImportError> {
    let mut out = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let t = raw.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let mut it = t.split_whitespace();
        let idx = it.next().and_then(|s| s.parse::<u32>().ok());
        let d = floats::<3>(&mut it);
        match (idx, d) {
            (Some(i), Some(d)) => out.push((i, d)),
            _ => {
                return Err(ImportError::Parse {
                    file: name.to_string(),
                    line: k + 1,
                    what: format!("expected `vertex dx dy dz`, found `{t}`"),
                })
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quad_and_target() {
        let obj = parse_obj(
            "# c\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\ng body\nf 1/1 2/2 3/3 4/4\n",
            "t.obj",
        )
        .unwrap();
        assert_eq!(obj.positions.len(), 4);
        assert_eq!(obj.faces[0], vec![(0, 0), (1, 1), (2, 2), (3, 3)]);
        let t = parse_target("# x\n3 0 -.5 .25\n", "t.target").unwrap();
        assert_eq!(t, vec![(3, [0.0, -0.5, 0.25])]);
    }

    #[test]
    fn bad_lines_name_the_line() {
        let e = parse_obj("v 0 0\n", "t.obj").unwrap_err().to_string();
        assert!(e.contains("t.obj") && e.contains("line 1"), "{e}");
        let e = parse_obj("v 0 0 0\nvt 0 0\nf 1/1 2/1 3/1\n", "t.obj")
            .unwrap_err()
            .to_string();
        assert!(e.contains("beyond"), "{e}");
        let e = parse_target("1 2 x 4\n", "a.target")
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.target") && e.contains("line 1"), "{e}");
    }
}
