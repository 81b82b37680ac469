//! ARKit weights as files: Live Link Face's CSV (timecodes, the 52 weights and the head and eye
//! angles) and the JSON form.

use super::*;

/// ARKit weights over time.
#[derive(Clone, Debug, PartialEq)]
pub struct ArkitFrames {
    pub times: Vec<f64>,
    pub weights: Vec<[f64; N_ARKIT]>,
}

/// The Live Link Face timecode of time `t` at `fps`: `HH:MM:SS:FF.mmm`.
pub fn timecode(t: f64, fps: f64) -> String {
    let t = t.max(0.0);
    let mut secs = (t + 1e-9).floor();
    let mut within = (t - secs) * fps;
    if within < 0.0 {
        within = 0.0;
    }
    let mut frame = (within + 1e-6).floor();
    let mut milli = ((within - frame) * 1000.0).round();
    if milli >= 1000.0 {
        milli = 0.0;
        frame += 1.0;
    }
    if frame >= fps.ceil() {
        frame = 0.0;
        secs += 1.0;
    }
    let s = secs as u64;
    format!(
        "{:02}:{:02}:{:02}:{:02}.{:03}",
        s / 3600,
        (s / 60) % 60,
        s % 60,
        frame as u64,
        milli as u64
    )
}

/// Writes Live Link Face's CSV: `Timecode,BlendShapeCount`, the 52 weights, the 9 angles at 0.
pub fn write_live_link_csv<W: Write>(
    frames: &ArkitFrames,
    fps: f64,
    mut out: W,
) -> std::io::Result<()> {
    writeln!(
        out,
        "Timecode,BlendShapeCount,{}",
        LIVE_LINK_COLUMNS.join(",")
    )?;
    let order: Vec<usize> = LIVE_LINK_COLUMNS[..N_ARKIT]
        .iter()
        .map(|n| index_of(n).expect("every Live Link weight column is an ARKit name"))
        .collect();
    for (t, w) in frames.times.iter().zip(&frames.weights) {
        write!(out, "{},{}", timecode(*t, fps), LIVE_LINK_COLUMNS.len())?;
        for &i in &order {
            write!(out, ",{:.6}", w[i])?;
        }
        for _ in N_ARKIT..LIVE_LINK_COLUMNS.len() {
            write!(out, ",0")?;
        }
        writeln!(out)?;
    }
    out.flush()
}

/// The JSON form: names in Apple's order, the frame rate, one weight array per frame, and
/// (when given) how well the weights reproduce the clone's face.
pub fn to_json(
    frames: &ArkitFrames,
    fps: f64,
    speaker: &str,
    reconstruction: Option<&Reconstruction>,
) -> serde_json::Value {
    let rows: Vec<serde_json::Value> = frames
        .times
        .iter()
        .zip(&frames.weights)
        .map(|(t, w)| {
            let w: Vec<f64> = w.iter().map(|x| (x * 1e6).round() / 1e6).collect();
            serde_json::json!({"time": (t * 1e6).round() / 1e6, "weights": w})
        })
        .collect();
    let mut doc = serde_json::json!({
        "format": "ARKit blendshape weights",
        "speaker": speaker,
        "fps": fps,
        "names": NAMES.to_vec(),
        "frames": rows,
    });
    if let Some(r) = reconstruction {
        doc["reconstruction"] = serde_json::to_value(r).unwrap_or(serde_json::Value::Null);
    }
    doc
}

/// How to read a Live Link Face CSV.
#[derive(Clone, Debug)]
pub struct ReadOptions {
    /// The frame rate the timecodes' frame numbers count in.
    pub fps: f64,
    /// Blendshape columns the file lacks are read as 0 instead of being an error.
    pub missing_as_zero: bool,
}

pub(super) fn csv_error(path: &Path, line: usize, what: String) -> ArkitError {
    ArkitError::Csv {
        at: At::new(path, line),
        what,
    }
}

/// Seconds of a timecode `HH:MM:SS:FF[.fff]` (or `HH:MM:SS.sss`) at `fps`.
pub(super) fn parse_timecode(text: &str, fps: f64) -> Result<f64, String> {
    let bad = || {
        format!(
            "`{text}` in column Timecode is not a timecode HH:MM:SS:FF.mmm (e.g. 00:00:01:12.000)"
        )
    };
    let parts: Vec<&str> = text.trim().split(':').collect();
    let num = |s: &str| -> Result<f64, String> {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(bad)
    };
    match parts.as_slice() {
        [h, m, s, f] => {
            let frame = num(f)?;
            if frame.floor() >= fps.ceil() {
                return Err(format!(
                    "the timecode `{text}` has frame {} but a second has {} frames at --fps {fps}; give the frame rate of the capture with --fps",
                    frame.floor(),
                    fps.ceil()
                ));
            }
            Ok(num(h)? * 3600.0 + num(m)? * 60.0 + num(s)?.floor() + frame / fps)
        }
        [h, m, s] => Ok(num(h)? * 3600.0 + num(m)? * 60.0 + num(s)?),
        _ => Err(bad()),
    }
}

/// Reads a Live Link Face CSV (the app's export, or any CSV with a `Timecode` column and ARKit
/// blendshape columns named in Apple's or Live Link's spelling); times start at 0.
pub fn read_live_link_csv(path: &Path, opts: &ReadOptions) -> Result<ArkitFrames, ArkitError> {
    let file = std::fs::File::open(path).map_err(|source| ArkitError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    read_live_link_from(path, std::io::BufReader::new(file), opts)
}

/// As [`read_live_link_csv`], from any reader (`path` names it in messages).
pub fn read_live_link_from<R: BufRead>(
    path: &Path,
    input: R,
    opts: &ReadOptions,
) -> Result<ArkitFrames, ArkitError> {
    let io = |source| ArkitError::Read {
        path: path.to_path_buf(),
        source,
    };
    let mut lines = input.lines();
    let head = lines.next().transpose().map_err(io)?.unwrap_or_default();
    let columns: Vec<String> = head
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let time_col = columns
        .iter()
        .position(|c| c.eq_ignore_ascii_case("timecode"))
        .ok_or_else(|| {
            csv_error(
                path,
                1,
                format!(
                    "the header has no column Timecode (found `{}`); expected Live Link Face's header Timecode,BlendShapeCount,EyeBlinkLeft,…",
                    head.chars().take(80).collect::<String>()
                ),
            )
        })?;
    let mut of_shape: BTreeMap<usize, usize> = BTreeMap::new();
    for (c, name) in columns.iter().enumerate() {
        if let Some(i) = index_of(name) {
            if of_shape.insert(i, c).is_some() {
                return Err(csv_error(
                    path,
                    1,
                    format!("the column {name} appears twice"),
                ));
            }
        }
    }
    if !opts.missing_as_zero {
        if let Some(i) = (0..N_ARKIT).find(|i| !of_shape.contains_key(i)) {
            let live = LIVE_LINK_COLUMNS
                .iter()
                .find(|c| index_of(c) == Some(i))
                .copied()
                .unwrap_or(NAMES[i]);
            return Err(csv_error(
                path,
                1,
                format!(
                    "the header has no column {live} ({} of ARKit's 52 blendshapes are there); give --missing-as-zero to read absent ones as 0",
                    of_shape.len()
                ),
            ));
        }
    }
    let mut times = Vec::new();
    let mut weights = Vec::new();
    for (k, line) in lines.enumerate() {
        let line_no = k + 2;
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != columns.len() {
            return Err(csv_error(
                path,
                line_no,
                format!(
                    "{} columns, but the header has {}",
                    fields.len(),
                    columns.len()
                ),
            ));
        }
        let t = parse_timecode(fields[time_col], opts.fps)
            .map_err(|what| csv_error(path, line_no, what))?;
        if let Some(&prev) = times.last() {
            if t <= prev {
                return Err(csv_error(
                    path,
                    line_no,
                    format!(
                        "the timecode {} is not after the previous row's; timecodes must increase",
                        fields[time_col]
                    ),
                ));
            }
        }
        let mut w = [0.0; N_ARKIT];
        for (&i, &c) in &of_shape {
            let text = fields[c];
            let v: f64 = text.parse().map_err(|_| {
                csv_error(
                    path,
                    line_no,
                    format!("`{text}` in column {} is not a number", columns[c]),
                )
            })?;
            if !v.is_finite() {
                return Err(csv_error(
                    path,
                    line_no,
                    format!("`{text}` in column {} is not a finite number", columns[c]),
                ));
            }
            // A little slack for writers that round or add noise (1e-3 outside [0, 1]).
            if !(-1e-3..=1.0 + 1e-3).contains(&v) {
                return Err(csv_error(
                    path,
                    line_no,
                    format!(
                        "the weight {v} in column {} is outside 0..1 (ARKit weights are from 0 to 1)",
                        columns[c]
                    ),
                ));
            }
            w[i] = v.clamp(0.0, 1.0);
        }
        times.push(t);
        weights.push(w);
    }
    if times.is_empty() {
        return Err(csv_error(path, 0, "no rows after the header".into()));
    }
    let t0 = times[0];
    for t in &mut times {
        *t -= t0;
    }
    Ok(ArkitFrames { times, weights })
}
