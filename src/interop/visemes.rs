//! The 15 visemes of Oculus/Meta lip sync (OVRLipSync; OpenXR's `XR_META_face_tracking_visemes`
//! numbers them the same way, 0–14): sil PP FF TH DD kk CH SS nn RR aa E ih oh ou. A phoneme
//! script becomes timed viseme events (one per phone, pauses and gaps `sil`) and per-frame
//! weights that sum to 1.
//!
//! The reference lists English examples (PP: p b m, FF: f v, TH: think/that, DD: t d, kk: k g,
//! CH: chair/join/she, SS: s z, nn: n l, RR: red, aa: car, E: bed, ih: tip, oh: toe, ou: book).
//! French and English SAMPA map onto them by what the lips and the jaw do:
//!
//! - both: [p b m] PP, [f v] FF, [t d] DD, [k g ŋ] kk, [ʃ ʒ tʃ dʒ] CH, [s z] SS, [n l ɲ] nn,
//!   [i ɪ iː j] ih, [e ɛ ɛ̃] E, [a ɑ æ ɑː ʌ ɑ̃] aa, [o ɔ ɔ̃ ɒ ɔː] oh, [u y ʊ uː w ɥ] ou;
//! - English [θ ð] TH and \[ɹ\] (`r`) RR, whose lips round; its schwa and \[ɜː\] E;
//! - French \[ʁ\] (`R`) kk: a dorsal consonant with no lip gesture of its own, unlike English r;
//!   its schwa, [ø œ œ̃] oh, since French \[ə\] is rounded;
//! - English diphthongs are two events, one per vowel (the first half of the interval to the
//!   first), as the trajectory splits them;
//! - \[h\], which takes the shape of the next sound, takes the next event's viseme;
//! - a symbol outside the inventories takes the viseme of the known phoneme of its class that
//!   `--lenient` would use (with a warning).
//!
//! Weights: each event holds weight 1 in its middle and cross-fades linearly with its
//! neighbours over [`RAMP_S`] either side of their boundary (less where an event is shorter than
//! two ramps), so at most two visemes are active at once and the weights always sum to 1.

use std::io::Write;

use serde::Serialize;

use crate::phonetics::alphabet::to_sampa;
use crate::phonetics::inventory::{info, lenient_stand_in};
use crate::phonetics::{frame_count, PhonemeScript};

/// Number of visemes.
pub const N_VISEMES: usize = 15;

/// The viseme names, in their standard order.
pub const NAMES: [&str; N_VISEMES] = [
    "sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "ih", "oh", "ou",
];

/// Half-length of the cross-fade between two events, seconds.
pub const RAMP_S: f64 = 0.04;

/// The index in [`NAMES`] of a viseme name.
pub fn index_of(name: &str) -> Option<usize> {
    NAMES.iter().position(|n| *n == name)
}

/// The viseme of a (non-diphthong) SAMPA symbol in `language` ("fr" or "en"); `None` for an
/// unknown symbol and for [h], which takes its neighbour's.
fn viseme_of(sampa: &str, language: &str) -> Option<&'static str> {
    let english = language.eq_ignore_ascii_case("en");
    Some(match sampa {
        "_" => "sil",
        "p" | "b" | "m" => "PP",
        "f" | "v" => "FF",
        "T" | "D" => "TH",
        "t" | "d" | "4" => "DD",
        "k" | "g" | "N" | "x" => "kk",
        "S" | "Z" | "tS" | "dZ" => "CH",
        "s" | "z" => "SS",
        "n" | "l" | "J" => "nn",
        "r" => "RR",
        "R" => "kk",
        "i" | "I" | "i:" | "j" | "C" => "ih",
        "e" | "E" | "e~" => "E",
        "a" | "A" | "{" | "A:" | "V" | "a~" => "aa",
        "o" | "O" | "o~" | "Q" | "O:" => "oh",
        "u" | "y" | "U" | "u:" | "w" | "H" => "ou",
        "2" | "9" | "9~" => "oh",
        "@" if english => "E",
        "@" => "oh",
        "3:" => "E",
        _ => return None,
    })
}

/// One timed viseme.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Event {
    pub start: f64,
    pub end: f64,
    pub viseme: &'static str,
    /// The phone as the script writes it (`_` for a gap).
    pub phone: String,
}

/// A script's visemes: events and what was guessed.
#[derive(Clone, Debug, PartialEq)]
pub struct Visemes {
    pub language: String,
    pub events: Vec<Event>,
    /// One line per symbol outside the inventories.
    pub warnings: Vec<String>,
}

/// The viseme events of a script: one per phone (two for a diphthong), `sil` for pauses and the
/// gaps between phones, contiguous from 0 to the script's end.
pub fn events(script: &PhonemeScript) -> Visemes {
    let lang = script.language.as_str();
    let mut out: Vec<(Event, bool)> = Vec::new();
    let mut warnings = Vec::new();
    let mut t = 0.0f64;
    let sil = |start: f64, end: f64| Event {
        start,
        end,
        viseme: "sil",
        phone: "_".into(),
    };
    for ph in &script.phones {
        if ph.start > t + 1e-9 {
            out.push((sil(t, ph.start), false));
        }
        let sampa = to_sampa(&ph.phone, script.alphabet, &script.language);
        let event = |start: f64, end: f64, viseme: &'static str| Event {
            start,
            end,
            viseme,
            phone: ph.phone.clone(),
        };
        if ph.is_pause() {
            out.push((event(ph.start, ph.end, "sil"), false));
        } else if let Some((a, b)) = info(&sampa).and_then(|i| i.parts) {
            let mid = ph.centre();
            for (s, e, part) in [(ph.start, mid, a), (mid, ph.end, b)] {
                out.push((event(s, e, viseme_of(part, lang).unwrap_or("E")), false));
            }
        } else if sampa == "h" {
            out.push((event(ph.start, ph.end, "sil"), true));
        } else {
            let v = match viseme_of(&sampa, lang) {
                Some(v) => v,
                None => {
                    let (stand_in, class) = lenient_stand_in(&sampa);
                    let line = format!(
                        "`{}` is not a French or English phoneme; it takes the viseme of `{stand_in}` ({})",
                        ph.phone,
                        class.name()
                    );
                    if !warnings.contains(&line) {
                        warnings.push(line);
                    }
                    viseme_of(stand_in, lang).unwrap_or("sil")
                }
            };
            out.push((event(ph.start, ph.end, v), false));
        }
        t = t.max(ph.end);
    }
    // [h] takes the next event's viseme (the previous one's before a pause or at the end).
    for i in 0..out.len() {
        if !out[i].1 {
            continue;
        }
        let next = out[i + 1..]
            .iter()
            .find(|(e, h)| !h && e.viseme != "sil")
            .filter(|(e, _)| e.start <= out[i].0.end + 1e-9)
            .map(|(e, _)| e.viseme);
        let prev = out[..i]
            .iter()
            .rev()
            .find(|(_, h)| !h)
            .map(|(e, _)| e.viseme);
        out[i].0.viseme = next.or(prev).unwrap_or("sil");
    }
    Visemes {
        language: script.language.clone(),
        events: out.into_iter().map(|(e, _)| e).collect(),
        warnings,
    }
}

impl Visemes {
    /// The end of the last event.
    pub fn duration(&self) -> f64 {
        self.events.last().map_or(0.0, |e| e.end)
    }

    /// The event sounding at `t` (`None` outside the script).
    pub fn event_at(&self, t: f64) -> Option<&Event> {
        let i = self.events.partition_point(|e| e.start <= t);
        (i > 0).then(|| &self.events[i - 1]).filter(|e| t <= e.end)
    }

    /// The weights of the 15 visemes at `t` (they sum to 1; `sil` outside the script).
    pub fn weights_at(&self, t: f64) -> [f64; N_VISEMES] {
        let mut w = [0.0; N_VISEMES];
        let n = self.events.len();
        let i = self.events.partition_point(|e| e.start <= t);
        if i == 0 || (i == n && t > self.events[n - 1].end) {
            w[0] = 1.0;
            return w;
        }
        let i = i - 1;
        let e = &self.events[i];
        let dur = |k: usize| self.events[k].end - self.events[k].start;
        let index = |k: usize| index_of(self.events[k].viseme).unwrap_or(0);
        let mut own = 1.0;
        if i > 0 {
            let h = RAMP_S.min(0.5 * dur(i)).min(0.5 * dur(i - 1));
            if h > 0.0 && t < e.start + h {
                let x = 0.5 + 0.5 * (t - e.start) / h;
                w[index(i - 1)] += 1.0 - x;
                own = x;
            }
        }
        if i + 1 < n {
            let h = RAMP_S.min(0.5 * dur(i)).min(0.5 * dur(i + 1));
            if h > 0.0 && t > e.end - h {
                let x = 0.5 + 0.5 * (e.end - t) / h;
                w[index(i + 1)] += 1.0 - x;
                own = x;
            }
        }
        w[index(i)] += own;
        w
    }

    /// Frames k = 0 … ⌈duration·fps⌉ − 1 at t = k/fps, with their weights.
    pub fn frames(&self, fps: f64) -> Vec<(f64, [f64; N_VISEMES])> {
        (0..frame_count(self.duration(), fps))
            .map(|k| {
                let t = k as f64 / fps;
                (t, self.weights_at(t))
            })
            .collect()
    }

    /// The JSON form: the set, the events and the per-frame weights.
    pub fn to_json(&self, fps: f64) -> serde_json::Value {
        let round = |x: f64| (x * 1e6).round() / 1e6;
        let frames: Vec<serde_json::Value> = self
            .frames(fps)
            .into_iter()
            .map(|(t, w)| serde_json::json!({"time": round(t), "weights": w.map(round)}))
            .collect();
        let events: Vec<serde_json::Value> = self
            .events
            .iter()
            .map(|e| {
                serde_json::json!({"start": round(e.start), "end": round(e.end),
                    "viseme": e.viseme, "index": index_of(e.viseme), "phone": e.phone})
            })
            .collect();
        serde_json::json!({
            "format": "Oculus/Meta 15-viseme set",
            "visemes": NAMES,
            "language": self.language,
            "fps": fps,
            "duration": round(self.duration()),
            "events": events,
            "frames": frames,
        })
    }

    /// The CSV form: `time,viseme,sil,PP,…,ou`, one row per frame, `viseme` the event sounding.
    pub fn write_csv<W: Write>(&self, fps: f64, mut out: W) -> std::io::Result<()> {
        writeln!(out, "time,viseme,{}", NAMES.join(","))?;
        for (t, w) in self.frames(fps) {
            let v = self.event_at(t).map_or("sil", |e| e.viseme);
            write!(out, "{t},{v}")?;
            for x in w {
                write!(out, ",{x:.6}")?;
            }
            writeln!(out)?;
        }
        out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phonetics::{Alphabet, Phone};

    fn script(lang: &str, phones: &[(&str, f64, f64)]) -> PhonemeScript {
        PhonemeScript {
            language: lang.into(),
            alphabet: Alphabet::Sampa,
            audio: None,
            phones: phones
                .iter()
                .map(|(p, s, e)| Phone {
                    phone: p.to_string(),
                    start: *s,
                    end: *e,
                })
                .collect(),
        }
    }

    #[test]
    fn french_and_english_map_by_lips_and_jaw() {
        let fr = events(&script(
            "fr",
            &[
                ("b", 0.1, 0.2),
                ("o~", 0.2, 0.3),
                ("Z", 0.3, 0.4),
                ("u", 0.4, 0.5),
                ("R", 0.5, 0.6),
                ("@", 0.6, 0.7),
            ],
        ));
        let v: Vec<&str> = fr.events.iter().map(|e| e.viseme).collect();
        assert_eq!(v, ["sil", "PP", "oh", "CH", "ou", "kk", "oh"]);
        let en = events(&script(
            "en",
            &[
                ("h", 0.0, 0.1),
                ("@", 0.1, 0.2),
                ("r", 0.2, 0.3),
                ("aI", 0.3, 0.5),
                ("T", 0.5, 0.6),
            ],
        ));
        let v: Vec<&str> = en.events.iter().map(|e| e.viseme).collect();
        assert_eq!(v, ["E", "E", "RR", "aa", "ih", "TH"]);
        assert!((en.events[3].end - 0.4).abs() < 1e-12);
        assert!(en.warnings.is_empty());
    }

    #[test]
    fn unknown_symbols_take_their_class_with_a_warning() {
        let v = events(&script("fr", &[("G", 0.0, 0.1), ("G", 0.1, 0.2)]));
        assert_eq!(v.events[0].viseme, "kk");
        assert_eq!(v.warnings.len(), 1, "{:?}", v.warnings);
    }

    #[test]
    fn weights_sum_to_one_and_peak_in_the_middle() {
        let v = events(&script(
            "fr",
            &[("a", 0.0, 0.2), ("m", 0.2, 0.3), ("a", 0.3, 0.5)],
        ));
        for k in 0..60 {
            let w = v.weights_at(k as f64 / 100.0);
            assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(w.iter().filter(|&&x| x > 0.0).count() <= 2);
        }
        assert_eq!(v.weights_at(0.25)[index_of("PP").unwrap()], 1.0);
        assert_eq!(v.weights_at(0.1)[index_of("aa").unwrap()], 1.0);
        let edge = v.weights_at(0.2);
        assert!((edge[index_of("PP").unwrap()] - 0.5).abs() < 1e-9);
        assert_eq!(v.weights_at(0.7)[0], 1.0);
    }
}
