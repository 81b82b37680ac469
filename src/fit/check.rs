//! `fit --check`: what a session lacks or leaves ambiguous, said before fitting. It reads the
//! session and its marker file as the fit does and lists every finding at once: markers not seen
//! in some configuration (the fit leaves them out), groups left too small by that (fewer than
//! three skull markers, no lower-teeth, lip or throat marker), skull markers that do not move
//! together or one that leaves the others, trajectories that jump further than speech moves the
//! face (swaps, ghosts), feature points the generic head does not know or whose marker is
//! dropped, markers in no group (unlabelled trajectories among them), and missing photos.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::Path;

use super::align::{align, Group};
use super::pipeline::session_file;
use crate::model::generic::HeadFile;
use crate::session::Session;

/// How bad a finding is: an error stops the fit, a warning weakens it, a note informs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    Error,
    Warning,
    Note,
}

/// One thing `--check` found.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    pub severity: Severity,
    /// The `session.ron` field it concerns.
    pub field: String,
    pub what: String,
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
            Severity::Note => "note",
        };
        write!(f, "{s}: `{}`: {}", self.field, self.what)
    }
}

/// Skull markers moving more than this (RMS after the rigid fit, mm) are not rigid with the skull.
const SKULL_RMS_MM: f64 = 1.0;

/// Checks the session at `path` (a directory or its `session.ron`); `generic` is the generic
/// head's directory, for the feature-point names.
pub fn check(path: &Path, generic: &Path) -> Vec<Finding> {
    let path = session_file(path);
    let mut out = Vec::new();
    let session = match Session::load(&path) {
        Ok(s) => s,
        Err(e) => {
            push(&mut out, Severity::Error, "session", e.to_string());
            return out;
        }
    };
    let (data, file_labels) = match session.load_markers_and_labels(&path) {
        Ok(d) => d,
        Err(e) => {
            push(&mut out, Severity::Error, "markers", e.to_string());
            return out;
        }
    };
    let dir = path.parent().unwrap_or(Path::new("."));

    // Gaps: per named marker, the configurations whose frame does not see it.
    let mut gaps: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for c in &session.configurations {
        for (_, name) in session.named_markers() {
            let seen = data
                .index(name)
                .and_then(|col| data.frames.get(c.frame).map(|f| f[col]))
                .is_some_and(|p| p.iter().all(|v| v.is_finite()));
            if !seen {
                let v = gaps.entry(name).or_default();
                if !v.contains(&c.label.as_str()) {
                    v.push(c.label.as_str());
                }
            }
        }
    }
    let bp = &session.bite_plane;
    let bite: BTreeSet<&str> = [&bp.incisor, &bp.left_molar, &bp.right_molar]
        .into_iter()
        .map(String::as_str)
        .collect();
    // One line per group of markers missing from the same configurations.
    let mut grouped: BTreeMap<(bool, &str, &Vec<&str>), Vec<&str>> = BTreeMap::new();
    for (name, confs) in &gaps {
        let field = field_of(&session, name);
        grouped
            .entry((!bite.contains(name), field, confs))
            .or_default()
            .push(name);
    }
    for ((not_bite, field, confs), names) in grouped {
        let (severity, tail) = if not_bite {
            (Severity::Warning, "; the fit leaves it out")
        } else {
            (
                Severity::Error,
                "; the bite plane needs its three markers in every frame",
            )
        };
        let who = if names.len() == 1 {
            format!("`{}` is", names[0])
        } else {
            format!("{} markers ({}) are", names.len(), list(&names))
        };
        push(
            &mut out,
            severity,
            field,
            format!(
                "{who} not seen in {} of {} configurations ({}){}",
                confs.len(),
                session.configurations.len(),
                list(confs),
                if names.len() == 1 {
                    tail.to_string()
                } else {
                    tail.replace(" it ", " them ")
                }
            ),
        );
    }
    let kept = |names: &[String]| -> Vec<String> {
        names
            .iter()
            .filter(|n| !gaps.contains_key(n.as_str()))
            .cloned()
            .collect()
    };
    let skull = kept(&session.skull);
    match skull.len() {
        0..=2 => push(
            &mut out,
            Severity::Error,
            "skull",
            format!(
                "only {} skull marker{} seen in every configuration ({}); removing head motion needs at least 3 rigid with the skull (a head-band cluster such as Head1..Head4 and the upper-teeth markers)",
                skull.len(),
                if skull.len() == 1 { " is" } else { "s are" },
                list(&skull)
            ),
        ),
        3 => push(
            &mut out,
            Severity::Warning,
            "skull",
            format!(
                "exactly 3 skull markers are seen in every configuration ({}): the head pose has no redundancy, a slipping marker goes unnoticed",
                list(&skull)
            ),
        ),
        _ => {}
    }
    for (field, names, why) in [
        (
            "teeth",
            &session.teeth,
            "the jaw parameters (jaw_open, jaw_advance) come from the lower-teeth markers",
        ),
        (
            "lips",
            &session.lips,
            "the lip parameters come from the lip markers",
        ),
        (
            "throat",
            &session.throat,
            "the larynx parameter comes from the throat beads",
        ),
    ] {
        let k = kept(names);
        if k.is_empty() {
            push(
                &mut out,
                Severity::Error,
                field,
                if names.is_empty() {
                    format!("no marker is listed; {why}")
                } else {
                    format!(
                        "none of its markers ({}) is seen in every configuration; {why}",
                        list(names)
                    )
                },
            );
        }
    }
    // Feature points: names the generic head knows, markers kept.
    let head_ron = generic.join("head.ron");
    let known: Option<BTreeSet<String>> = std::fs::read_to_string(&head_ron)
        .ok()
        .and_then(|t| ron::from_str::<HeadFile>(&t).ok())
        .map(|h| h.feature_points.keys().cloned().collect());
    if known.is_none() {
        push(
            &mut out,
            Severity::Warning,
            "feature_points",
            format!("cannot read {} to check the FDP names", head_ron.display()),
        );
    }
    let mut usable = 0;
    for (fdp, m) in &session.feature_points {
        if known.as_ref().is_some_and(|k| !k.contains(fdp)) {
            push(
                &mut out,
                Severity::Warning,
                "feature_points",
                format!(
                    "pairs {fdp} with `{m}`, but the generic head has no FDP {fdp}; it is not used"
                ),
            );
        } else if gaps.contains_key(m.as_str()) {
            push(
                &mut out,
                Severity::Warning,
                "feature_points",
                format!("pairs {fdp} with `{m}`, which the fit leaves out (gaps)"),
            );
        } else if session.teeth.contains(m) || bite.contains(m.as_str()) {
            push(
                &mut out,
                Severity::Warning,
                "feature_points",
                format!("pairs {fdp} with `{m}`, a teeth marker; only skin markers are paired"),
            );
        } else {
            usable += 1;
        }
    }
    if usable < 3 {
        push(
            &mut out,
            Severity::Error,
            "feature_points",
            format!("{usable} usable feature-point pairs; the initial alignment needs at least 3"),
        );
    }
    // Markers in no group, and what the file calls them.
    let resolved = session.resolve(&file_labels).unwrap_or_default();
    let used: BTreeSet<usize> = resolved.values().copied().collect();
    let stray: Vec<&str> = (0..file_labels.len())
        .filter(|i| !used.contains(i))
        .map(|i| file_labels[i].as_str())
        .collect();
    let unlabelled: Vec<&str> = stray
        .iter()
        .copied()
        .filter(|l| l.starts_with('*') || l.is_empty())
        .collect();
    if !unlabelled.is_empty() {
        push(
            &mut out,
            Severity::Warning,
            "markers",
            format!(
                "{} unlabelled trajectories ({}): a marker the labelling lost may be among them, and its named twin then has gaps",
                unlabelled.len(),
                list(&unlabelled)
            ),
        );
    }
    let other: Vec<&str> = stray
        .iter()
        .copied()
        .filter(|l| !unlabelled.contains(l))
        .collect();
    if !other.is_empty() {
        push(
            &mut out,
            Severity::Note,
            "markers",
            format!(
                "{} markers belong to no group and are ignored: {}",
                other.len(),
                list(&other)
            ),
        );
    }
    let mut aliased = Vec::new();
    let mut prefixes: BTreeMap<&str, usize> = BTreeMap::new();
    for (n, &c) in &resolved {
        let label = file_labels[c].as_str();
        if label == n {
            continue;
        }
        match label.strip_suffix(n.as_str()) {
            Some(prefix)
                if prefix.ends_with(':') && !session.aliases.iter().any(|(a, _)| a == n) =>
            {
                *prefixes.entry(prefix).or_default() += 1
            }
            _ => aliased.push(format!("{n} = {label}")),
        }
    }
    if !aliased.is_empty() {
        push(
            &mut out,
            Severity::Note,
            "aliases",
            format!(
                "{} markers read under the session's names: {}",
                aliased.len(),
                list(&aliased)
            ),
        );
    }
    for (prefix, count) in prefixes {
        push(
            &mut out,
            Severity::Note,
            "markers",
            format!("{count} markers found with the subject prefix `{prefix}` (`{prefix}name`)"),
        );
    }
    // Photos and textures.
    for c in &session.configurations {
        if let Some(t) = &c.texture {
            if !dir.join(t).is_file() {
                push(
                    &mut out,
                    Severity::Error,
                    "configurations",
                    format!("`{}` names the image {t}, which does not exist", c.label),
                );
            }
        }
    }
    // Rigidity of the skull markers, if the session aligns at all.
    if !out.iter().any(|f| f.severity == Severity::Error) {
        match align(&session, &data, &path) {
            Err(e) => push(&mut out, Severity::Error, "skull", e.to_string()),
            Ok(al) => {
                for (label, why) in &al.dropped {
                    if gaps.contains_key(label.as_str()) {
                        continue;
                    }
                    push(
                        &mut out,
                        Severity::Warning,
                        field_of(&session, label),
                        format!("`{label}` is {why}; the fit leaves it out"),
                    );
                }
                if let Some(worst) = al
                    .configurations
                    .iter()
                    .max_by(|a, b| a.skull_rms_mm.total_cmp(&b.skull_rms_mm))
                {
                    if worst.skull_rms_mm > SKULL_RMS_MM {
                        push(
                            &mut out,
                            Severity::Warning,
                            "skull",
                            format!(
                                "the skull markers move against each other by {:.2} mm RMS in `{}` (over {SKULL_RMS_MM} mm): one may be on moving skin",
                                worst.skull_rms_mm, worst.label
                            ),
                        );
                    }
                }
                let lower = al.indices(|g| g == Group::LowerTeeth);
                let q0 = al.neutral_markers();
                let side: Vec<[f64; 2]> = lower.iter().map(|&i| [q0[i][1], q0[i][2]]).collect();
                let spread = super::pipeline::sagittal_spread(&side);
                if lower.len() >= 2 && spread < super::pipeline::MIN_JAW_SPREAD_MM {
                    push(
                        &mut out,
                        Severity::Warning,
                        "teeth",
                        format!(
                            "the lower-teeth markers spread {spread:.1} mm seen from the side (under {} mm): the jaw's turn cannot be told from their noise, so its arc is left in the jaw parameters; a marker on a lower canine or premolar, behind the incisors' edge, gives it",
                            super::pipeline::MIN_JAW_SPREAD_MM
                        ),
                    );
                }
                let teeth = lower.len();
                push(
                    &mut out,
                    Severity::Note,
                    "session",
                    format!(
                        "{} markers in {} configurations: {} skull, {teeth} lower teeth, {} lips, {} beads ({} throat), {usable} feature-point pairs",
                        al.labels.len(),
                        al.configurations.len(),
                        al.indices(|g| matches!(g, Group::Skull | Group::UpperTeeth)).len(),
                        al.indices(|g| g == Group::Lip).len(),
                        al.indices(|g| matches!(g, Group::Bead | Group::Throat)).len(),
                        al.indices(|g| g == Group::Throat).len(),
                    ),
                );
            }
        }
    }
    out.sort_by_key(|f| f.severity);
    out
}

/// The `session.ron` field that names marker `name` (`markers` if none does).
fn field_of(session: &Session, name: &str) -> &'static str {
    session
        .named_markers()
        .into_iter()
        .find(|(_, m)| *m == name)
        .map_or("markers", |(f, _)| f)
}

fn push(out: &mut Vec<Finding>, severity: Severity, field: &str, what: String) {
    out.push(Finding {
        severity,
        field: field.into(),
        what,
    })
}

fn list<S: AsRef<str>>(names: &[S]) -> String {
    const SHOWN: usize = 12;
    let mut s: Vec<&str> = names.iter().take(SHOWN).map(|n| n.as_ref()).collect();
    let more = names.len().saturating_sub(SHOWN);
    let tail = format!("… {more} more");
    if more > 0 {
        s.push(&tail);
    }
    s.join(", ")
}
