//! C3D marker files (the motion-capture standard, c3d.org): a writer and a reader for what a
//! session needs — 3D points, their labels, units and rate.
//!
//! The reader takes the files labs write: the three processor types (Intel: little-endian IEEE;
//! DEC: little-endian words with VAX F-floating reals; SGI/MIPS: big-endian IEEE), integer points
//! (scaled by `POINT:SCALE`) or float points, frame counts past the 16-bit header word (from
//! `TRIAL:ACTUAL_START_FIELD`/`ACTUAL_END_FIELD`, `POINT:LONG_FRAMES` or a float `POINT:FRAMES`),
//! the residual and camera-mask word of every point (negative: the point is invalid), and analog
//! samples interleaved with the points (skipped). Every offset and count is checked against the
//! file before use: a corrupt file is an error naming the file and the field, never a panic.
//!
//! The writer writes any of the three processor types, float or integer points; labels past the
//! 255 that one `POINT:LABELS` parameter can hold go to `POINT:LABELS2`, `LABELS3`… as Vicon and
//! Qualisys write them; a gap (NaN) is an invalid point (residual −1).
//!
//! *Length.* One file of about 830 lines (plus its tests) on purpose: the reader, the writer and
//! the processor formats they share are one format, and the fuzz target compiles this file alone.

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

/// The byte order and real format of a file (byte 4 of its parameter section: 83 + this).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Processor {
    /// Intel/PC: little-endian integers, IEEE reals.
    Intel,
    /// DEC (VAX, PDP-11): little-endian integers, VAX F-floating reals.
    Dec,
    /// SGI/MIPS: big-endian integers and IEEE reals.
    Sgi,
}

impl Processor {
    fn from_byte(b: u8) -> Option<Processor> {
        match b {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Sgi),
            _ => None,
        }
    }

    fn byte(self) -> u8 {
        match self {
            Processor::Intel => 84,
            Processor::Dec => 85,
            Processor::Sgi => 86,
        }
    }

    fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Sgi => u16::from_be_bytes(b),
            _ => u16::from_le_bytes(b),
        }
    }

    fn i16(self, b: [u8; 2]) -> i16 {
        self.u16(b) as i16
    }

    fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Sgi => f32::from_be_bytes(b),
            Processor::Dec => dec_to_f32(b),
        }
    }

    fn put_u16(self, v: u16) -> [u8; 2] {
        match self {
            Processor::Sgi => v.to_be_bytes(),
            _ => v.to_le_bytes(),
        }
    }

    fn put_f32(self, v: f32) -> [u8; 4] {
        match self {
            Processor::Intel => v.to_le_bytes(),
            Processor::Sgi => v.to_be_bytes(),
            Processor::Dec => f32_to_dec(v),
        }
    }
}

/// A VAX F-floating real: two little-endian 16-bit words, the first holding the sign, the 8
/// exponent bits (bias 128) and the 7 high fraction bits, the second the low 16 fraction bits;
/// the value is `0.1f × 2^(e − 128)` (a hidden 1 after the point), which is a quarter of what the
/// same bits mean in IEEE. Exponent 0 is zero, or with the sign set a reserved operand (NaN here).
fn dec_to_f32(b: [u8; 4]) -> f32 {
    let bits = u32::from_le_bytes([b[2], b[3], b[0], b[1]]);
    let exp = ((bits >> 23) & 0xFF) as i32;
    let negative = bits >> 31 == 1;
    if exp == 0 {
        return if negative { f32::NAN } else { 0.0 };
    }
    let fraction = 1.0 + (bits & 0x7F_FFFF) as f64 / (1u64 << 23) as f64;
    let v = fraction * 2f64.powi(exp - 129);
    (if negative { -v } else { v }) as f32
}

/// The VAX F-floating bytes nearest `v` (zero for zero, subnormals and non-finite values too
/// large; the DEC range is narrower than IEEE's at the top by a factor 4).
fn f32_to_dec(v: f32) -> [u8; 4] {
    let bits = v.to_bits();
    let exp = (bits >> 23) & 0xFF;
    if v == 0.0 || exp == 0 || exp + 2 > 0xFF {
        return [0; 4];
    }
    let dec = (bits & 0x807F_FFFF) | ((exp + 2) << 23);
    let c = dec.to_le_bytes();
    [c[2], c[3], c[0], c[1]]
}

/// One parameter's value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// Type 1 (bytes, read as signed) and type 2 (16-bit words, signed; counts above 32767 are
    /// read through [`Value::as_u16`]).
    Int(Vec<i16>),
    Float(Vec<f32>),
    /// Strings, padded to a common width.
    Chars(Vec<String>),
}

impl Value {
    /// The first element as an unsigned 16-bit count (C3D counts are unsigned words).
    pub fn as_u16(&self) -> Option<u16> {
        match self {
            Value::Int(v) => v.first().map(|&x| x as u16),
            Value::Float(v) => v
                .first()
                .filter(|x| x.is_finite() && **x >= 0.0 && **x <= u16::MAX as f32)
                .map(|&x| x as u16),
            Value::Chars(_) => None,
        }
    }

    /// The first element as a non-negative count: a word read unsigned, or a float.
    fn as_count(&self) -> Option<u64> {
        match self {
            Value::Int(v) => v.first().map(|&x| x as u16 as u64),
            Value::Float(v) => v
                .first()
                .filter(|x| x.is_finite() && **x >= 0.0 && **x < 4.0e9)
                .map(|&x| x as u64),
            Value::Chars(_) => None,
        }
    }

    /// Two 16-bit words, low first, as one 32-bit unsigned number (`TRIAL:ACTUAL_*_FIELD`).
    fn as_u32_words(&self) -> Option<u64> {
        match self {
            Value::Int(v) if v.len() >= 2 => {
                Some(v[0] as u16 as u64 + ((v[1] as u16 as u64) << 16))
            }
            _ => None,
        }
    }

    fn first_f32(&self) -> Option<f32> {
        match self {
            Value::Float(v) => v.first().copied(),
            Value::Int(v) => v.first().map(|&x| x as f32),
            Value::Chars(_) => None,
        }
    }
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

fn ints(group: u8, name: &str, v: Vec<i16>) -> Param {
    let dims = if v.len() == 1 {
        vec![]
    } else {
        vec![v.len() as u8]
    };
    Param {
        group,
        name: name.into(),
        dims,
        value: Value::Int(v),
    }
}

fn scalar_int(group: u8, name: &str, v: i16) -> Param {
    ints(group, name, vec![v])
}

fn scalar_float(group: u8, name: &str, v: f32) -> Param {
    Param {
        group,
        name: name.into(),
        dims: vec![],
        value: Value::Float(vec![v]),
    }
}

fn encode_param(p: &Param, proc: Processor, out: &mut Vec<u8>) {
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
                .for_each(|&x| body.extend_from_slice(&proc.put_u16(x as u16)));
        }
        Value::Float(v) => {
            body.push(4);
            body.push(p.dims.len() as u8);
            body.extend_from_slice(&p.dims);
            v.iter()
                .for_each(|&x| body.extend_from_slice(&proc.put_f32(x)));
        }
    }
    body.push(0); // no description
    out.extend_from_slice(&proc.put_u16((body.len() + 2) as u16));
    out.extend_from_slice(&body);
}

fn encode_group(id: u8, name: &str, proc: Processor, out: &mut Vec<u8>) {
    out.push(name.len() as u8);
    out.push((-(id as i8)) as u8);
    out.extend_from_slice(name.as_bytes());
    out.extend_from_slice(&proc.put_u16(3));
    out.push(0);
}

/// How a C3D file stores its points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layout {
    pub processor: Processor,
    /// `None`: float points; `Some(s)`: 16-bit integers times `s` (mm per unit, > 0).
    pub integer_scale: Option<f32>,
}

impl Default for Layout {
    fn default() -> Layout {
        Layout {
            processor: Processor::Intel,
            integer_scale: None,
        }
    }
}

/// The bytes of a C3D file holding `data` (Intel, float points).
pub fn c3d_bytes(data: &MarkerData) -> Result<Vec<u8>, C3dError> {
    c3d_bytes_as(data, Layout::default())
}

/// The bytes of a C3D file holding `data` in `layout`. More than 65,535 frames are counted in
/// `TRIAL:ACTUAL_START_FIELD`/`ACTUAL_END_FIELD` and `POINT:LONG_FRAMES` (the 16-bit header
/// word and `POINT:FRAMES` then hold 65,535).
pub fn c3d_bytes_as(data: &MarkerData, layout: Layout) -> Result<Vec<u8>, C3dError> {
    let proc = layout.processor;
    let n = data.labels.len();
    let frames = data.frames.len();
    let unwritable = |why: String| C3dError::Unwritable {
        what: "a C3D file".into(),
        why,
    };
    if n == 0 || n > i16::MAX as usize {
        return Err(unwritable(format!("{n} markers (1 to 32767 fit)")));
    }
    if frames == 0 || frames > u32::MAX as usize - 1 {
        return Err(unwritable(format!("{frames} frames (1 to 2^32 − 2 fit)")));
    }
    if let Some(l) = data.labels.iter().find(|l| l.is_empty() || l.len() > 127) {
        return Err(unwritable(format!("the label `{l}` (1 to 127 characters)")));
    }
    if let Some((f, _)) = data.frames.iter().enumerate().find(|(_, m)| m.len() != n) {
        return Err(unwritable(format!("frame {f} does not hold {n} markers")));
    }
    let scale = match layout.integer_scale {
        None => -1.0f32,
        Some(s) if s.is_finite() && s > 0.0 => s,
        Some(s) => return Err(unwritable(format!("the integer scale {s} (must be > 0)"))),
    };
    if let Some(s) = layout.integer_scale {
        let limit = i16::MAX as f64 * s as f64;
        if let Some(p) = data
            .frames
            .iter()
            .flatten()
            .find(|p| p.iter().any(|c| c.is_finite() && c.abs() > limit))
        {
            return Err(unwritable(format!(
                "the point {p:?} with integer scale {s} (|coordinates| ≤ {limit:.1})"
            )));
        }
    }
    let short_frames = frames.min(u16::MAX as usize) as u16;
    let mut params = vec![
        scalar_int(1, "USED", n as i16),
        scalar_float(1, "SCALE", scale),
        scalar_float(1, "RATE", data.rate as f32),
        scalar_int(1, "DATA_START", 0), // patched below
        scalar_int(1, "FRAMES", short_frames as i16),
        chars(1, "UNITS", vec![data.units.clone()]),
    ];
    if frames > u16::MAX as usize {
        params.push(scalar_float(1, "LONG_FRAMES", frames as f32));
    }
    for (name, labels) in label_parameters(&data.labels) {
        params.push(chars(1, &name, labels));
    }
    params.push(scalar_int(2, "USED", 0));
    // No analog channels: a rate of 0 keeps ANALOG:RATE / POINT:RATE = 0 samples per frame, as in the header.
    params.push(scalar_float(2, "RATE", 0.0));
    let words = |v: u32| vec![(v & 0xFFFF) as u16 as i16, (v >> 16) as u16 as i16];
    params.push(ints(3, "ACTUAL_START_FIELD", words(1)));
    params.push(ints(3, "ACTUAL_END_FIELD", words(frames as u32)));
    let encode = |params: &[Param]| {
        let mut section = vec![1u8, 0x50, 0, proc.byte()];
        encode_group(1, "POINT", proc, &mut section);
        encode_group(2, "ANALOG", proc, &mut section);
        encode_group(3, "TRIAL", proc, &mut section);
        for p in params {
            encode_param(p, proc, &mut section);
        }
        section
    };
    let blocks = (encode(&params).len() + 2).div_ceil(512);
    if blocks > u8::MAX as usize {
        return Err(unwritable(format!(
            "{blocks} parameter blocks (255 fit): too many labels"
        )));
    }
    let data_start = 2 + blocks;
    params[3] = scalar_int(1, "DATA_START", data_start as i16);
    let mut section = encode(&params);
    section[2] = blocks as u8;
    section.resize(blocks * 512, 0);

    let mut out = vec![0u8; 512];
    out[0] = 2;
    out[1] = 0x50;
    let put16 = |out: &mut Vec<u8>, word: usize, v: u16| {
        out[2 * word..2 * word + 2].copy_from_slice(&proc.put_u16(v))
    };
    put16(&mut out, 1, n as u16);
    put16(&mut out, 2, 0);
    put16(&mut out, 3, 1);
    put16(&mut out, 4, short_frames);
    put16(&mut out, 5, 0);
    out[12..16].copy_from_slice(&proc.put_f32(scale));
    put16(&mut out, 8, data_start as u16);
    put16(&mut out, 9, 0);
    out[20..24].copy_from_slice(&proc.put_f32(data.rate as f32));
    out.extend_from_slice(&section);
    let word_bytes = if layout.integer_scale.is_some() { 2 } else { 4 };
    out.reserve(frames * n * 4 * word_bytes);
    for frame in &data.frames {
        for p in frame {
            let valid = p.iter().all(|c| c.is_finite());
            match layout.integer_scale {
                None => {
                    let (xyz, residual) = if valid {
                        ([p[0] as f32, p[1] as f32, p[2] as f32], 0.0f32)
                    } else {
                        ([0.0; 3], -1.0f32)
                    };
                    for c in xyz.into_iter().chain([residual]) {
                        out.extend_from_slice(&proc.put_f32(c));
                    }
                }
                Some(s) => {
                    let (xyz, residual) = if valid {
                        (p.map(|c| (c / s as f64).round() as i16), 0i16)
                    } else {
                        ([0i16; 3], -1i16)
                    };
                    for c in xyz.into_iter().chain([residual]) {
                        out.extend_from_slice(&proc.put_u16(c as u16));
                    }
                }
            }
        }
    }
    let padded = out.len().next_multiple_of(512);
    out.resize(padded, 0);
    Ok(out)
}

/// Writes `data` to `path` as C3D (Intel, float points).
pub fn write_c3d(data: &MarkerData, path: &Path) -> Result<(), C3dError> {
    let bytes = c3d_bytes(data)?;
    std::fs::write(path, bytes).map_err(|source| C3dError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads the 3D points of a C3D file (any processor type, float or integer points).
pub fn read_c3d(path: &Path) -> Result<MarkerData, C3dError> {
    let bytes = std::fs::read(path).map_err(|source| C3dError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_c3d_bytes(&bytes, path)
}

/// The parameter section: its processor type and parameters keyed `GROUP:NAME`.
pub struct Parameters {
    pub processor: Processor,
    pub values: BTreeMap<String, Value>,
}

/// The parameters of a C3D parameter section, keyed `GROUP:NAME`.
pub fn parameters(bytes: &[u8], path: &Path) -> Result<BTreeMap<String, Value>, C3dError> {
    parameter_section(bytes, path).map(|p| p.values)
}

fn format_error(path: &Path, what: String) -> C3dError {
    C3dError::Format {
        path: path.to_path_buf(),
        what,
    }
}

/// Reads the parameter section of a C3D file: its processor type and its parameters.
pub fn parameter_section(bytes: &[u8], path: &Path) -> Result<Parameters, C3dError> {
    let bad = |what: String| format_error(path, what);
    if bytes.len() < 512 || bytes[1] != 0x50 {
        return Err(bad(
            "not a C3D file (the second byte of the header is not 0x50)".into(),
        ));
    }
    if bytes[0] == 0 {
        return Err(bad(
            "the header's first byte (the parameter section's block) is 0; blocks count from 1"
                .into(),
        ));
    }
    let start = (bytes[0] as usize - 1) * 512;
    let head = bytes.get(start..start + 4).ok_or_else(|| {
        bad(format!(
            "the parameter section (block {}) lies beyond the end of the file ({} bytes)",
            bytes[0],
            bytes.len()
        ))
    })?;
    let proc = Processor::from_byte(head[3]).ok_or_else(|| {
        bad(format!(
            "the parameter section's processor type is {}; expected 84 (Intel), 85 (DEC) or 86 (SGI/MIPS)",
            head[3]
        ))
    })?;
    // A section that claims no blocks, or more than the file holds, ends at the end of the file.
    let claimed = 512 * head[2] as usize;
    let end = if claimed == 0 {
        bytes.len()
    } else {
        (start + claimed).min(bytes.len())
    };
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
        let (Some(name), Some(off)) = (
            bytes.get(at + 2..name_end),
            bytes.get(name_end..name_end + 2),
        ) else {
            return Err(bad(format!(
                "the parameter record at byte {at} runs past the parameter section"
            )));
        };
        let name = String::from_utf8_lossy(name).trim().to_uppercase();
        let offset = proc.i16([off[0], off[1]]);
        let what = if id < 0 { "group" } else { "parameter" };
        if offset < 0 {
            return Err(bad(format!(
                "{what} {name} (byte {at}) gives a negative offset {offset} to the next record"
            )));
        }
        // The offset counts from the offset word itself: 0 ends the section, 1 would point into it.
        if offset == 1 {
            return Err(bad(format!(
                "{what} {name} (byte {at}) gives the offset 1, which points into its own offset word"
            )));
        }
        let body_start = name_end + 2;
        let next = name_end + offset as usize;
        let body_end = if offset == 0 { end } else { next.min(end) };
        let body = bytes.get(body_start..body_end).unwrap_or(&[]);
        if id < 0 {
            groups.insert(id.unsigned_abs(), name);
        } else {
            let value = decode_value(body, proc).ok_or_else(|| {
                bad(format!(
                    "parameter {name} (byte {at}): its type, dimensions or data do not fit in the {} bytes before the next record",
                    body.len()
                ))
            })?;
            raw.push((id as u8, name, value));
        }
        if offset == 0 {
            break;
        }
        at = next;
    }
    let values = raw
        .into_iter()
        .map(|(g, name, v)| {
            let group = groups.get(&g).cloned().unwrap_or_else(|| format!("#{g}"));
            (format!("{group}:{name}"), v)
        })
        .collect();
    Ok(Parameters {
        processor: proc,
        values,
    })
}

fn decode_value(body: &[u8], proc: Processor) -> Option<Value> {
    let kind = *body.first()? as i8;
    let nd = *body.get(1)? as usize;
    let dims: Vec<usize> = body.get(2..2 + nd)?.iter().map(|&d| d as usize).collect();
    let count = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d))?;
    let data = &body[2 + nd..];
    Some(match kind {
        -1 => {
            let width = dims.first().copied().unwrap_or(1);
            let total = if nd == 0 { 1 } else { count };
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
            data.get(..count.checked_mul(2)?)?
                .chunks_exact(2)
                .map(|c| proc.i16([c[0], c[1]]))
                .collect(),
        ),
        4 => Value::Float(
            data.get(..count.checked_mul(4)?)?
                .chunks_exact(4)
                .map(|c| proc.f32([c[0], c[1], c[2], c[3]]))
                .collect(),
        ),
        _ => return None,
    })
}

/// A C3D file's points with what the file says of each (for checks; sessions use [`MarkerData`]).
#[derive(Clone, Debug, PartialEq)]
pub struct C3dFile {
    pub markers: MarkerData,
    pub processor: Processor,
    /// `None`: float points; `Some(s)`: integers times `s`.
    pub integer_scale: Option<f32>,
    /// The trial's number of its first frame (1 unless the file was cut from a longer one).
    pub first_frame: u64,
    /// Analog samples per frame (all channels), present in the file and skipped.
    pub analog_per_frame: usize,
    /// `residuals[f][m]`: the residual (its 8-bit value times the scale), −1 for an invalid point.
    pub residuals: Vec<Vec<f32>>,
    /// `cameras[f][m]`: the mask of the cameras (bits 0–6) that saw the point; 0 if invalid.
    pub cameras: Vec<Vec<u8>>,
}

/// As [`read_c3d`], from bytes; `path` names the file in errors.
pub fn read_c3d_bytes(bytes: &[u8], path: &Path) -> Result<MarkerData, C3dError> {
    read_c3d_file(bytes, path).map(|f| f.markers)
}

/// Reads all of a C3D file's points, with residuals and camera masks; `path` names it in errors.
pub fn read_c3d_file(bytes: &[u8], path: &Path) -> Result<C3dFile, C3dError> {
    let bad = |what: String| format_error(path, what);
    let section = parameter_section(bytes, path)?;
    let proc = section.processor;
    let params = &section.values;
    let word = |w: usize| proc.u16([bytes[2 * w], bytes[2 * w + 1]]);
    let f32_at = |i: usize| proc.f32([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let int_param = |key: &str| -> Result<Option<u16>, C3dError> {
        match params.get(key) {
            None => Ok(None),
            Some(v) => v
                .as_u16()
                .map(Some)
                .ok_or_else(|| bad(format!("{key} is not a count ({v:?})"))),
        }
    };
    let n = int_param("POINT:USED")?.unwrap_or(word(1)) as usize;
    if n == 0 {
        return Err(bad("the file holds no points (POINT:USED is 0)".into()));
    }
    let analog = word(2) as usize;
    let scale = match params.get("POINT:SCALE").and_then(Value::first_f32) {
        Some(s) => s,
        None => f32_at(12),
    };
    if !scale.is_finite() || scale == 0.0 {
        return Err(bad(format!(
            "the point scale is {scale}; expected a negative number (float points) or a positive one (integer points)"
        )));
    }
    let data_start = int_param("POINT:DATA_START")?.unwrap_or(word(8)) as usize;
    if data_start == 0 {
        return Err(bad(
            "POINT:DATA_START is block 0; blocks count from 1".into()
        ));
    }
    let rate = match params.get("POINT:RATE").and_then(Value::first_f32) {
        Some(r) => r as f64,
        None => f32_at(20) as f64,
    };
    let (header_first, header_last) = (word(3) as u64, word(4) as u64);
    let header_count = (header_last + 1).saturating_sub(header_first);
    // The header's 16-bit words cap at 65,535 frames; the parameters say more where there are more.
    let trial = match (
        params
            .get("TRIAL:ACTUAL_START_FIELD")
            .and_then(Value::as_u32_words),
        params
            .get("TRIAL:ACTUAL_END_FIELD")
            .and_then(Value::as_u32_words),
    ) {
        (Some(s), Some(e)) if e >= s => Some((s, e - s + 1)),
        _ => None,
    };
    let long = params.get("POINT:LONG_FRAMES").and_then(Value::as_count);
    let frames_param = params.get("POINT:FRAMES").and_then(Value::as_count);
    let (first_frame, count) = match (trial, long, frames_param) {
        (Some((s, c)), _, _) if c >= header_count => (s, c),
        (_, Some(c), _) if c >= header_count => (header_first, c),
        (_, _, Some(c)) if c > header_count => (header_first, c),
        _ => (header_first, header_count),
    };
    if count == 0 {
        return Err(bad(format!(
            "the header's frames run from {header_first} to {header_last}: no frames"
        )));
    }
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
            "the file counts {n} points but POINT:LABELS… name only {}",
            labels.len()
        )));
    }
    let units = match params.get("POINT:UNITS") {
        Some(Value::Chars(u)) => u.first().cloned().unwrap_or_default(),
        _ => String::new(),
    };
    let float = scale < 0.0;
    let word_bytes = if float { 4 } else { 2 };
    let frame_bytes = (4 * n + analog) * word_bytes;
    let start = (data_start - 1) * 512;
    let needed = (count as usize)
        .checked_mul(frame_bytes)
        .and_then(|b| b.checked_add(start));
    if needed.is_none_or(|need| bytes.len() < need) {
        return Err(bad(format!(
            "the file ({} bytes) ends before its {count} frames of {n} points{} from block {data_start}",
            bytes.len(),
            if analog > 0 {
                format!(" and {analog} analog samples")
            } else {
                String::new()
            }
        )));
    }
    let count = count as usize;
    let magnitude = scale.abs();
    let mut frames = Vec::with_capacity(count);
    let mut residuals = Vec::with_capacity(count);
    let mut cameras = Vec::with_capacity(count);
    for f in 0..count {
        let base = start + f * frame_bytes;
        let mut markers = Vec::with_capacity(n);
        let mut res = Vec::with_capacity(n);
        let mut cams = Vec::with_capacity(n);
        for m in 0..n {
            let at = base + 4 * m * word_bytes;
            let (xyz, last) = if float {
                let last = f32_at(at + 12);
                let word = if last.is_finite() { last as i32 } else { -1 };
                (
                    [f32_at(at), f32_at(at + 4), f32_at(at + 8)].map(|v| v as f64),
                    if last < 0.0 { -1 } else { word },
                )
            } else {
                let i = |k: usize| proc.i16([bytes[at + 2 * k], bytes[at + 2 * k + 1]]);
                (
                    [i(0), i(1), i(2)].map(|v| v as f64 * magnitude as f64),
                    i(3) as i32,
                )
            };
            let valid = last >= 0 && xyz.iter().all(|c| c.is_finite());
            if valid {
                markers.push(xyz);
                res.push((last & 0xFF) as f32 * magnitude);
                cams.push(((last >> 8) & 0x7F) as u8);
            } else {
                markers.push([f64::NAN; 3]);
                res.push(-1.0);
                cams.push(0);
            }
        }
        frames.push(markers);
        residuals.push(res);
        cameras.push(cams);
    }
    Ok(C3dFile {
        markers: MarkerData {
            labels,
            rate,
            units,
            frames,
        },
        processor: proc,
        integer_scale: (!float).then_some(magnitude),
        first_frame,
        analog_per_frame: analog,
        residuals,
        cameras,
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

    #[test]
    fn dec_reals_are_vax_f_floating() {
        // 1.0 is 0x4080 0x0000 as two VAX words; −2.5 is 0xC120 0x0000.
        assert_eq!(f32_to_dec(1.0), [0x80, 0x40, 0, 0]);
        assert_eq!(dec_to_f32([0x80, 0x40, 0, 0]), 1.0);
        assert_eq!(dec_to_f32([0x20, 0xC1, 0, 0]), -2.5);
        assert_eq!(dec_to_f32([0, 0, 0, 0]), 0.0);
        assert!(dec_to_f32([0, 0x80, 0, 0]).is_nan(), "reserved operand");
        for v in [0.1f32, -123.456, 1.0e-30, 3.0e37, -1.0, 65535.0, 0.05] {
            assert_eq!(dec_to_f32(f32_to_dec(v)), v, "{v}");
        }
        // The largest DEC exponent is a finite value (IEEE's 255 would be infinite).
        assert!(dec_to_f32([0xFF, 0x7F, 0xFF, 0xFF]).is_finite());
    }

    #[test]
    fn every_layout_round_trips_with_long_frame_counts() {
        let mut d = sample(3, 70_000);
        for (f, frame) in d.frames.iter_mut().enumerate() {
            for (m, p) in frame.iter_mut().enumerate() {
                *p = [
                    m as f64 * 0.5,
                    (f % 1000) as f64 - 3.25,
                    ((m * f) % 500) as f64 * 0.125,
                ];
            }
        }
        d.frames[65_536][1] = [f64::NAN; 3];
        for processor in [Processor::Intel, Processor::Dec, Processor::Sgi] {
            for integer_scale in [None, Some(0.125f32)] {
                let layout = Layout {
                    processor,
                    integer_scale,
                };
                let bytes = c3d_bytes_as(&d, layout).unwrap();
                let back = read_c3d_file(&bytes, Path::new("t.c3d")).unwrap();
                assert_eq!(back.processor, processor);
                assert_eq!(back.integer_scale, integer_scale);
                assert_eq!(back.markers.frames.len(), 70_000, "{layout:?}");
                assert_eq!(back.markers.rate, 100.0);
                assert_eq!(back.first_frame, 1);
                for f in [0, 1, 65_535, 65_536, 69_999] {
                    for m in 0..3 {
                        let (p, q) = (d.frames[f][m], back.markers.frames[f][m]);
                        if f == 65_536 && m == 1 {
                            assert!(q[0].is_nan() && back.residuals[f][m] == -1.0);
                        } else {
                            for k in 0..3 {
                                assert!(
                                    (p[k] - q[k]).abs() < 0.07,
                                    "{layout:?} {f} {m}: {p:?} {q:?}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// A hand-made parameter section: `records` follow the 4-byte section header.
    fn file_with_section(records: &[u8]) -> Vec<u8> {
        let mut b = vec![0u8; 1024];
        b[0] = 2;
        b[1] = 0x50;
        b[512..516].copy_from_slice(&[1, 0x50, 1, 84]);
        b[516..516 + records.len()].copy_from_slice(records);
        b
    }

    #[test]
    fn corrupt_parameter_sections_are_errors() {
        let read = |b: &[u8]| parameters(b, Path::new("bad.c3d")).map(|_| ());
        // A group POINT whose offset is −4.
        let mut rec = vec![5u8, (-1i8) as u8];
        rec.extend_from_slice(b"POINT");
        rec.extend_from_slice(&(-4i16).to_le_bytes());
        let e = read(&file_with_section(&rec)).unwrap_err().to_string();
        assert!(
            e.contains("bad.c3d") && e.contains("negative offset"),
            "{e}"
        );
        // An offset of 1 would point into the offset word.
        let mut rec = vec![5u8, (-1i8) as u8];
        rec.extend_from_slice(b"POINT");
        rec.extend_from_slice(&1i16.to_le_bytes());
        let e = read(&file_with_section(&rec)).unwrap_err().to_string();
        assert!(e.contains("offset 1"), "{e}");
        // A parameter whose dimensions claim more data than its record holds.
        let mut rec = vec![4u8, 1];
        rec.extend_from_slice(b"USED");
        rec.extend_from_slice(&6i16.to_le_bytes());
        rec.extend_from_slice(&[2, 1, 200, 0]);
        let e = read(&file_with_section(&rec)).unwrap_err().to_string();
        assert!(e.contains("USED") && e.contains("do not fit"), "{e}");
        // An unknown processor type.
        let mut b = file_with_section(&[]);
        b[515] = 90;
        let e = read(&b).unwrap_err().to_string();
        assert!(e.contains("processor type is 90"), "{e}");
        // A parameter section beyond the file.
        let mut b = vec![0u8; 512];
        b[0] = 9;
        b[1] = 0x50;
        let e = read(&b).unwrap_err().to_string();
        assert!(e.contains("beyond the end"), "{e}");
    }
}
