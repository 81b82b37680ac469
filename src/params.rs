//! The six articulatory parameters of the generic talking head: their order, names and meaning.
//!
//! This is the one list the whole project uses: glTF morph-target names, trajectory CSV columns,
//! RON files and the CLI (`--params jaw_open=1,lip_protrusion=-0.5`) all follow it. `a = 0` is the
//! speaker's neutral configuration and the unit is one standard deviation of the parameter over the
//! speaker's session (guided-PCA scores shifted so that the neutral scores 0).

use std::fmt;
use std::str::FromStr;

/// Number of articulatory parameters.
pub const N_PARAMS: usize = 6;

/// A value for each parameter, in the order of [`Param::ALL`].
pub type Params = [f64; N_PARAMS];

/// The parameters seen on the face: all but the larynx (what a face-tracking format can carry).
pub const FACE: [Param; 5] = [
    Param::JawOpen,
    Param::JawAdvance,
    Param::LipProtrusion,
    Param::LipOpening,
    Param::LipRaise,
];

/// The neutral (rest) configuration.
pub const NEUTRAL: Params = [0.0; N_PARAMS];

/// The dot product of two parameter vectors.
pub fn dot(a: &Params, b: &Params) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// One articulatory parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Param {
    /// Jaw rotation, from the lower-teeth points.
    JawOpen,
    /// Jaw protrusion (+) / retraction (−), the residual of the teeth.
    JawAdvance,
    /// Rounding (+) / spreading (−) of the lips.
    LipProtrusion,
    /// Lip aperture beyond the jaw (closure −).
    LipOpening,
    /// Both lips up (labiodentals [f v]).
    LipRaise,
    /// Vertical movement of the throat.
    Larynx,
}

impl Param {
    /// Every parameter, in the canonical order.
    pub const ALL: [Param; N_PARAMS] = [
        Param::JawOpen,
        Param::JawAdvance,
        Param::LipProtrusion,
        Param::LipOpening,
        Param::LipRaise,
        Param::Larynx,
    ];

    /// Position in [`Param::ALL`], in glTF target order and in CSV columns (after `time`).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The snake_case name used in files and on the command line.
    pub fn name(self) -> &'static str {
        NAMES[self.index()]
    }

    /// One line saying what the parameter drives.
    pub fn description(self) -> &'static str {
        match self {
            Param::JawOpen => "jaw rotation (opening +), from the lower-teeth points",
            Param::JawAdvance => "jaw protrusion (+) / retraction (-), residual of the teeth",
            Param::LipProtrusion => "rounding (+) / spreading (-) of the lips",
            Param::LipOpening => "lip aperture beyond the jaw (closure -)",
            Param::LipRaise => "both lips up, as for labiodentals [f v]",
            Param::Larynx => "vertical movement of the throat (up +)",
        }
    }

    /// The parameter with this name, if any.
    pub fn from_name(name: &str) -> Option<Param> {
        NAMES.iter().position(|n| *n == name).map(|i| Param::ALL[i])
    }
}

/// Parameter names, in order.
pub const NAMES: [&str; N_PARAMS] = [
    "jaw_open",
    "jaw_advance",
    "lip_protrusion",
    "lip_opening",
    "lip_raise",
    "larynx",
];

impl fmt::Display for Param {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What can be wrong in a written list of parameter values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter `{0}`: expected one of {names}", names = NAMES.join(", "))]
    Unknown(String),
    #[error("`{0}` is not of the form name=value (e.g. jaw_open=1.5)")]
    NotAssignment(String),
    #[error("the value of `{name}` is `{value}`, which is not a finite number")]
    BadValue { name: String, value: String },
    #[error("`{0}` is given twice")]
    Twice(String),
}

impl FromStr for Param {
    type Err = ParamError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Param::from_name(s.trim()).ok_or_else(|| ParamError::Unknown(s.trim().to_string()))
    }
}

/// Parses `jaw_open=1,lip_protrusion=-0.5`; parameters not named stay at 0 (neutral).
pub fn parse_assignments(text: &str) -> Result<Params, ParamError> {
    let mut out = NEUTRAL;
    let mut seen = [false; N_PARAMS];
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, value) = item
            .split_once('=')
            .ok_or_else(|| ParamError::NotAssignment(item.to_string()))?;
        let p: Param = name.parse()?;
        let v: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| ParamError::BadValue {
                name: p.name().to_string(),
                value: value.trim().to_string(),
            })?;
        if seen[p.index()] {
            return Err(ParamError::Twice(p.name().to_string()));
        }
        seen[p.index()] = true;
        out[p.index()] = v;
    }
    Ok(out)
}

/// Writes parameters back in the form [`parse_assignments`] reads (non-zero ones only).
pub fn format_assignments(params: &Params) -> String {
    Param::ALL
        .iter()
        .filter(|p| params[p.index()] != 0.0)
        .map(|p| format!("{}={}", p.name(), params[p.index()]))
        .collect::<Vec<_>>()
        .join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_and_names_agree() {
        for (i, p) in Param::ALL.iter().enumerate() {
            assert_eq!(p.index(), i);
            assert_eq!(Param::from_name(p.name()), Some(*p));
        }
    }

    #[test]
    fn assignments_round_trip() {
        let a = parse_assignments("jaw_open=1, lip_protrusion=-0.5").unwrap();
        assert_eq!(a, [1.0, 0.0, -0.5, 0.0, 0.0, 0.0]);
        assert_eq!(parse_assignments(&format_assignments(&a)).unwrap(), a);
        assert_eq!(parse_assignments("").unwrap(), NEUTRAL);
    }

    #[test]
    fn bad_assignments_are_named() {
        assert!(matches!(parse_assignments("jaw=1"), Err(ParamError::Unknown(n)) if n == "jaw"));
        assert!(matches!(
            parse_assignments("jaw_open"),
            Err(ParamError::NotAssignment(_))
        ));
        assert!(matches!(
            parse_assignments("jaw_open=x"),
            Err(ParamError::BadValue { .. })
        ));
        assert!(matches!(
            parse_assignments("jaw_open=nan"),
            Err(ParamError::BadValue { .. })
        ));
        assert!(matches!(
            parse_assignments("larynx=1,larynx=2"),
            Err(ParamError::Twice(_))
        ));
    }
}
