//! A phoneme script turned into the six parameters over time ([`Trajectory`]): the segments
//! with their targets and dominance constants, evaluated in closed form at any time (the model is
//! described in `coarticulation.rs`). [`ParamSource`] is what `render`/`play` consume; a
//! trajectory CSV read back (`csv.rs`) is one too.

use std::path::Path;
use std::sync::Arc;

use crate::model::mouth::ContactModel;
use crate::params::{Param, Params, NEUTRAL, N_PARAMS};

use super::alphabet::to_sampa;
use super::coarticulation::{falloff, smoothstep, CoarticulationModel, REACH_HALVES};
use super::inventory::{self, Class};
use super::script::{validate, PhonemeScript, ScriptError};
use super::targets::{TargetError, TargetTable, Warnings};

/// Parameters as a function of time: a trajectory built from a script, or one read from a CSV.
pub trait ParamSource {
    /// The parameters at time `t` (seconds).
    fn at(&self, t: f64) -> Params;
    /// The end of the source in seconds (it starts at 0).
    fn duration(&self) -> f64;
    /// The cores of the bilabial closures ([p b m]: the lips shut), `(start, end)` in seconds,
    /// when the source knows them (a trajectory built from a script); none otherwise.
    fn lip_closures(&self) -> Vec<(f64, f64)> {
        Vec::new()
    }
    /// Rows k = 0 … ⌈duration·fps⌉ − 1 at t = k/fps (docs/ARCHITECTURE.md, "Trajectory CSV").
    fn sample(&self, fps: f64) -> Vec<(f64, Params)> {
        (0..frame_count(self.duration(), fps))
            .map(|k| {
                let t = k as f64 / fps;
                (t, self.at(t))
            })
            .collect()
    }
}

impl<T: ParamSource + ?Sized> ParamSource for &T {
    fn at(&self, t: f64) -> Params {
        (**self).at(t)
    }
    fn duration(&self) -> f64 {
        (**self).duration()
    }
    fn lip_closures(&self) -> Vec<(f64, f64)> {
        (**self).lip_closures()
    }
}

impl<T: ParamSource + ?Sized> ParamSource for Box<T> {
    fn at(&self, t: f64) -> Params {
        (**self).at(t)
    }
    fn duration(&self) -> f64 {
        (**self).duration()
    }
    fn lip_closures(&self) -> Vec<(f64, f64)> {
        (**self).lip_closures()
    }
}

/// ⌈duration·fps⌉, forgiving the rounding of a product that should be a whole number (a 2.3 s
/// script at 100 fps has 230 frames, not 231).
pub fn frame_count(duration: f64, fps: f64) -> usize {
    if !(duration > 0.0 && fps > 0.0 && duration.is_finite() && fps.is_finite()) {
        return 0;
    }
    let x = duration * fps;
    let r = x.round();
    if (x - r).abs() <= 1e-9 * x.max(1.0) {
        r as usize
    } else {
        x.ceil() as usize
    }
}

/// One segment of the blend.
#[derive(Clone, Debug)]
struct Segment {
    start: f64,
    end: f64,
    target: Params,
    alpha: Params,
    /// The core [lo, hi] on which the dominance is full, per parameter.
    lo: Params,
    hi: Params,
    /// 1 / half-distance before and after the core.
    inv_ant: Params,
    inv_car: Params,
    exponent: f64,
    /// Outside [reach_lo, reach_hi] every dominance of the segment is 0.
    reach_lo: f64,
    reach_hi: f64,
}

impl Segment {
    #[inline]
    fn dominance(&self, p: usize, t: f64) -> f64 {
        let x = if t < self.lo[p] {
            (self.lo[p] - t) * self.inv_ant[p]
        } else if t > self.hi[p] {
            (t - self.hi[p]) * self.inv_car[p]
        } else {
            0.0
        };
        self.alpha[p] * falloff(x, self.exponent)
    }
}

/// An enforced target (closure, labiodental contact) for one parameter.
#[derive(Clone, Debug)]
struct Enforced {
    lo: f64,
    hi: f64,
    target: f64,
    /// Half-width of the pull's fall-off beyond the core.
    reach: f64,
}

impl Enforced {
    #[inline]
    fn weight(&self, t: f64) -> f64 {
        let d = if t < self.lo {
            self.lo - t
        } else if t > self.hi {
            t - self.hi
        } else {
            0.0
        };
        1.0 - smoothstep(d / self.reach)
    }
}

/// A labelled interval of the script, for plots and reports.
#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    /// As written in the script.
    pub label: String,
    /// The SAMPA key whose target was used.
    pub sampa: String,
    pub start: f64,
    pub end: f64,
}

/// How to build a trajectory.
#[derive(Clone, Debug, Default)]
pub struct BuildOptions {
    /// Map unknown phonemes by class instead of failing; [`Trajectory::warnings`] then holds
    /// one line per symbol, for the caller to show.
    pub lenient: bool,
}

/// Why a script cannot become a trajectory.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Target(#[from] TargetError),
    /// A script built in memory that breaks the rules the readers check.
    #[error(transparent)]
    Script(#[from] ScriptError),
}

/// The six parameters over a script's time, evaluated on demand.
#[derive(Clone, Debug)]
pub struct Trajectory {
    segments: Vec<Segment>,
    /// The farthest any segment reaches before its start / after its end.
    reach_before: f64,
    reach_after: f64,
    enforced: [Vec<Enforced>; N_PARAMS],
    enforce_reach: f64,
    rest_floor: f64,
    duration: f64,
    labels: Vec<Label>,
    warnings: Vec<String>,
    /// Cores of the segments whose contact the speaker's geometry enforces, per kind.
    contact_spans: [Vec<Enforced>; 3],
    contacts: Option<Arc<ContactModel>>,
}

/// The contacts a segment can ask of the mouth.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Contact {
    /// [p b m]: the lips closed, slightly compressed.
    Lips = 0,
    /// [f v]: the lower lip on the upper incisors' edge.
    LabioDental = 1,
    /// A pause long enough to rest in: the lips lightly closed (unless the neutral is open).
    Rest = 2,
}

/// Pauses at least this long (s) close the lips lightly.
pub const REST_PAUSE: f64 = 0.15;

/// A neutral whose midline gap is wider than this (mm) was recorded open: rest keeps it so.
pub const OPEN_NEUTRAL_MM: f64 = 2.5;

/// A segment before its dominance is set up.
struct Raw {
    start: f64,
    end: f64,
    sampa: String,
    class: Class,
    target: Params,
}

impl Trajectory {
    /// Builds the trajectory of a script with a speaker's targets and coarticulation model.
    pub fn new(
        script: &PhonemeScript,
        targets: &TargetTable,
        model: &CoarticulationModel,
        opts: &BuildOptions,
    ) -> Result<Trajectory, BuildError> {
        let lines: Vec<usize> = (1..=script.phones.len()).collect();
        validate(Path::new("<script in memory>"), &script.phones, &lines)?;
        let mut warned = Warnings::default();
        let mut raws: Vec<Raw> = Vec::with_capacity(script.phones.len() + 2);
        let mut labels = Vec::with_capacity(script.phones.len());
        let pause = |start: f64, end: f64| Raw {
            start,
            end,
            sampa: "_".into(),
            class: Class::Pause,
            target: NEUTRAL,
        };
        let mut t = 0.0f64;
        for ph in &script.phones {
            if ph.start > t + 1e-9 {
                raws.push(pause(t, ph.start));
            }
            let sampa = to_sampa(&ph.phone, script.alphabet, &script.language);
            let info = inventory::info(&sampa);
            if let Some((a, b)) = info.and_then(|i| i.parts) {
                // A diphthong glides from its first vowel to its second: two half segments.
                let mid = ph.centre();
                for (s, e, part) in [(ph.start, mid, a), (mid, ph.end, b)] {
                    let r = targets.resolve(&ph.phone, part, s, opts.lenient, &mut warned)?;
                    raws.push(Raw {
                        start: s,
                        end: e,
                        sampa: r.sampa,
                        class: r.class,
                        target: r.params,
                    });
                }
                labels.push(Label {
                    label: ph.phone.clone(),
                    sampa,
                    start: ph.start,
                    end: ph.end,
                });
            } else {
                let r = targets.resolve(&ph.phone, &sampa, ph.start, opts.lenient, &mut warned)?;
                labels.push(Label {
                    label: ph.phone.clone(),
                    sampa: r.sampa.clone(),
                    start: ph.start,
                    end: ph.end,
                });
                raws.push(Raw {
                    start: ph.start,
                    end: ph.end,
                    sampa: r.sampa,
                    class: r.class,
                    target: r.params,
                });
            }
            t = t.max(ph.end);
        }
        let warnings = warned.lines;
        Ok(Trajectory::from_raw(raws, labels, warnings, model, t))
    }

    fn from_raw(
        raws: Vec<Raw>,
        labels: Vec<Label>,
        warnings: Vec<String>,
        model: &CoarticulationModel,
        duration: f64,
    ) -> Trajectory {
        let edge = model.plateau_edge;
        let mut segments = Vec::with_capacity(raws.len());
        // End of the last vowel or pause seen, for the look-ahead across consonants.
        let mut last_open_end: Option<f64> = None;
        let mut previous_is_consonant = false;
        for r in &raws {
            let d = model.dominance(&r.sampa, r.class);
            let centre = 0.5 * (r.start + r.end);
            let half = (0.5 * (r.end - r.start) - edge).max(0.0);
            let mut lo = [centre - half; N_PARAMS];
            let hi = [centre + half; N_PARAMS];
            let mut inv_ant = d.anticipation.map(|h| 1.0 / h);
            let inv_car = d.carryover.map(|h| 1.0 / h);
            if model.lookahead_classes.contains(&r.class) && previous_is_consonant {
                if let Some(open_end) = last_open_end {
                    for p in &model.lookahead_params {
                        let i = p.index();
                        let onset =
                            (open_end + model.lookahead_onset).max(lo[i] - model.lookahead_max);
                        if onset < lo[i] {
                            lo[i] = onset;
                            inv_ant[i] = 1.0 / model.lookahead_rise;
                        }
                    }
                }
            }
            let mut reach_lo = f64::INFINITY;
            let mut reach_hi = f64::NEG_INFINITY;
            for i in 0..N_PARAMS {
                reach_lo = reach_lo.min(lo[i] - REACH_HALVES / inv_ant[i]);
                reach_hi = reach_hi.max(hi[i] + REACH_HALVES / inv_car[i]);
            }
            segments.push(Segment {
                start: r.start,
                end: r.end,
                target: r.target,
                alpha: d.magnitude,
                lo,
                hi,
                inv_ant,
                inv_car,
                exponent: d.exponent,
                reach_lo,
                reach_hi,
            });
            if r.class.is_consonant() {
                previous_is_consonant = true;
            } else {
                previous_is_consonant = false;
                last_open_end = Some(r.end);
            }
        }
        let reach_before = segments
            .iter()
            .map(|s| s.start - s.reach_lo)
            .fold(0.0, f64::max);
        let reach_after = segments
            .iter()
            .map(|s| s.reach_hi - s.end)
            .fold(0.0, f64::max);
        // Enforced targets, per parameter, in time order; each pull is narrowed so that it
        // fades before the next enforced core (so the pulls never add up beyond 1).
        let mut enforced: [Vec<Enforced>; N_PARAMS] = Default::default();
        for p in Param::ALL {
            let i = p.index();
            let list: Vec<(f64, f64, f64)> = raws
                .iter()
                .zip(&segments)
                .filter(|(r, _)| model.enforced(r.class, p))
                .map(|(_, s)| (s.lo[i], s.hi[i], s.target[i]))
                .collect();
            for (k, &(lo, hi, target)) in list.iter().enumerate() {
                let mut reach = model.enforce_reach;
                if k > 0 {
                    reach = reach.min(lo - list[k - 1].1);
                }
                if k + 1 < list.len() {
                    reach = reach.min(list[k + 1].0 - hi);
                }
                enforced[i].push(Enforced {
                    lo,
                    hi,
                    target,
                    reach: reach.max(1e-6),
                });
            }
        }
        let mut contact_spans: [Vec<Enforced>; 3] = Default::default();
        let kind = |r: &Raw| match r.class {
            Class::Bilabial => Some(Contact::Lips),
            Class::Labiodental => Some(Contact::LabioDental),
            Class::Pause if r.end - r.start >= REST_PAUSE => Some(Contact::Rest),
            _ => None,
        };
        for c in [Contact::Lips, Contact::LabioDental, Contact::Rest] {
            let list: Vec<(f64, f64)> = raws
                .iter()
                .zip(&segments)
                .filter(|(r, _)| kind(r) == Some(c))
                .map(|(r, s)| {
                    if c == Contact::Rest {
                        // A pause rests only in its middle, away from the phones around it.
                        let m = 0.5 * (r.start + r.end);
                        let h = (0.5 * (r.end - r.start) - 0.08).max(0.0);
                        (m - h, m + h)
                    } else {
                        let i = Param::LipOpening.index();
                        (s.lo[i], s.hi[i])
                    }
                })
                .collect();
            for (k, &(lo, hi)) in list.iter().enumerate() {
                let mut reach = model.enforce_reach;
                if k > 0 {
                    reach = reach.min(lo - list[k - 1].1);
                }
                if k + 1 < list.len() {
                    reach = reach.min(list[k + 1].0 - hi);
                }
                contact_spans[c as usize].push(Enforced {
                    lo,
                    hi,
                    target: 0.0,
                    reach: reach.max(1e-6),
                });
            }
        }
        Trajectory {
            segments,
            reach_before,
            reach_after,
            enforced,
            enforce_reach: model.enforce_reach,
            rest_floor: model.rest_floor,
            duration,
            labels,
            warnings,
            contact_spans,
            contacts: None,
        }
    }

    /// The same trajectory with the speaker's contacts solved on its own geometry: at the core
    /// of every [p b m] the lips meet, at every [f v] the lower lip reaches the upper incisors,
    /// long pauses rest with the lips lightly closed, and the lips never cross.
    pub fn with_contacts(mut self, contacts: Arc<ContactModel>) -> Trajectory {
        self.contacts = Some(contacts);
        self
    }

    /// The pull of a contact kind at `t` (1 on a core, fading over the reach).
    fn contact_weight(&self, c: Contact, t: f64) -> f64 {
        let list = &self.contact_spans[c as usize];
        let j0 = list.partition_point(|e| e.hi < t - self.enforce_reach);
        let mut k = 0.0;
        for e in &list[j0..] {
            if e.lo > t + self.enforce_reach {
                break;
            }
            k += e.weight(t);
        }
        k.min(1.0)
    }

    /// The cores of the bilabial closures, `(start, end)` in seconds, in time order.
    pub fn bilabial_closures(&self) -> Vec<(f64, f64)> {
        self.contact_spans[Contact::Lips as usize]
            .iter()
            .map(|e| (e.lo, e.hi))
            .collect()
    }

    /// The script's labelled intervals (as written, with the SAMPA key used).
    pub fn labels(&self) -> &[Label] {
        &self.labels
    }

    /// One line per unknown symbol mapped by class under `--lenient`.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The blend of the targets at `t`, before enforcement.
    fn blend(&self, t: f64) -> Params {
        let i0 = self
            .segments
            .partition_point(|s| s.end < t - self.reach_after);
        let i1 = self
            .segments
            .partition_point(|s| s.start <= t + self.reach_before);
        let mut num = [0.0; N_PARAMS];
        let mut den = [self.rest_floor; N_PARAMS];
        for s in &self.segments[i0..i1.max(i0)] {
            if t < s.reach_lo || t > s.reach_hi {
                continue;
            }
            for p in 0..N_PARAMS {
                let d = s.dominance(p, t);
                num[p] += d * s.target[p];
                den[p] += d;
            }
        }
        let mut out = [0.0; N_PARAMS];
        for p in 0..N_PARAMS {
            out[p] = num[p] / den[p];
        }
        out
    }
}

impl ParamSource for Trajectory {
    fn at(&self, t: f64) -> Params {
        let mut x = self.blend(t);
        for (p, list) in self.enforced.iter().enumerate() {
            if list.is_empty() {
                continue;
            }
            let j0 = list.partition_point(|e| e.hi < t - self.enforce_reach);
            let mut k_sum = 0.0;
            let mut acc = 0.0;
            for e in &list[j0..] {
                if e.lo > t + self.enforce_reach {
                    break;
                }
                let k = e.weight(t);
                k_sum += k;
                acc += k * e.target;
            }
            if k_sum > 0.0 {
                x[p] = if k_sum <= 1.0 {
                    (1.0 - k_sum) * x[p] + acc
                } else {
                    acc / k_sum
                };
            }
        }
        if let Some(c) = &self.contacts {
            let rest = self.contact_weight(Contact::Rest, t);
            if rest > 0.0 && c.neutral_gap <= OPEN_NEUTRAL_MM {
                x = c.close_lips(&x, rest);
            }
            x = c.close_lips_uncrossed(&x, self.contact_weight(Contact::Lips, t));
            x = c.labiodental_uncrossed(&x, self.contact_weight(Contact::LabioDental, t));
            x = c.guard(&x);
        }
        x
    }

    fn lip_closures(&self) -> Vec<(f64, f64)> {
        self.bilabial_closures()
    }
    fn duration(&self) -> f64 {
        self.duration
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_counts() {
        assert_eq!(frame_count(2.3, 100.0), 230);
        assert_eq!(frame_count(0.1 + 0.2, 10.0), 3);
        assert_eq!(frame_count(2.305, 100.0), 231);
        assert_eq!(frame_count(0.0, 100.0), 0);
        assert_eq!(frame_count(1.0, 0.0), 0);
        assert_eq!(frame_count(0.001, 100.0), 1);
    }
}
