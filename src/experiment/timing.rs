//! Frame timing: frame k shows time k/fps exactly, and a clip of duration d has ⌈d·fps⌉ frames
//! (the rows of a trajectory CSV are the same instants). The rate is a rational so that NTSC rates
//! (30000/1001) stay exact in ffmpeg's `-framerate`.

use std::fmt;
use std::str::FromStr;

/// A frame rate, `num/den` frames per second.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Fps {
    pub num: u32,
    pub den: u32,
}

impl Fps {
    /// An integer rate.
    pub const fn new(n: u32) -> Fps {
        Fps { num: n, den: 1 }
    }

    pub fn as_f64(self) -> f64 {
        self.num as f64 / self.den as f64
    }

    /// The time of frame `k`, in seconds: k·den/num.
    pub fn time_of(self, k: u64) -> f64 {
        (k as f64 * self.den as f64) / self.num as f64
    }

    /// Number of frames for `duration` seconds: ⌈duration·fps⌉, by the same rule as the
    /// trajectory CSV's rows (`phonetics::frame_count`: 0.4 s at 25 fps is 10 frames, not 11
    /// through rounding).
    pub fn frame_count(self, duration: f64) -> u64 {
        crate::phonetics::frame_count(duration, self.as_f64()) as u64
    }

    /// Duration of `frames` frames, in seconds.
    pub fn duration_of(self, frames: u64) -> f64 {
        self.time_of(frames)
    }

    /// Number of audio samples spanning `frames` frames at `rate` Hz, rounded to the nearest.
    pub fn samples_for(self, frames: u64, rate: u32) -> u64 {
        let num = frames as u128 * rate as u128 * self.den as u128;
        let den = self.num as u128;
        ((num + den / 2) / den) as u64
    }
}

impl fmt::Display for Fps {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.den == 1 {
            write!(f, "{}", self.num)
        } else {
            write!(f, "{}/{}", self.num, self.den)
        }
    }
}

impl FromStr for Fps {
    type Err = String;
    /// `25`, `29.97` (up to 3 decimals) or `30000/1001`; it must be positive.
    fn from_str(s: &str) -> Result<Fps, String> {
        let s = s.trim();
        let bad = || format!("frame rate `{s}` is not a positive number (25, 29.97 or 30000/1001)");
        let (num, den) = if let Some((a, b)) = s.split_once('/') {
            let a: u32 = a.trim().parse().map_err(|_| bad())?;
            let b: u32 = b.trim().parse().map_err(|_| bad())?;
            (a, b)
        } else if let Some((int, frac)) = s.split_once('.') {
            if frac.len() > 3 || !frac.chars().all(|c| c.is_ascii_digit()) {
                return Err(bad());
            }
            let scale = 10u32.pow(frac.len() as u32);
            let int: u32 = if int.is_empty() {
                0
            } else {
                int.parse().map_err(|_| bad())?
            };
            let frac: u32 = if frac.is_empty() {
                0
            } else {
                frac.parse().map_err(|_| bad())?
            };
            let num = int
                .checked_mul(scale)
                .and_then(|v| v.checked_add(frac))
                .ok_or_else(bad)?;
            (num, scale)
        } else {
            (s.parse().map_err(|_| bad())?, 1)
        };
        if num == 0 || den == 0 {
            return Err(bad());
        }
        if num as f64 / den as f64 > 1000.0 {
            return Err(format!("frame rate `{s}` is above 1000 frames per second"));
        }
        let g = gcd(num, den);
        Ok(Fps {
            num: num / g,
            den: den / g,
        })
    }
}

fn gcd(mut a: u32, mut b: u32) -> u32 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_counts_follow_the_ceiling() {
        let f = Fps::new(25);
        assert_eq!(f.frame_count(0.4), 10);
        assert_eq!(f.frame_count(0.41), 11);
        assert_eq!(f.frame_count(0.0), 0);
        assert_eq!(f.time_of(10), 0.4);
        assert_eq!(f.samples_for(10, 16000), 6400);
        let ntsc: Fps = "30000/1001".parse().unwrap();
        assert_eq!(ntsc.frame_count(1.001), 30);
        assert_eq!(ntsc.samples_for(30, 48000), 48048);
    }

    #[test]
    fn rates_parse_and_reject() {
        assert_eq!("25".parse::<Fps>().unwrap(), Fps::new(25));
        assert_eq!(
            "29.97".parse::<Fps>().unwrap(),
            Fps {
                num: 2997,
                den: 100
            }
        );
        assert_eq!("50/2".parse::<Fps>().unwrap(), Fps::new(25));
        for bad in ["-25", "0", "abc", "25/0", "1.2345", ""] {
            assert!(bad.parse::<Fps>().is_err(), "{bad}");
        }
    }
}
