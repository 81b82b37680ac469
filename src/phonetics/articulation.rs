//! How a speaker's phonemes come out on its own face: each phoneme realised the way a script
//! realises it (said alone between pauses, sampled at its centre, with the speaker's targets,
//! coarticulation and contacts), then measured on the deformed mesh (inner-lip gap, mouth width,
//! protrusion, lower lip to upper incisors, jaw opening; see [`crate::model::mouth`]).

use std::fmt::Write as _;

use crate::model::mesh::deform;
use crate::model::mesh::MeshSet;
use crate::model::mouth::{ContactModel, Measures};
use crate::params::Params;

use super::alphabet::Alphabet;
use super::inventory::{self, Class};
use super::script::{Phone, PhonemeScript};
use super::source::SpeakerModel;
use super::trajectory::{BuildError, ParamSource};

/// How long a phoneme said alone lasts (s): vowels, consonants; pauses around it last 0.3 s.
pub const VOWEL_S: f64 = 0.25;
pub const CONSONANT_S: f64 = 0.12;

/// The script of `sampa` said alone, and the time of its centre.
pub fn isolated_script(sampa: &str) -> (PhonemeScript, f64) {
    let class = inventory::info(sampa).map_or(Class::Vowel, |i| i.class);
    let d = if class.is_consonant() {
        CONSONANT_S
    } else {
        VOWEL_S
    };
    let phone = |p: &str, start: f64, end: f64| Phone {
        phone: p.to_string(),
        start,
        end,
    };
    let script = PhonemeScript {
        language: "fr".into(),
        alphabet: Alphabet::Sampa,
        audio: None,
        phones: vec![
            phone("_", 0.0, 0.3),
            phone(sampa, 0.3, 0.3 + d),
            phone("_", 0.3 + d, 0.6 + d),
        ],
    };
    (script, 0.3 + 0.5 * d)
}

/// The parameters of `sampa` said alone, at its centre.
pub fn realise(speaker: &SpeakerModel, sampa: &str) -> Result<Params, BuildError> {
    let (script, centre) = isolated_script(sampa);
    Ok(speaker.trajectory(&script, false)?.at(centre))
}

/// The mouth of `mesh` at `a`, as the renderer deforms it (with the lip seal of a clone of
/// the generic head); `contacts` is the speaker's contact model of this mesh.
pub fn measure(mesh: &MeshSet, contacts: &ContactModel, a: &Params) -> Measures {
    let get = |name: &str| mesh.part(name).map(|p| deform(p, a)).unwrap_or_default();
    let skin = mesh
        .part("skin")
        .map(|p| crate::model::seal::deform_sealed(contacts.seal.as_ref(), p, a))
        .unwrap_or_default();
    contacts
        .rig
        .measure(&skin, &get("upper_teeth"), &get("lower_teeth"))
}

/// One phoneme's row of the articulation report.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub sampa: String,
    /// The session lacked it: derived from the speaker's measured phonemes.
    pub derived: bool,
    pub params: Params,
    pub measures: Measures,
}

/// Every phoneme of the speaker's table (completed), realised and measured, plus the neutral.
pub fn report(speaker: &SpeakerModel, mesh: &MeshSet) -> Result<(Measures, Vec<Row>), String> {
    let contacts = speaker
        .contacts
        .as_ref()
        .ok_or("the speaker has no geometry to measure")?;
    let neutral = measure(mesh, contacts, &[0.0; 6]);
    let mut rows = Vec::new();
    for (sampa, target) in &speaker.table.map {
        let a = realise(speaker, sampa).map_err(|e| e.to_string())?;
        rows.push(Row {
            sampa: sampa.clone(),
            derived: target.derived,
            params: a,
            measures: measure(mesh, contacts, &a),
        });
    }
    Ok((neutral, rows))
}

/// The report as a table (mm), one line per phoneme.
pub fn format_report(name: &str, neutral: &Measures, rows: &[Row]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "articulation of `{name}`: each phoneme said alone, at its centre, on the speaker's own mesh (mm)"
    );
    let _ = writeln!(
        s,
        "  inner gap: FDP 2.2 to 2.3 in the midsagittal plane, negative when the upper lip is below\n  \
         the lower; pair min, pair max: the smallest and widest gap across the mouth; width: 8.3\n  \
         to 8.4; protrusion: outer lips ahead of the upper incisors; lip-incisor: lower lip to the\n  \
         upper incisors' edge; jaw: upper to lower incisors"
    );
    let _ = writeln!(
        s,
        "{:<8} {:>9} {:>9} {:>9} {:>7} {:>11} {:>13} {:>6}  source",
        "phoneme", "inner gap", "pair min", "pair max", "width", "protrusion", "lip-incisor", "jaw"
    );
    // Two decimals, with no "-0.00" for a contact solved to a hair's breadth below zero.
    let c = |v: f64| if v.abs() < 0.005 { 0.0 } else { v };
    let line = |s: &mut String, label: &str, m: &Measures, source: &str| {
        let _ = writeln!(
            s,
            "{label:<8} {:>9.2} {:>9.2} {:>9.2} {:>7.2} {:>11.2} {:>13.2} {:>6.2}  {source}",
            c(m.inner_gap),
            c(m.min_pair_gap),
            c(m.max_pair_gap),
            c(m.width),
            c(m.protrusion),
            c(m.lip_to_incisor),
            c(m.jaw_opening)
        );
    };
    line(&mut s, "(rest)", neutral, "neutral");
    for r in rows {
        line(
            &mut s,
            &r.sampa,
            &r.measures,
            if r.derived { "derived" } else { "measured" },
        );
    }
    s
}
