//! The linear map from the six parameters to a clone's FAPs (FAP ≈ F·a), its use to write a FAP
//! stream and its least-squares inverse to read one.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::model::clone::{read_speaker_file, validate_file, validate_mesh, CloneError, SKIN};
use crate::model::glb::{read_glb, GlbError};
use crate::model::mesh::Part;
use crate::model::speaker::{Fapu, SpeakerFile};
use crate::params::{Param, Params, N_PARAMS};

use super::file::{FapFile, FapFileError, FapFrame};

/// The distance a FAP is measured in: one unit is the distance on the neutral face / 1024.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FapUnit {
    /// Mouth–nose separation (MNS0 / 1024).
    Mns,
    /// Mouth width (MW0 / 1024).
    Mw,
}

impl FapUnit {
    /// Millimetres per FAP unit on a face with these FAPU distances.
    pub fn mm(self, fapu: &Fapu) -> f64 {
        match self {
            FapUnit::Mns => fapu.mns0 / 1024.0,
            FapUnit::Mw => fapu.mw0 / 1024.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            FapUnit::Mns => "MNS",
            FapUnit::Mw => "MW",
        }
    }
}

/// One low-level FAP that the jaw, the lips and the chin move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FapDef {
    /// The FAP number (1 … 68).
    pub number: u8,
    pub name: &'static str,
    /// The FDP (feature point) it moves.
    pub fdp: &'static str,
    /// The direction of positive motion in the bite-plane frame (x left, y up, z forward).
    pub axis: [f64; 3],
    pub unit: FapUnit,
}

const DOWN: [f64; 3] = [0.0, -1.0, 0.0];
const UP: [f64; 3] = [0.0, 1.0, 0.0];
const LEFT: [f64; 3] = [1.0, 0.0, 0.0];
const RIGHT: [f64; 3] = [-1.0, 0.0, 0.0];
const FORWARD: [f64; 3] = [0.0, 0.0, 1.0];

const fn fap(
    number: u8,
    name: &'static str,
    fdp: &'static str,
    axis: [f64; 3],
    unit: FapUnit,
) -> FapDef {
    FapDef {
        number,
        name,
        fdp,
        axis,
        unit,
    }
}

/// The FAPs this crate writes and reads (ISO/IEC 14496-2 Annex C; the table in the module doc).
pub const FAPS: [FapDef; 25] = [
    fap(3, "open_jaw", "2.1", DOWN, FapUnit::Mns),
    fap(4, "lower_t_midlip", "2.2", DOWN, FapUnit::Mns),
    fap(5, "raise_b_midlip", "2.3", UP, FapUnit::Mns),
    fap(6, "stretch_l_cornerlip", "2.4", LEFT, FapUnit::Mw),
    fap(7, "stretch_r_cornerlip", "2.5", RIGHT, FapUnit::Mw),
    fap(8, "lower_t_lip_lm", "2.6", DOWN, FapUnit::Mns),
    fap(9, "lower_t_lip_rm", "2.7", DOWN, FapUnit::Mns),
    fap(10, "raise_b_lip_lm", "2.8", UP, FapUnit::Mns),
    fap(11, "raise_b_lip_rm", "2.9", UP, FapUnit::Mns),
    fap(12, "raise_l_cornerlip", "2.4", UP, FapUnit::Mns),
    fap(13, "raise_r_cornerlip", "2.5", UP, FapUnit::Mns),
    fap(14, "thrust_jaw", "2.1", FORWARD, FapUnit::Mns),
    fap(15, "shift_jaw", "2.1", RIGHT, FapUnit::Mw),
    fap(16, "push_b_lip", "2.3", FORWARD, FapUnit::Mns),
    fap(17, "push_t_lip", "2.2", FORWARD, FapUnit::Mns),
    fap(51, "lower_t_midlip_o", "8.1", DOWN, FapUnit::Mns),
    fap(52, "raise_b_midlip_o", "8.2", UP, FapUnit::Mns),
    fap(53, "stretch_l_cornerlip_o", "8.3", LEFT, FapUnit::Mw),
    fap(54, "stretch_r_cornerlip_o", "8.4", RIGHT, FapUnit::Mw),
    fap(55, "lower_t_lip_lm_o", "8.5", DOWN, FapUnit::Mns),
    fap(56, "lower_t_lip_rm_o", "8.6", DOWN, FapUnit::Mns),
    fap(57, "raise_b_lip_lm_o", "8.7", UP, FapUnit::Mns),
    fap(58, "raise_b_lip_rm_o", "8.8", UP, FapUnit::Mns),
    fap(59, "raise_l_cornerlip_o", "8.3", UP, FapUnit::Mns),
    fap(60, "raise_r_cornerlip_o", "8.4", UP, FapUnit::Mns),
];

/// The definition of FAP `number`, when it is one this crate uses.
pub fn fap_def(number: u8) -> Option<&'static FapDef> {
    FAPS.iter().find(|f| f.number == number)
}

/// The parameters a FAP stream can carry: all but the larynx, which no FAP describes.
pub const IMPORTED: [Param; 5] = crate::params::FACE;

/// Why a clone cannot be mapped to FAPs, or a FAP file cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum FapError {
    #[error(transparent)]
    File(#[from] FapFileError),
    #[error(transparent)]
    Clone(#[from] CloneError),
    #[error(transparent)]
    Glb(#[from] GlbError),
    #[error("{}: no `fapu` and the feature points {missing} needed to measure it are missing (expected {needed})", path.display())]
    MissingFdp {
        path: PathBuf,
        missing: String,
        needed: String,
    },
    #[error("{}: `fapu` {what}", path.display())]
    BadFapu { path: PathBuf, what: String },
    #[error("{}: the clone has none of the feature points the jaw and lip FAPs use (expected some of {needed})", path.display())]
    NoFaps { path: PathBuf, needed: String },
}

/// The feature points [`measure_fapu`] reads.
pub const FAPU_FDPS: [&str; 12] = [
    "3.1", "3.2", "3.3", "3.4", "3.7", "3.8", "3.11", "3.12", "9.15", "2.2", "8.3", "8.4",
];

/// The FAPU distances measured on the neutral skin from the FDPs (mm), the way the MPEG-4
/// standard defines them:
/// - ES0, eye separation: x distance between the eye centres, each the pupil (3.5 / 3.6) when the
///   clone has it, else the midpoint of the eye's corners (3.7 and 3.11, 3.8 and 3.12);
/// - IRISD0, iris diameter: the lid separation, mean of 3.1 − 3.3 and 3.2 − 3.4 in y;
/// - ENS0, eye–nose separation: y of the eye centres' midpoint minus y of the nose base 9.15;
/// - MNS0, mouth–nose separation: y of 9.15 minus y of the upper inner lip middle 2.2;
/// - MW0, mouth width: x of the left outer lip corner 8.3 minus x of the right one 8.4.
pub fn measure_fapu(file: &SpeakerFile, skin: &Part, path: &Path) -> Result<Fapu, FapError> {
    let at = |name: &str| -> Option<[f64; 3]> {
        let v = *file.feature_points.get(name)? as usize;
        let p = skin.positions.get(v)?;
        Some([p[0] as f64, p[1] as f64, p[2] as f64])
    };
    let missing: Vec<&str> = FAPU_FDPS.into_iter().filter(|n| at(n).is_none()).collect();
    if !missing.is_empty() {
        return Err(FapError::MissingFdp {
            path: path.to_path_buf(),
            missing: missing.join(", "),
            needed: FAPU_FDPS.join(", "),
        });
    }
    let p = |n: &str| at(n).expect("checked above");
    let mid = |a: [f64; 3], b: [f64; 3]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    let left = at("3.5").map_or_else(|| mid(p("3.7"), p("3.11")), |q| [q[0], q[1]]);
    let right = at("3.6").map_or_else(|| mid(p("3.8"), p("3.12")), |q| [q[0], q[1]]);
    let fapu = Fapu {
        es0: left[0] - right[0],
        irisd0: ((p("3.1")[1] - p("3.3")[1]) + (p("3.2")[1] - p("3.4")[1])) / 2.0,
        ens0: (left[1] + right[1]) / 2.0 - p("9.15")[1],
        mns0: p("9.15")[1] - p("2.2")[1],
        mw0: p("8.3")[0] - p("8.4")[0],
    };
    check_fapu(&fapu, path)?;
    Ok(fapu)
}

fn check_fapu(f: &Fapu, path: &Path) -> Result<(), FapError> {
    for (name, v) in [
        ("es0", f.es0),
        ("irisd0", f.irisd0),
        ("ens0", f.ens0),
        ("mns0", f.mns0),
        ("mw0", f.mw0),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(FapError::BadFapu {
                path: path.to_path_buf(),
                what: format!("{name} = {v} mm; expected a positive distance"),
            });
        }
    }
    Ok(())
}

/// One FAP of a clone: its definition, the skin vertex of its FDP and its gain per parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct FapRow {
    pub def: &'static FapDef,
    pub vertex: u32,
    /// FAP units per unit of each parameter: (A_k\[vertex\] · axis) / (FAPU / 1024).
    pub gains: Params,
}

/// A clone's FAPs as a linear function of the six parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct FapMap {
    /// The FAPs whose FDP the clone has, in FAP order.
    pub rows: Vec<FapRow>,
    pub fapu: Fapu,
    /// True when `speaker.ron` has no `fapu` and it was measured with [`measure_fapu`].
    pub fapu_measured: bool,
}

/// A FAP stream read onto a clone.
#[derive(Clone, Debug, PartialEq)]
pub struct Imported {
    /// (time, parameters) per frame of the file; the larynx is 0.
    pub rows: Vec<(f64, Params)>,
    /// The FAPs of the file that drove the fit.
    pub used: BTreeSet<u8>,
    /// The FAPs of the file that were ignored (other FAPs, or ones whose FDP the clone lacks;
    /// 1 and 2 stand for viseme and expression).
    pub ignored: BTreeSet<u8>,
    /// RMS of the least-squares residual over all fitted values, in FAP units.
    pub residual_rms: f64,
}

impl FapMap {
    /// The map of a clone from its `speaker.ron` and its skin (`path` names the clone in messages).
    pub fn new(file: &SpeakerFile, skin: &Part, path: &Path) -> Result<FapMap, FapError> {
        let (fapu, fapu_measured) = match file.fapu {
            Some(f) => {
                check_fapu(&f, path)?;
                (f, false)
            }
            None => (measure_fapu(file, skin, path)?, true),
        };
        let mut rows = Vec::new();
        for def in &FAPS {
            let Some(&v) = file.feature_points.get(def.fdp) else {
                continue;
            };
            if v as usize >= skin.positions.len() || skin.targets.len() != N_PARAMS {
                continue;
            }
            let per_unit = def.unit.mm(&fapu);
            let gains = std::array::from_fn(|k| {
                let d = skin.targets[k].deltas[v as usize];
                (0..3).map(|i| d[i] as f64 * def.axis[i]).sum::<f64>() / per_unit
            });
            rows.push(FapRow {
                def,
                vertex: v,
                gains,
            });
        }
        if rows.is_empty() {
            let mut fdps: Vec<&str> = FAPS.iter().map(|f| f.fdp).collect();
            fdps.sort();
            fdps.dedup();
            return Err(FapError::NoFaps {
                path: path.to_path_buf(),
                needed: fdps.join(", "),
            });
        }
        Ok(FapMap {
            rows,
            fapu,
            fapu_measured,
        })
    }

    /// The map of the clone in `dir` (its `speaker.ron` and `clone.glb`, checked as
    /// [`crate::model::SpeakerClone::load`] checks them; the textures are not needed).
    pub fn load(dir: &Path) -> Result<FapMap, FapError> {
        if !dir.is_dir() {
            return Err(CloneError::NotADirectory(dir.to_path_buf()).into());
        }
        let ron = dir.join("speaker.ron");
        let file = read_speaker_file(&ron)?;
        let glb = dir.join("clone.glb");
        if !glb.is_file() {
            return Err(CloneError::Missing {
                path: glb,
                what: "its mesh, clone.glb (skin, teeth, tongue, eyes)".into(),
            }
            .into());
        }
        let mesh = read_glb(&glb)?;
        validate_mesh(&mesh, &glb)?;
        let skin = mesh.part(SKIN).expect("validate_mesh checked the skin");
        validate_file(&file, &ron, skin.vertex_count())?;
        FapMap::new(&file, skin, &ron)
    }

    /// The FAP values (in their units, unrounded) for parameters `a`.
    pub fn faps(&self, a: &Params) -> Vec<(u8, f64)> {
        self.rows
            .iter()
            .map(|r| (r.def.number, crate::params::dot(&r.gains, a)))
            .collect()
    }

    /// A FAP stream with one frame per row (frame k for row k), every FAP of the map in each,
    /// rounded to integers as the format stores them.
    pub fn export(&self, rows: &[Params], fps: f64, name: &str) -> FapFile {
        let frames = rows
            .iter()
            .enumerate()
            .map(|(k, a)| {
                let mut f = FapFrame::new(k as u32);
                for (n, v) in self.faps(a) {
                    f.values.insert(n, v.round());
                }
                f
            })
            .collect();
        FapFile {
            name: name.to_string(),
            fps,
            n_frames: rows.len() as u32,
            frames,
        }
    }

    /// The parameters that best explain the FAPs given (least squares over the FAPs the map has;
    /// the rest are ignored). The larynx stays 0; a parameter the given FAPs do not move stays 0
    /// too (the minimum-norm solution).
    pub fn solve(&self, values: &BTreeMap<u8, f64>) -> (Params, f64, usize) {
        const M: usize = IMPORTED.len();
        let mut n = [[0.0; M]; M];
        let mut b = [0.0; M];
        let mut used = Vec::new();
        for r in &self.rows {
            let Some(&v) = values.get(&r.def.number) else {
                continue;
            };
            let g: [f64; M] = std::array::from_fn(|i| r.gains[IMPORTED[i].index()]);
            for i in 0..M {
                b[i] += g[i] * v;
                for j in 0..M {
                    n[i][j] += g[i] * g[j];
                }
            }
            used.push((g, v));
        }
        let x = pinv_solve(n, b);
        let mut a = [0.0; N_PARAMS];
        for (i, p) in IMPORTED.iter().enumerate() {
            a[p.index()] = x[i];
        }
        let sse = used
            .iter()
            .map(|(g, v)| (g.iter().zip(&x).map(|(g, x)| g * x).sum::<f64>() - v).powi(2))
            .sum();
        (a, sse, used.len())
    }

    /// Every frame of `file` solved onto this clone.
    pub fn import(&self, file: &FapFile) -> Imported {
        let ours: BTreeSet<u8> = self.rows.iter().map(|r| r.def.number).collect();
        let mut used = BTreeSet::new();
        let mut ignored = BTreeSet::new();
        let (mut sse, mut count) = (0.0, 0usize);
        let mut rows = Vec::with_capacity(file.frames.len());
        for f in &file.frames {
            if f.viseme.is_some() {
                ignored.insert(1);
            }
            if f.expression.is_some() {
                ignored.insert(2);
            }
            for &n in f.values.keys() {
                if ours.contains(&n) {
                    used.insert(n);
                } else {
                    ignored.insert(n);
                }
            }
            let (a, e, c) = self.solve(&f.values);
            sse += e;
            count += c;
            rows.push((f.number as f64 / file.fps, a));
        }
        Imported {
            rows,
            used,
            ignored,
            residual_rms: if count > 0 {
                (sse / count as f64).sqrt()
            } else {
                0.0
            },
        }
    }
}

/// x = N⁺ b for a symmetric positive semi-definite N (eigenvalues below 1e-10 of the largest
/// count as zero, which gives the minimum-norm solution; zero when N is).
fn pinv_solve<const M: usize>(n: [[f64; M]; M], b: [f64; M]) -> [f64; M] {
    let flat: Vec<f64> = n.iter().flatten().copied().collect();
    crate::linalg::solve_psd(M, flat, &b, 1e-10).map_or([0.0; M], |x| std::array::from_fn(|i| x[i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinv_solves_a_full_rank_system_and_a_singular_one() {
        let n = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let want = [1.0, -2.0, 0.5];
        let b: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| n[i][j] * want[j]).sum());
        let x = pinv_solve(n, b);
        for i in 0..3 {
            assert!((x[i] - want[i]).abs() < 1e-10, "{x:?}");
        }
        // Third unknown unobserved: minimum norm leaves it at 0.
        let n = [[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 0.0]];
        let x = pinv_solve(n, [3.0, 3.0, 0.0]);
        assert!((x[0] - 1.0).abs() < 1e-10 && (x[1] - 1.0).abs() < 1e-10 && x[2] == 0.0);
    }

    #[test]
    fn the_table_follows_the_standard() {
        // Positive open_jaw is down, in MNS; stretch_l is to the speaker's left (+x), in MW.
        assert_eq!(fap_def(3).unwrap().axis, DOWN);
        assert_eq!(fap_def(3).unwrap().unit, FapUnit::Mns);
        assert_eq!(fap_def(53).unwrap().axis, LEFT);
        assert_eq!(fap_def(15).unwrap().unit, FapUnit::Mw);
        let mut numbers: Vec<u8> = FAPS.iter().map(|f| f.number).collect();
        numbers.dedup();
        assert_eq!(numbers.len(), FAPS.len());
        assert!(fap_def(31).is_none());
    }
}
