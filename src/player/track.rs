//! Timed phones, as the player shows them in the window title and as espeak-ng gives them.
//!
//! The phonetics module (`talkinghead::phonetics`) owns the phoneme-script formats and the
//! trajectories; this is the small shape the player needs from a script: which phone is
//! sounding at time t.

/// One phone of a script: a SAMPA symbol (`_` for silence) over `start..end` seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct TimedPhone {
    pub phone: String,
    pub start: f64,
    pub end: f64,
}

/// The phone sounding at `t` (the last one whose start is at or before `t`).
pub fn phone_at(phones: &[TimedPhone], t: f64) -> Option<&TimedPhone> {
    let i = phones.partition_point(|p| p.start <= t);
    if i == 0 {
        return None;
    }
    let p = &phones[i - 1];
    (t <= p.end || i == phones.len()).then_some(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phone_at_finds_the_sounding_phone() {
        let ph = |p: &str, s, e| TimedPhone {
            phone: p.into(),
            start: s,
            end: e,
        };
        let v = vec![ph("_", 0.0, 0.1), ph("b", 0.1, 0.2), ph("o~", 0.2, 0.4)];
        assert_eq!(phone_at(&v, 0.05).unwrap().phone, "_");
        assert_eq!(phone_at(&v, 0.15).unwrap().phone, "b");
        assert_eq!(phone_at(&v, 0.39).unwrap().phone, "o~");
        assert_eq!(phone_at(&v, 9.0).unwrap().phone, "o~");
        assert!(phone_at(&v, -1.0).is_none());
    }
}
