//! TRC marker files (OpenSim / Motion Analysis "PathFileType 4"): a tab-separated text twin of the
//! C3D file. Three header lines, a line of marker names (each over its X, Y, Z columns), a line of
//! axis names, then one row per frame: `Frame#`, `Time`, then X Y Z per marker; a gap is an empty
//! field (and reads back as NaN).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::c3d::MarkerData;

/// What can go wrong reading or writing a TRC file.
#[derive(Debug, thiserror::Error)]
pub enum TrcError {
    #[error("cannot access {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}, line {line}: {what}")]
    Format {
        path: PathBuf,
        line: usize,
        what: String,
    },
}

/// The text of a TRC file holding `data`; `file_name` goes in the first line.
pub fn trc_string(data: &MarkerData, file_name: &str) -> String {
    let n = data.labels.len();
    let frames = data.frames.len();
    let mut s = String::new();
    let _ = writeln!(s, "PathFileType\t4\t(X/Y/Z)\t{file_name}");
    s.push_str("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n");
    let _ = writeln!(
        s,
        "{r}\t{r}\t{frames}\t{n}\t{u}\t{r}\t1\t{frames}",
        r = data.rate,
        u = data.units
    );
    s.push_str("Frame#\tTime");
    for l in &data.labels {
        let _ = write!(s, "\t{l}\t\t");
    }
    s.push_str("\n\t");
    for i in 1..=n {
        let _ = write!(s, "\tX{i}\tY{i}\tZ{i}");
    }
    s.push_str("\n\n");
    for (f, markers) in data.frames.iter().enumerate() {
        let _ = write!(s, "{}\t{}", f + 1, f as f64 / data.rate);
        for p in markers {
            for c in p {
                if c.is_finite() {
                    // Shortest text that reads back to the same f64.
                    let _ = write!(s, "\t{c}");
                } else {
                    s.push('\t');
                }
            }
        }
        s.push('\n');
    }
    s
}

/// Writes `data` to `path` as TRC.
pub fn write_trc(data: &MarkerData, path: &Path) -> Result<(), TrcError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    std::fs::write(path, trc_string(data, &name)).map_err(|source| TrcError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a TRC file.
pub fn read_trc(path: &Path) -> Result<MarkerData, TrcError> {
    let text = std::fs::read_to_string(path).map_err(|source| TrcError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_trc(&text, path)
}

/// Parses the text of a TRC file; `path` names it in errors.
pub fn parse_trc(text: &str, path: &Path) -> Result<MarkerData, TrcError> {
    let bad = |line: usize, what: String| TrcError::Format {
        path: path.to_path_buf(),
        line,
        what,
    };
    let lines: Vec<&str> = text.lines().collect();
    if !lines.first().is_some_and(|l| l.starts_with("PathFileType")) {
        return Err(bad(1, "expected `PathFileType\t4…` (a TRC file)".into()));
    }
    let keys: Vec<&str> = lines
        .get(1)
        .map(|l| l.split('\t').collect())
        .unwrap_or_default();
    let vals: Vec<&str> = lines
        .get(2)
        .map(|l| l.split('\t').collect())
        .unwrap_or_default();
    let field = |name: &str| {
        keys.iter()
            .position(|k| k.trim() == name)
            .and_then(|i| vals.get(i))
            .map(|v| v.trim())
            .ok_or_else(|| bad(3, format!("no `{name}` value in the header")))
    };
    let rate: f64 = field("DataRate")?
        .parse()
        .map_err(|_| bad(3, "DataRate is not a number".into()))?;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(bad(
            3,
            format!("DataRate {rate} is not a frame rate (a positive number of frames per second)"),
        ));
    }
    let n: usize = field("NumMarkers")?
        .parse()
        .map_err(|_| bad(3, "NumMarkers is not a count".into()))?;
    let units = field("Units")?.to_string();
    let names = lines
        .get(3)
        .ok_or_else(|| bad(4, "expected the line of marker names".into()))?;
    let labels: Vec<String> = names
        .split('\t')
        .skip(2)
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect();
    if labels.len() != n {
        return Err(bad(
            4,
            format!("{} marker names for NumMarkers = {n}", labels.len()),
        ));
    }
    let mut frames = Vec::new();
    for (i, line) in lines.iter().enumerate().skip(5) {
        if line.trim().is_empty() {
            continue;
        }
        let cols: Vec<&str> = line.split('\t').collect();
        if cols.len() < 2 + 3 * n {
            return Err(bad(
                i + 1,
                format!(
                    "{} columns, expected {} (frame, time, 3 per marker)",
                    cols.len(),
                    2 + 3 * n
                ),
            ));
        }
        let mut markers = Vec::with_capacity(n);
        for m in 0..n {
            let mut p = [f64::NAN; 3];
            for (k, c) in p.iter_mut().enumerate() {
                let t = cols[2 + 3 * m + k].trim();
                if !t.is_empty() {
                    *c = t.parse().map_err(|_| {
                        bad(
                            i + 1,
                            format!(
                                "`{t}` ({} {}) is not a number",
                                labels[m],
                                ["X", "Y", "Z"][k]
                            ),
                        )
                    })?;
                }
            }
            markers.push(p);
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

    #[test]
    fn round_trip_exact_with_a_gap() {
        let mut d = MarkerData {
            labels: vec!["SK01".into(), "B001".into(), "LP01".into()],
            rate: 50.0,
            units: "mm".into(),
            frames: vec![vec![[1.0 / 3.0, -2.5, 1e-7]; 3]; 4],
        };
        d.frames[2][1] = [f64::NAN; 3];
        let text = trc_string(&d, "m.trc");
        let back = parse_trc(&text, Path::new("m.trc")).unwrap();
        assert_eq!(back.labels, d.labels);
        assert_eq!((back.rate, back.units.as_str()), (50.0, "mm"));
        assert_eq!(back.frames.len(), 4);
        assert!(back.frames[2][1][0].is_nan());
        assert_eq!(back.frames[3], d.frames[3]);
        let broken = text.replace("\t-2.5", "\tabc");
        let e = parse_trc(&broken, Path::new("m.trc"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.trc, line 7") && e.contains("abc"), "{e}");
    }

    /// Found by fuzzing: a negative (or zero, NaN, infinite) DataRate was taken as the rate.
    #[test]
    fn a_rate_that_is_not_positive_is_an_error() {
        let d = MarkerData {
            labels: vec!["A".into()],
            rate: 50.0,
            units: "mm".into(),
            frames: vec![vec![[1.0, 2.0, 3.0]]],
        };
        let text = trc_string(&d, "m.trc");
        for bad in ["-99", "0", "NaN", "inf"] {
            let broken = text.replacen("50\t50", &format!("{bad}\t50"), 1);
            let e = parse_trc(&broken, Path::new("m.trc"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("m.trc, line 3") && e.contains("DataRate"),
                "{bad}: {e}"
            );
        }
    }
}
