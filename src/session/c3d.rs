//! C3D marker files (the motion-capture standard, c3d.org): a writer and the symmetric reader for
//! what a session needs — 3D points as IEEE float32 (Intel byte order), their labels, units and
//! rate. Labels past the 255 that one `POINT:LABELS` parameter can hold go to `POINT:LABELS2`,
//! `LABELS3`… as Vicon and Qualisys write them; a gap (NaN) is an invalid point (residual −1).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Markers over frames: `frames[f][m]` is marker `m` at frame `f` in `units`; NaN = not seen.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerData {
    pub labels: Vec<String>,
    /// Frames per second.
    pub rate: f64,
    /// The unit string of the file (`mm` here).
    pub units: String,
    pub frames: Vec<Vec<[f64; 3]>>,
}

impl MarkerData {
    /// The index of a marker by label.
    pub fn index(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label)
    }
}

/// What can go wrong reading or writing a C3D file.
#[derive(Debug, thiserror::Error)]
pub enum C3dError {
    #[error("cannot access {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {what}")]
    Format { path: PathBuf, what: String },
    #[error("cannot write {what}: {why}")]
    Unwritable { what: String, why: String },
}

/// Labels per `POINT:LABELS*` parameter: one dimension of a C3D array is a byte.
pub const LABELS_PER_PARAMETER: usize = 255;
const PROCESSOR_INTEL: u8 = 84;

/// One parameter's value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Int(Vec<i16>),
    Float(Vec<f32>),
    /// Strings, padded to a common width.
    Chars(Vec<String>),
}

struct Param {
    group: u8,
    name: String,
    dims: Vec<u8>,
    value: Value,
}

fn label_parameters(labels: &[String]) -> Vec<(String, Vec<String>)> {
    labels
        .chunks(LABELS_PER_PARAMETER)
        .enumerate()
        .map(|(i, c)| {
            let name = if i == 0 {
                "LABELS".to_string()
            } else {
                format!("LABELS{}", i + 1)
            };
            (name, c.to_vec())
        })
        .collect()
}

fn chars(group: u8, name: &str, strings: Vec<String>) -> Param {
    let width = strings.iter().map(|s| s.len()).max().unwrap_or(1).max(1);
    let dims = if strings.len() == 1 {
        vec![width as u8]
    } else {
        vec![width as u8, strings.len() as u8]
    };
    Param {
        group,
        name: name.into(),
        dims,
        value: Value::Chars(strings),
    }
}

fn scalar_int(group: u8, name: &str, v: i16) -> Param {
    Param {
        group,
        name: name.into(),
        dims: vec![],
        value: Value::Int(vec![v]),
    }
}

fn scalar_float(group: u8, name: &str, v: f32) -> Param {
    Param {
        group,
        name: name.into(),
        dims: vec![],
        value: Value::Float(vec![v]),
    }
}

fn encode_param(p: &Param, out: &mut Vec<u8>) {
    out.push(p.name.len() as u8);
    out.push(p.group);
    out.extend_from_slice(p.name.as_bytes());
    let mut body = Vec::new();
    match &p.value {
        Value::Chars(strings) => {
            body.push(0xFF); // −1: characters
            body.push(p.dims.len() as u8);
            body.extend_from_slice(&p.dims);
            let width = p.dims[0] as usize;
            for s in strings {
                let mut b = s.as_bytes().to_vec();
                b.resize(width, b' ');
                body.extend_from_slice(&b);
            }
        }
        Value::Int(v) => {
            body.push(2);
            body.push(p.dims.len() as u8);
            body.extend_from_slice(&p.dims);
            v.iter()
                .for_each(|x| body.extend_from_slice(&x.to_le_bytes()));
        }
        Value::Float(v) => {
            body.push(4);
            body.push(p.dims.len() as u8);
            body.extend_from_slice(&p.dims);
            v.iter()
                .for_each(|x| body.extend_from_slice(&x.to_le_bytes()));
        }
    }
    body.push(0); // no description
    out.extend_from_slice(&((body.len() + 2) as i16).to_le_bytes());
    out.extend_from_slice(&body);
}

fn encode_group(id: u8, name: &str, out: &mut Vec<u8>) {
    out.push(name.len() as u8);
    out.push((-(id as i8)) as u8);
    out.extend_from_slice(name.as_bytes());
    out.extend_from_slice(&3i16.to_le_bytes());
    out.push(0);
}

/// The bytes of a C3D file holding `data`.
pub fn c3d_bytes(data: &MarkerData) -> Result<Vec<u8>, C3dError> {
    let n = data.labels.len();
    let frames = data.frames.len();
    let unwritable = |why: String| C3dError::Unwritable {
        what: "a C3D file".into(),
        why,
    };
    if n == 0 || n > i16::MAX as usize {
        return Err(unwritable(format!("{n} markers (1 to 32767 fit)")));
    }
    if frames == 0 || frames > u16::MAX as usize {
        return Err(unwritable(format!("{frames} frames (1 to 65535 fit)")));
    }
    if let Some(l) = data.labels.iter().find(|l| l.is_empty() || l.len() > 127) {
        return Err(unwritable(format!("the label `{l}` (1 to 127 characters)")));
    }
    if let Some((f, _)) = data.frames.iter().enumerate().find(|(_, m)| m.len() != n) {
        return Err(unwritable(format!("frame {f} does not hold {n} markers")));
    }
    let mut params = vec![
        scalar_int(1, "USED", n as i16),
        scalar_float(1, "SCALE", -1.0),
        scalar_float(1, "RATE", data.rate as f32),
        scalar_int(1, "DATA_START", 0), // patched below
        Param {
            group: 1,
            name: "FRAMES".into(),
            dims: vec![],
            value: Value::Int(vec![frames as u16 as i16]),
        },
        chars(1, "UNITS", vec![data.units.clone()]),
    ];
    for (name, labels) in label_parameters(&data.labels) {
        params.push(chars(1, &name, labels));
    }
    params.push(scalar_int(2, "USED", 0));
    // No analog channels: a rate of 0 keeps ANALOG:RATE / POINT:RATE = 0 samples per frame, as in the header.
    params.push(scalar_float(2, "RATE", 0.0));
    let encode = |params: &[Param]| {
        let mut section = vec![1u8, 0x50, 0, PROCESSOR_INTEL];
        encode_group(1, "POINT", &mut section);
        encode_group(2, "ANALOG", &mut section);
        for p in params {
            encode_param(p, &mut section);
        }
        section
    };
    let blocks = (encode(&params).len() + 2).div_ceil(512);
    let data_start = 2 + blocks;
    params[3] = scalar_int(1, "DATA_START", data_start as i16);
    let mut section = encode(&params);
    section[2] = blocks as u8;
    section.resize(blocks * 512, 0);

    let mut out = vec![0u8; 512];
    out[0] = 2;
    out[1] = 0x50;
    let put16 = |out: &mut Vec<u8>, word: usize, v: u16| {
        out[2 * word..2 * word + 2].copy_from_slice(&v.to_le_bytes())
    };
    put16(&mut out, 1, n as u16);
    put16(&mut out, 2, 0);
    put16(&mut out, 3, 1);
    put16(&mut out, 4, frames as u16);
    put16(&mut out, 5, 0);
    out[12..16].copy_from_slice(&(-1.0f32).to_le_bytes());
    put16(&mut out, 8, data_start as u16);
    put16(&mut out, 9, 0);
    out[20..24].copy_from_slice(&(data.rate as f32).to_le_bytes());
    out.extend_from_slice(&section);
    for frame in &data.frames {
        for p in frame {
            let valid = p.iter().all(|c| c.is_finite());
            let (xyz, residual) = if valid {
                ([p[0] as f32, p[1] as f32, p[2] as f32], 0.0f32)
            } else {
                ([0.0; 3], -1.0f32)
            };
            for c in xyz {
                out.extend_from_slice(&c.to_le_bytes());
            }
            out.extend_from_slice(&residual.to_le_bytes());
        }
    }
    let padded = out.len().next_multiple_of(512);
    out.resize(padded, 0);
    Ok(out)
}

/// Writes `data` to `path` as C3D.
pub fn write_c3d(data: &MarkerData, path: &Path) -> Result<(), C3dError> {
    let bytes = c3d_bytes(data)?;
    std::fs::write(path, bytes).map_err(|source| C3dError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads the 3D points of a C3D file (float or integer data, Intel byte order).
pub fn read_c3d(path: &Path) -> Result<MarkerData, C3dError> {
    let bytes = std::fs::read(path).map_err(|source| C3dError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_c3d_bytes(&bytes, path)
}

/// The parameters of a C3D parameter section, keyed `GROUP:NAME`.
pub fn parameters(bytes: &[u8], path: &Path) -> Result<BTreeMap<String, Value>, C3dError> {
    let bad = |what: String| C3dError::Format {
        path: path.to_path_buf(),
        what,
    };
    if bytes.len() < 512 || bytes[1] != 0x50 {
        return Err(bad(
            "not a C3D file (the second byte of the header is not 0x50)".into(),
        ));
    }
    let start = (bytes[0] as usize).saturating_sub(1) * 512;
    let head = bytes
        .get(start..start + 4)
        .ok_or_else(|| bad("the parameter section lies beyond the end of the file".into()))?;
    if head[3] != PROCESSOR_INTEL {
        return Err(bad(format!(
            "processor type {} is not supported (only Intel/PC, 84)",
            head[3]
        )));
    }
    let end = (start + 512 * head[2] as usize).min(bytes.len());
    let mut groups: BTreeMap<u8, String> = BTreeMap::new();
    let mut raw: Vec<(u8, String, Value)> = Vec::new();
    let mut at = start + 4;
    while at + 2 <= end {
        let len = (bytes[at] as i8).unsigned_abs() as usize;
        let id = bytes[at + 1] as i8;
        if len == 0 || id == 0 {
            break;
        }
        let name_end = at + 2 + len;
        let Some(name) = bytes.get(at + 2..name_end) else {
            break;
        };
        let name = String::from_utf8_lossy(name).trim().to_uppercase();
        let Some(off) = bytes.get(name_end..name_end + 2) else {
            break;
        };
        let offset = i16::from_le_bytes([off[0], off[1]]) as usize;
        let body_start = name_end + 2;
        if id < 0 {
            groups.insert(id.unsigned_abs(), name);
        } else {
            let body = bytes
                .get(body_start..end)
                .ok_or_else(|| bad(format!("parameter {name} is cut short")))?;
            let value =
                decode_value(body).ok_or_else(|| bad(format!("parameter {name} is cut short")))?;
            raw.push((id as u8, name, value));
        }
        if offset == 0 {
            break;
        }
        at = name_end + offset;
    }
    Ok(raw
        .into_iter()
        .map(|(g, name, v)| {
            let group = groups.get(&g).cloned().unwrap_or_else(|| format!("#{g}"));
            (format!("{group}:{name}"), v)
        })
        .collect())
}

fn decode_value(body: &[u8]) -> Option<Value> {
    let kind = *body.first()? as i8;
    let nd = *body.get(1)? as usize;
    let dims: Vec<usize> = body.get(2..2 + nd)?.iter().map(|&d| d as usize).collect();
    let count: usize = dims.iter().product();
    let data = &body[2 + nd..];
    Some(match kind {
        -1 => {
            let width = dims.first().copied().unwrap_or(1);
            let total = count.max(if nd == 0 { 1 } else { 0 });
            let b = data.get(..total)?;
            let strings = if width == 0 {
                Vec::new()
            } else {
                b.chunks(width)
                    .map(|c| String::from_utf8_lossy(c).trim_end().to_string())
                    .collect()
            };
            Value::Chars(strings)
        }
        1 => Value::Int(data.get(..count)?.iter().map(|&b| b as i8 as i16).collect()),
        2 => Value::Int(
            data.get(..2 * count)?
                .chunks_exact(2)
                .map(|c| i16::from_le_bytes([c[0], c[1]]))
                .collect(),
        ),
        4 => Value::Float(
            data.get(..4 * count)?
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        ),
        _ => return None,
    })
}

/// As [`read_c3d`], from bytes; `path` names the file in errors.
pub fn read_c3d_bytes(bytes: &[u8], path: &Path) -> Result<MarkerData, C3dError> {
    let bad = |what: String| C3dError::Format {
        path: path.to_path_buf(),
        what,
    };
    let params = parameters(bytes, path)?;
    let word = |w: usize| u16::from_le_bytes([bytes[2 * w], bytes[2 * w + 1]]);
    let f32_at =
        |i: usize| f32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let n = word(1) as usize;
    let analog = word(2) as usize;
    let (first, last) = (word(3) as usize, word(4) as usize);
    let scale = f32_at(12);
    let data_start = word(8) as usize;
    let rate = f32_at(20) as f64;
    let mut labels = Vec::new();
    for k in 1.. {
        let key = if k == 1 {
            "POINT:LABELS".to_string()
        } else {
            format!("POINT:LABELS{k}")
        };
        match params.get(&key) {
            Some(Value::Chars(l)) => labels.extend(l.iter().cloned()),
            Some(_) => return Err(bad(format!("{key} is not a character parameter"))),
            None => break,
        }
    }
    labels.truncate(n);
    if labels.len() < n {
        return Err(bad(format!(
            "the header counts {n} points but POINT:LABELS… name only {}",
            labels.len()
        )));
    }
    let units = match params.get("POINT:UNITS") {
        Some(Value::Chars(u)) => u.first().cloned().unwrap_or_default(),
        _ => String::new(),
    };
    let float = scale < 0.0;
    let word_bytes = if float { 4 } else { 2 };
    let frame_bytes = 4 * n * word_bytes + analog * word_bytes;
    let count = (last + 1).saturating_sub(first);
    let start = data_start.saturating_sub(1) * 512;
    if bytes.len() < start + count * frame_bytes {
        return Err(bad(format!(
            "the file ends before its {count} frames of {n} points"
        )));
    }
    let mut frames = Vec::with_capacity(count);
    for f in 0..count {
        let base = start + f * frame_bytes;
        let mut markers = Vec::with_capacity(n);
        for m in 0..n {
            let at = base + 4 * m * word_bytes;
            let (xyz, residual) = if float {
                (
                    [f32_at(at), f32_at(at + 4), f32_at(at + 8)].map(|v| v as f64),
                    f32_at(at + 12) as i32,
                )
            } else {
                let i = |k: usize| {
                    i16::from_le_bytes([bytes[at + 2 * k], bytes[at + 2 * k + 1]]) as f64
                        * scale as f64
                };
                ([i(0), i(1), i(2)], i(3) as i32)
            };
            markers.push(if residual < 0 { [f64::NAN; 3] } else { xyz });
        }
        frames.push(markers);
    }
    Ok(MarkerData {
        labels,
        rate,
        units,
        frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n: usize, frames: usize) -> MarkerData {
        MarkerData {
            labels: (0..n).map(|i| format!("M{i:03}")).collect(),
            rate: 100.0,
            units: "mm".into(),
            frames: (0..frames)
                .map(|f| {
                    (0..n)
                        .map(|m| [m as f64 * 0.5, f as f64 - 3.25, (m * f) as f64 * 0.125])
                        .collect()
                })
                .collect(),
        }
    }

    #[test]
    fn round_trip_with_more_than_255_labels_and_a_gap() {
        let mut d = sample(600, 3);
        d.frames[1][400] = [f64::NAN; 3];
        let bytes = c3d_bytes(&d).unwrap();
        let params = parameters(&bytes, Path::new("t.c3d")).unwrap();
        let count = |k: &str| match &params[k] {
            Value::Chars(l) => l.len(),
            v => panic!("{k}: {v:?}"),
        };
        assert_eq!(
            (
                count("POINT:LABELS"),
                count("POINT:LABELS2"),
                count("POINT:LABELS3")
            ),
            (255, 255, 90)
        );
        assert_eq!(params["POINT:UNITS"], Value::Chars(vec!["mm".into()]));
        assert_eq!(params["POINT:SCALE"], Value::Float(vec![-1.0]));
        let back = read_c3d_bytes(&bytes, Path::new("t.c3d")).unwrap();
        assert_eq!(back.labels, d.labels);
        assert_eq!(back.units, "mm");
        assert_eq!(back.rate, 100.0);
        for (f, (a, b)) in d.frames.iter().zip(&back.frames).enumerate() {
            for (m, (p, q)) in a.iter().zip(b).enumerate() {
                if f == 1 && m == 400 {
                    assert!(q.iter().all(|c| c.is_nan()), "the gap reads back as NaN");
                } else {
                    assert_eq!(p, q, "frame {f} marker {m}");
                }
            }
        }
    }

    #[test]
    fn errors_name_the_problem() {
        let mut d = sample(3, 2);
        d.frames[1].pop();
        let e = c3d_bytes(&d).unwrap_err().to_string();
        assert!(e.contains("frame 1"), "{e}");
        let e = read_c3d_bytes(&[0u8; 600], Path::new("x.c3d"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.c3d") && e.contains("not a C3D"), "{e}");
        let bytes = c3d_bytes(&sample(3, 2)).unwrap();
        let e = read_c3d_bytes(&bytes[..1100], Path::new("y.c3d"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("ends before"), "{e}");
    }
}
