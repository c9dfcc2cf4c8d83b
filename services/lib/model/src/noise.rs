//! Deterministic Gaussian noise (SplitMix64 + Box–Muller) for the simulated
//! sensors and sampled clouds: the same seed gives the same noise on every
//! machine, and zero std gives exact zeros.

/// A Gaussian source with a fixed standard deviation.
#[derive(Debug, Clone)]
pub struct Gaussian {
    state: u64,
    std: f64,
    spare: Option<f64>,
}

impl Gaussian {
    /// A source of N(0, std²) seeded with `seed`.
    pub fn new(seed: u64, std: f64) -> Self {
        Self {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            std,
            spare: None,
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform draw in (0, 1) from the same stream.
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// One sample (exactly 0 when std is 0).
    pub fn sample(&mut self) -> f64 {
        if self.std == 0.0 {
            return 0.0;
        }
        if let Some(s) = self.spare.take() {
            return s * self.std;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c * self.std
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_match_and_zero_is_exact() {
        let mut g = Gaussian::new(7, 2.0);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| g.sample()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var.sqrt() - 2.0).abs() < 0.02, "std {}", var.sqrt());
        let mut z = Gaussian::new(7, 0.0);
        assert!((0..100).all(|_| z.sample() == 0.0));
    }
}
