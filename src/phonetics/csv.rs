//! The trajectory CSV (docs/ARCHITECTURE.md): header
//! `time,jaw_open,jaw_advance,lip_protrusion,lip_opening,lip_raise,larynx`, one row per frame
//! k = 0 … ⌈duration·fps⌉ − 1 at t = k/fps. Written from any [`ParamSource`]'s samples and read
//! back as a [`CsvTrajectory`], itself a `ParamSource` (linear interpolation between rows), so
//! that `render`/`play` take a CSV wherever they take a script.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use crate::params::{Params, NAMES, N_PARAMS};

use super::trajectory::ParamSource;

/// The header line.
pub fn header() -> String {
    format!("time,{}", NAMES.join(","))
}

/// What can be wrong with a trajectory CSV.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    #[error("cannot read or write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}:1: the header is `{found}`; expected `{expected}`", path.display())]
    Header {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("{}:{line}: {found} columns; expected 7 (time and the six parameters)", path.display())]
    Columns {
        path: PathBuf,
        line: usize,
        found: usize,
    },
    #[error("{}:{line}: `{text}` in column `{column}` is not a finite number", path.display())]
    BadNumber {
        path: PathBuf,
        line: usize,
        column: &'static str,
        text: String,
    },
    #[error("{}:{line}: time {time} does not follow the previous row's {previous}; times must increase", path.display())]
    Time {
        path: PathBuf,
        line: usize,
        time: f64,
        previous: f64,
    },
    #[error("{}: no rows after the header", path.display())]
    Empty { path: PathBuf },
    #[error("{}:{line}: {reason}", path.display())]
    Syntax {
        path: PathBuf,
        line: usize,
        reason: String,
    },
}

/// Writes rows (time, params) as the trajectory CSV.
pub fn write_csv<W: Write>(rows: &[(f64, Params)], mut out: W) -> std::io::Result<()> {
    writeln!(out, "{}", header())?;
    for (t, p) in rows {
        write!(out, "{t}")?;
        for v in p {
            write!(out, ",{v:.6}")?;
        }
        writeln!(out)?;
    }
    out.flush()
}

/// Writes rows to a file.
pub fn write_csv_file(rows: &[(f64, Params)], path: &Path) -> Result<(), CsvError> {
    let io = |source| CsvError::Io {
        path: path.to_path_buf(),
        source,
    };
    let f = std::fs::File::create(path).map_err(io)?;
    write_csv(rows, std::io::BufWriter::new(f)).map_err(io)
}

/// A trajectory read from a CSV.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvTrajectory {
    pub times: Vec<f64>,
    pub values: Vec<Params>,
}

/// Reads a trajectory CSV from text (`path` only names it in messages).
pub fn read_csv_from<R: BufRead>(path: &Path, mut input: R) -> Result<CsvTrajectory, CsvError> {
    let io = |source| CsvError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut text = String::new();
    input.read_to_string(&mut text).map_err(io)?;
    let records = crate::csv::parse(&text).map_err(|(line, reason)| CsvError::Syntax {
        path: path.to_path_buf(),
        line,
        reason,
    })?;
    let mut records = records.into_iter();
    let head = records.next();
    let head_clean = head.as_ref().map_or(String::new(), |r| {
        r.cells
            .iter()
            .map(|c| c.trim())
            .collect::<Vec<_>>()
            .join(",")
    });
    if head.as_ref().is_none_or(|r| r.line != 1) || head_clean != header() {
        return Err(CsvError::Header {
            path: path.to_path_buf(),
            found: text
                .lines()
                .next()
                .unwrap_or("")
                .chars()
                .take(120)
                .collect(),
            expected: header(),
        });
    }
    let columns: [&'static str; N_PARAMS + 1] = [
        "time", NAMES[0], NAMES[1], NAMES[2], NAMES[3], NAMES[4], NAMES[5],
    ];
    let mut times = Vec::new();
    let mut values = Vec::new();
    for record in records {
        let line_no = record.line;
        let fields: Vec<&str> = record.cells.iter().map(|c| c.trim()).collect();
        if fields.len() == 1 && fields[0].is_empty() {
            continue;
        }
        if fields.len() != N_PARAMS + 1 {
            return Err(CsvError::Columns {
                path: path.to_path_buf(),
                line: line_no,
                found: fields.len(),
            });
        }
        let mut row = [0.0; N_PARAMS + 1];
        for (k, f) in fields.iter().enumerate() {
            row[k] = f
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| CsvError::BadNumber {
                    path: path.to_path_buf(),
                    line: line_no,
                    column: columns[k],
                    text: f.to_string(),
                })?;
        }
        if let Some(&prev) = times.last() {
            if row[0] <= prev {
                return Err(CsvError::Time {
                    path: path.to_path_buf(),
                    line: line_no,
                    time: row[0],
                    previous: prev,
                });
            }
        }
        times.push(row[0]);
        let mut p = [0.0; N_PARAMS];
        p.copy_from_slice(&row[1..]);
        values.push(p);
    }
    if times.is_empty() {
        return Err(CsvError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(CsvTrajectory { times, values })
}

/// Reads a trajectory CSV file.
pub fn read_csv(path: &Path) -> Result<CsvTrajectory, CsvError> {
    let f = std::fs::File::open(path).map_err(|source| CsvError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_csv_from(path, std::io::BufReader::new(f))
}

impl CsvTrajectory {
    /// The spacing of the rows (the median difference of successive times); 0 for one row.
    pub fn frame_interval(&self) -> f64 {
        let mut d: Vec<f64> = self.times.windows(2).map(|w| w[1] - w[0]).collect();
        if d.is_empty() {
            return 0.0;
        }
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    }
}

impl ParamSource for CsvTrajectory {
    /// Linear interpolation between rows; the first and last rows hold beyond the ends.
    fn at(&self, t: f64) -> Params {
        let n = self.times.len();
        if n == 0 {
            return [0.0; N_PARAMS];
        }
        if t.is_nan() || t <= self.times[0] {
            return self.values[0];
        }
        if t >= self.times[n - 1] {
            return self.values[n - 1];
        }
        let j = self.times.partition_point(|&x| x <= t);
        let (t0, t1) = (self.times[j - 1], self.times[j]);
        let w = (t - t0) / (t1 - t0);
        let (a, b) = (self.values[j - 1], self.values[j]);
        std::array::from_fn(|p| a[p] + w * (b[p] - a[p]))
    }

    /// The last row's time plus one frame interval: row k covers [k/fps, (k+1)/fps), so a CSV
    /// written at some fps and sampled again at that fps gives back the same rows.
    fn duration(&self) -> f64 {
        match self.times.last() {
            Some(&last) => last + self.frame_interval(),
            None => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows() -> Vec<(f64, Params)> {
        (0..5)
            .map(|k| {
                let t = k as f64 / 100.0;
                (t, [t, -t, 2.0 * t, 0.5, 0.0, 1.0 - t])
            })
            .collect()
    }

    #[test]
    fn round_trip_and_interpolation() {
        let mut buf = Vec::new();
        write_csv(&rows(), &mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert!(text.starts_with(
            "time,jaw_open,jaw_advance,lip_protrusion,lip_opening,lip_raise,larynx\n"
        ));
        let c = read_csv_from(Path::new("t.csv"), text.as_bytes()).unwrap();
        assert_eq!(c.times.len(), 5);
        assert!((c.duration() - 0.05).abs() < 1e-12);
        let back = c.sample(100.0);
        assert_eq!(back.len(), 5);
        for ((t, p), (u, q)) in back.iter().zip(rows()) {
            assert!((t - u).abs() < 1e-12);
            for i in 0..N_PARAMS {
                assert!((p[i] - q[i]).abs() < 1e-6);
            }
        }
        let mid = c.at(0.015);
        assert!((mid[0] - 0.015).abs() < 1e-6);
        assert!((mid[5] - 0.985).abs() < 1e-6);
        assert_eq!(c.at(-1.0), c.values[0]);
        assert_eq!(c.at(9.0), c.values[4]);
    }

    #[test]
    fn bad_csv_names_line_and_column() {
        let p = Path::new("t.csv");
        let good = format!("{}\n0,0,0,0,0,0,0\n", header());
        assert!(read_csv_from(p, good.as_bytes()).is_ok());
        let e = read_csv_from(p, "t,a\n".as_bytes()).unwrap_err();
        assert!(matches!(e, CsvError::Header { .. }), "{e}");
        let e = read_csv_from(p, format!("{good}0.01,0,0,x,0,0,0\n").as_bytes()).unwrap_err();
        assert!(e.to_string().starts_with("t.csv:3:"), "{e}");
        assert!(e.to_string().contains("lip_protrusion"), "{e}");
        let e = read_csv_from(p, format!("{good}0.01,0,0\n").as_bytes()).unwrap_err();
        assert!(matches!(e, CsvError::Columns { line: 3, .. }), "{e}");
        let e = read_csv_from(p, format!("{good}0,0,0,0,0,0,0\n").as_bytes()).unwrap_err();
        assert!(matches!(e, CsvError::Time { line: 3, .. }), "{e}");
        let e = read_csv_from(p, format!("{}\n", header()).as_bytes()).unwrap_err();
        assert!(matches!(e, CsvError::Empty { .. }), "{e}");
    }
}
