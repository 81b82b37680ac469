//! MPEG-4 facial animation in and out: FDP feature points, FAPU and FAP streams.
//!
//! A clone carries its FDP feature points (`SpeakerFile::feature_points`, FDP name → skin vertex)
//! and its FAPU distances (`SpeakerFile::fapu`, mm; measured from the FDPs by
//! [`measure_fapu`] when absent). The skin's six morph targets are the parameters' deltas, so the
//! displacement of an FDP for parameters `a` is Σ a_k A_k\[v\]: every FAP is linear in `a`,
//! `FAP = F·a` with `F[j][k] = (A_k[v_j] · axis_j) / (FAPU_j / 1024)`. [`FapMap`] holds F;
//! [`FapMap::export`] writes the stream of a trajectory, [`FapMap::import`] solves each frame for
//! the parameters by least squares over the FAPs present.
//!
//! The FAPs used, from ISO/IEC 14496-2 Annex C (the FAP table: FDP, unit, direction of positive
//! motion), as the Xface player implements them (`XEngine/DeformableGeometry.cpp`,
//! `FAPFile::scaleFAPVect`). Axes are in the bite-plane frame (x to the speaker's left, y up,
//! z forward), which is MPEG-4's face frame; a FAP is the FDP's displacement from the neutral face
//! along the axis, in units of FAPU/1024:
//!
//! | FAP | name | FDP | axis (positive) | unit |
//! |---|---|---|---|---|
//! | 3 | open_jaw | 2.1 chin | −y (down) | MNS |
//! | 4 | lower_t_midlip | 2.2 | −y (down) | MNS |
//! | 5 | raise_b_midlip | 2.3 | +y (up) | MNS |
//! | 6 | stretch_l_cornerlip | 2.4 | +x (left) | MW |
//! | 7 | stretch_r_cornerlip | 2.5 | −x (right) | MW |
//! | 8 / 9 | lower_t_lip_lm / rm | 2.6 / 2.7 | −y (down) | MNS |
//! | 10 / 11 | raise_b_lip_lm / rm | 2.8 / 2.9 | +y (up) | MNS |
//! | 12 / 13 | raise_l / r_cornerlip | 2.4 / 2.5 | +y (up) | MNS |
//! | 14 | thrust_jaw | 2.1 | +z (forward) | MNS |
//! | 15 | shift_jaw | 2.1 | −x (right) | MW |
//! | 16 | push_b_lip | 2.3 | +z (forward) | MNS |
//! | 17 | push_t_lip | 2.2 | +z (forward) | MNS |
//! | 51 | lower_t_midlip_o | 8.1 | −y (down) | MNS |
//! | 52 | raise_b_midlip_o | 8.2 | +y (up) | MNS |
//! | 53 | stretch_l_cornerlip_o | 8.3 | +x (left) | MW |
//! | 54 | stretch_r_cornerlip_o | 8.4 | −x (right) | MW |
//! | 55 / 56 | lower_t_lip_lm_o / rm_o | 8.5 / 8.6 | −y (down) | MNS |
//! | 57 / 58 | raise_b_lip_lm_o / rm_o | 8.7 / 8.8 | +y (up) | MNS |
//! | 59 / 60 | raise_l / r_cornerlip_o | 8.3 / 8.4 | +y (up) | MNS |
//!
//! A FAP is written only where the clone has its FDP (the default speaker has 2.1–2.3 and
//! 8.1–8.8, so FAPs 3–5, 14–17 and 51–60). Unidirectional FAPs (open_jaw, thrust_jaw) are written
//! signed: a jaw closed beyond rest gives a negative open_jaw, which players clamp or follow.
//! The larynx moves no FDP that a FAP describes: an exported stream includes whatever the larynx
//! does to these FDPs, and an import leaves it at rest (0).

pub mod file;
pub mod map;

pub use file::{FapFile, FapFileError, FapFrame, N_FAPS};
pub use map::{
    fap_def, measure_fapu, FapDef, FapError, FapMap, FapRow, FapUnit, Imported, FAPS, IMPORTED,
};
