//! The crate's one pseudo-random generator: SplitMix64 (Steele, Lea and Flood, "Fast splittable
//! pseudorandom number generators", OOPSLA 2014), with uniform and Gaussian draws. It is small,
//! fixed and portable, so that a seed fixes every synthetic marker, bump, photo and noise sample
//! on every machine and every run.

pub struct Rng(u64);

impl Rng {
    /// A generator whose seed is first mixed with the golden-ratio increment (so that seeds 0,
    /// 1, 2… start far apart); the synthetic corpora use this.
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    /// A generator that starts from `state` as it is; the experiments' noise uses this.
    pub fn from_state(state: u64) -> Rng {
        Rng(state)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in (0, 1]: never 0, so that its logarithm is finite.
    pub fn unit_nonzero(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    pub fn below(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n.saturating_sub(1))
    }

    pub fn sign(&mut self) -> f64 {
        if self.unit() < 0.5 {
            -1.0
        } else {
            1.0
        }
    }

    /// Standard normal (Box–Muller, one value per call, from two [`Rng::unit`] draws).
    pub fn gauss(&mut self) -> f64 {
        let u1 = self.unit().max(f64::MIN_POSITIVE);
        let u2 = self.unit();
        box_muller(u1, u2)
    }

    /// Standard normal from two [`Rng::unit_nonzero`] draws.
    pub fn gauss_nonzero(&mut self) -> f64 {
        let u1 = self.unit_nonzero();
        let u2 = self.unit_nonzero();
        box_muller(u1, u2)
    }
}

/// The Box–Muller transform of two uniform draws (`u1` in (0, 1]).
fn box_muller(u1: f64, u2: f64) -> f64 {
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
