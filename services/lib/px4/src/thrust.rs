//! From a rotor's thrust (N) to PX4's normalised motor command u ∈ [0, 1]:
//! the motor's thrust curve, and the table from MODEL.md's rotor i to
//! PX4's motor number.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A motor's static thrust against its normalised command u ∈ [0, 1]
/// (measured on a thrust stand with the ESC and propeller of the robot).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ThrustCurve {
    /// thrust = a·u² + b·u (N); a, b ≥ 0, a + b > 0 (PX4's `THR_MDL_FAC`
    /// model is this with a = f·T_max, b = (1 − f)·T_max).
    Quadratic {
        /// Quadratic coefficient (N).
        a: f64,
        /// Linear coefficient (N).
        b: f64,
    },
    /// Measured points [u, thrust (N)], u from 0 to 1 and thrust rising;
    /// linear between them.
    Table {
        /// The points.
        points: Vec<[f64; 2]>,
    },
}

/// Why a thrust curve or a motor table is refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CurveError {
    /// Coefficients outside the model.
    #[error("quadratic a = {a}, b = {b}: need a ≥ 0, b ≥ 0, a + b > 0, finite")]
    Coefficients {
        /// a (N).
        a: f64,
        /// b (N).
        b: f64,
    },
    /// A table that is not a rising curve over u ∈ [0, 1].
    #[error("table: {0}")]
    Table(&'static str),
}

impl ThrustCurve {
    /// Checks the curve.
    pub fn validate(&self) -> Result<(), CurveError> {
        match self {
            ThrustCurve::Quadratic { a, b } => {
                if !(a.is_finite() && b.is_finite() && *a >= 0.0 && *b >= 0.0 && a + b > 0.0) {
                    return Err(CurveError::Coefficients { a: *a, b: *b });
                }
            }
            ThrustCurve::Table { points } => {
                if points.len() < 2 {
                    return Err(CurveError::Table("needs at least two points"));
                }
                if points.iter().flatten().any(|v| !v.is_finite()) {
                    return Err(CurveError::Table("non-finite point"));
                }
                if points[0][0] != 0.0 || points[points.len() - 1][0] != 1.0 {
                    return Err(CurveError::Table("u must run from 0 to 1"));
                }
                if points[0][1] < 0.0 {
                    return Err(CurveError::Table("negative thrust"));
                }
                if points
                    .windows(2)
                    .any(|w| w[1][0] <= w[0][0] || w[1][1] <= w[0][1])
                {
                    return Err(CurveError::Table("u and thrust must both rise"));
                }
            }
        }
        Ok(())
    }

    /// The thrust at u (N).
    pub fn thrust(&self, u: f64) -> f64 {
        match self {
            ThrustCurve::Quadratic { a, b } => a * u * u + b * u,
            ThrustCurve::Table { points } => interpolate(points, 0, u),
        }
    }

    /// The largest thrust, at u = 1 (N).
    pub fn max_thrust(&self) -> f64 {
        self.thrust(1.0)
    }

    /// The command u ∈ [0, 1] giving `thrust` (N), clamped to the curve's
    /// range.
    pub fn command(&self, thrust: f64) -> f64 {
        let t = thrust.clamp(self.thrust(0.0), self.max_thrust());
        let u = match self {
            ThrustCurve::Quadratic { a, b } => {
                if *a == 0.0 {
                    t / b
                } else {
                    // The positive root of a u² + b u − t, written to keep
                    // its precision for small t.
                    2.0 * t / (b + (b * b + 4.0 * a * t).sqrt())
                }
            }
            ThrustCurve::Table { points } => interpolate(points, 1, t),
        };
        u.clamp(0.0, 1.0)
    }
}

/// The table's other coordinate at `x` of coordinate `by` (0: u, 1: thrust),
/// linear between the points (both coordinates rise, so either can look up
/// the other); beyond the ends, the end segments extended.
fn interpolate(points: &[[f64; 2]], by: usize, x: f64) -> f64 {
    let other = 1 - by;
    let i = points
        .windows(2)
        .position(|w| x <= w[1][by])
        .unwrap_or(points.len() - 2);
    let (p0, p1) = (points[i], points[i + 1]);
    p0[other] + (p1[other] - p0[other]) * (x - p0[by]) / (p1[by] - p0[by])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_inverts_thrust_for_both_kinds() {
        let curves = [
            ThrustCurve::Quadratic { a: 4.5, b: 1.5 },
            ThrustCurve::Quadratic { a: 0.0, b: 6.0 },
            ThrustCurve::Table {
                points: vec![[0.0, 0.0], [0.3, 0.4], [0.7, 3.1], [1.0, 6.2]],
            },
        ];
        for c in &curves {
            c.validate().unwrap();
            for k in 0..=100 {
                let u = k as f64 / 100.0;
                let back = c.command(c.thrust(u));
                assert!((back - u).abs() < 1e-12, "{c:?}: u {u} -> {back}");
            }
            assert_eq!(c.command(-1.0), 0.0);
            assert_eq!(c.command(1e9), 1.0);
        }
    }

    #[test]
    fn bad_curves_are_refused() {
        assert!(
            ThrustCurve::Quadratic { a: -1.0, b: 2.0 }
                .validate()
                .is_err()
        );
        assert!(
            ThrustCurve::Quadratic { a: 0.0, b: 0.0 }
                .validate()
                .is_err()
        );
        assert!(
            ThrustCurve::Quadratic {
                a: f64::NAN,
                b: 1.0
            }
            .validate()
            .is_err()
        );
        let t = |p: Vec<[f64; 2]>| ThrustCurve::Table { points: p }.validate();
        assert!(t(vec![[0.0, 0.0]]).is_err());
        assert!(t(vec![[0.0, 0.0], [0.5, 0.0], [1.0, 1.0]]).is_err());
        assert!(t(vec![[0.1, 0.0], [1.0, 1.0]]).is_err());
        assert!(t(vec![[0.0, 0.0], [1.0, 6.0]]).is_ok());
    }
}
