//! How a rotor's thrust follows its command (MODEL.md, "Rotors and
//! allocation"): an ESC and motor answer a step with a first-order lag of
//! time constant T, their thrust changing at most at a rate r,
//!
//! ḟ = clamp((u − f) / T, −r, r),
//!
//! solved exactly over a held command (no integration error): a linear
//! phase at ±r while |u − f| > rT, then the exponential e^{−t/T}. T = 0 and
//! r = ∞ is the ideal rotor of the paper, f = u at once, to the bit.
//!
//! ```
//! use rollo_model::allocation::response::RotorResponse;
//! let lag = RotorResponse { time_constant_s: 0.03, rate_limit_n_per_s: f64::INFINITY };
//! // One time constant after a step from 0 to 1 N: 1 − 1/e.
//! assert!((lag.thrust_after(0.0, 1.0, 0.03) - (1.0 - (-1.0f64).exp())).abs() < 1e-15);
//! assert_eq!(RotorResponse::IDEAL.thrust_after(0.2, 1.0, 1e-3), 1.0);
//! ```

use nalgebra::Vector6;

/// A rotor's response to its command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorResponse {
    /// Time constant T of the first-order lag (s); 0: none.
    pub time_constant_s: f64,
    /// Largest rate of change of the thrust r (N/s); ∞: none.
    pub rate_limit_n_per_s: f64,
}

impl Default for RotorResponse {
    fn default() -> Self {
        Self::IDEAL
    }
}

impl RotorResponse {
    /// The ideal rotor: the thrust is the command at once.
    pub const IDEAL: Self = Self {
        time_constant_s: 0.0,
        rate_limit_n_per_s: f64::INFINITY,
    };

    /// True for the ideal rotor (no lag, no rate limit).
    pub fn is_ideal(&self) -> bool {
        self.time_constant_s == 0.0 && self.rate_limit_n_per_s == f64::INFINITY
    }

    /// Refuses a negative or non-finite time constant and a rate limit that
    /// is not positive: `Err` names what is wrong.
    pub fn check(&self) -> Result<(), &'static str> {
        if !(self.time_constant_s.is_finite() && self.time_constant_s >= 0.0) {
            return Err("the rotor time constant must be finite and ≥ 0 s");
        }
        if self.rate_limit_n_per_s.is_nan() || self.rate_limit_n_per_s <= 0.0 {
            return Err("the rotor rate limit must be > 0 N/s (∞: none)");
        }
        Ok(())
    }

    /// The thrust (N) `dt` s after the command became `u` (N), from `f0` (N).
    pub fn thrust_after(&self, f0: f64, u: f64, dt: f64) -> f64 {
        if self.is_ideal() || dt <= 0.0 {
            return if self.is_ideal() { u } else { f0 };
        }
        let (t, r) = (self.time_constant_s, self.rate_limit_n_per_s);
        let e0 = u - f0;
        let s = e0.signum();
        // The rate limit holds while |u − f| > rT; then the lag alone.
        let band = r * t;
        let linear = if e0.abs() > band {
            (e0.abs() - band) / r
        } else {
            0.0
        };
        if dt <= linear {
            return f0 + s * r * dt;
        }
        if t == 0.0 {
            return u;
        }
        let e1 = s * e0.abs().min(band);
        u - e1 * (-(dt - linear) / t).exp()
    }

    /// The thrust's mean (N) over the `dt` s after the command became `u`,
    /// from `f0`: what a held generalized force over the hold sees.
    pub fn mean_thrust(&self, f0: f64, u: f64, dt: f64) -> f64 {
        if self.is_ideal() || dt <= 0.0 {
            return self.thrust_after(f0, u, dt);
        }
        let (t, r) = (self.time_constant_s, self.rate_limit_n_per_s);
        let e0 = u - f0;
        let s = e0.signum();
        let band = r * t;
        let linear = if e0.abs() > band {
            ((e0.abs() - band) / r).min(dt)
        } else {
            0.0
        };
        // ∫ over the linear phase, then over the exponential one.
        let (mut integral, f1) = if linear > 0.0 {
            (
                f0 * linear + 0.5 * s * r * linear * linear,
                f0 + s * r * linear,
            )
        } else {
            (0.0, f0)
        };
        let rest = dt - linear;
        if rest > 0.0 {
            let e1 = u - f1;
            integral += if t == 0.0 {
                u * rest
            } else {
                u * rest - e1 * t * (1.0 - (-rest / t).exp())
            };
        }
        integral / dt
    }
}

/// Six rotors' thrusts under one response, over a command held from `since_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorThrusts {
    /// The response of every rotor.
    pub response: RotorResponse,
    /// The thrusts when the command changed (N).
    start: Vector6<f64>,
    /// The command held (N).
    command: Vector6<f64>,
    /// When it changed (s).
    since_s: f64,
}

impl RotorThrusts {
    /// Rotors at rest (zero thrust, zero command) at t = 0.
    pub fn new(response: RotorResponse) -> Self {
        Self {
            response,
            start: Vector6::zeros(),
            command: Vector6::zeros(),
            since_s: 0.0,
        }
    }

    /// The thrusts produced at time `t` (s).
    pub fn at(&self, t: f64) -> Vector6<f64> {
        if self.response.is_ideal() {
            return self.command;
        }
        let dt = t - self.since_s;
        Vector6::from_fn(|i, _| {
            self.response
                .thrust_after(self.start[i], self.command[i], dt)
        })
    }

    /// The mean thrusts over [`t`, `t + dt`] (s) under the command held now.
    pub fn mean_over(&self, t: f64, dt: f64) -> Vector6<f64> {
        if self.response.is_ideal() {
            return self.command;
        }
        let now = self.at(t);
        Vector6::from_fn(|i, _| self.response.mean_thrust(now[i], self.command[i], dt))
    }

    /// The command held (N).
    pub fn command(&self) -> Vector6<f64> {
        self.command
    }

    /// A new command `u` (N) from time `t` (s).
    pub fn set(&mut self, t: f64, u: Vector6<f64>) {
        self.start = self.at(t);
        self.command = u;
        self.since_s = t;
    }
}

#[cfg(test)]
#[path = "response_tests.rs"]
mod tests;
