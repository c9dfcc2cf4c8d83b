//! The control laws of the paper by feedback linearisation, and their
//! references (MODEL.md, "Control laws").
//!
//! - [`Law::AngularVelocity`]: eq 18, τ = (BᵀMB)(ω̇_d + K_v(ω_d − ω)) + Bᵀ(g_n − g_d + MḂω).
//! - [`Law::Trajectory`]: eq 28, τ_t = (B_tᵀMB_t)(θ̈_d + K_v ė + K_p e + K_i∫e)
//!   + B_tᵀ(g_n − g_d + MḂ_tθ̇_t), e = θ_d − θ_t.
//!
//! Both return the generalized force in their own coordinates together with
//! the matrix G (B or B_t) that defines it: any g_p with Gᵀ g_p = τ produces
//! the same motion.
//!
//! ```
//! use rollo_model::control::{AngularVelocityReference, TrajectoryReference};
//! let w = AngularVelocityReference::Paper.at(0.0);
//! assert_eq!(w.omega.as_slice(), &[2.0, -1.0, -4.0]);
//! let c = TrajectoryReference::paper_circle().at(0.0);
//! assert_eq!(c.theta.as_slice(), &[5.0, 0.0, 0.0]);
//! ```

use nalgebra::{Matrix6x3, UnitQuaternion, Vector3};

use crate::dynamics::{Body, Coordinates, Reduced, Terms};
use crate::geometry::ContactGeometry;

/// Desired angular velocity and its rate at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngularVelocityTarget {
    /// ω_d (rad/s, inertial).
    pub omega: Vector3<f64>,
    /// ω̇_d (rad/s², inertial).
    pub omega_dot: Vector3<f64>,
}

/// References for the angular-velocity law. With the `serde` feature, a
/// table tagged by `kind`: `paper-angular-velocity`, or
/// `constant-angular-velocity` with `omega`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(tag = "kind", deny_unknown_fields)
)]
pub enum AngularVelocityReference {
    /// The paper's ω_d(t) = [1 + cos t, sin t − 1, −5 + e^{−t}] (rad/s).
    #[cfg_attr(feature = "serde", serde(rename = "paper-angular-velocity"))]
    Paper,
    /// A constant ω_d.
    #[cfg_attr(feature = "serde", serde(rename = "constant-angular-velocity"))]
    Constant {
        /// ω_d (rad/s, inertial).
        omega: [f64; 3],
    },
}

impl AngularVelocityReference {
    /// The target at time `t` (s).
    pub fn at(&self, t: f64) -> AngularVelocityTarget {
        match self {
            Self::Paper => {
                let (s, c) = t.sin_cos();
                let e = (-t).exp();
                AngularVelocityTarget {
                    omega: Vector3::new(1.0 + c, s - 1.0, -5.0 + e),
                    omega_dot: Vector3::new(-s, c, -e),
                }
            }
            Self::Constant { omega } => AngularVelocityTarget {
                omega: Vector3::from(*omega),
                omega_dot: Vector3::zeros(),
            },
        }
    }
}

/// Desired θ_t = [x_C, y_C, ψ] and its first two derivatives at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryTarget {
    /// θ_d (m, m, rad).
    pub theta: Vector3<f64>,
    /// θ̇_d (m/s, m/s, rad/s).
    pub theta_dot: Vector3<f64>,
    /// θ̈_d (m/s², m/s², rad/s²).
    pub theta_ddot: Vector3<f64>,
}

/// Why a reference could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// Fewer than two waypoints.
    #[error("a waypoint path needs at least two waypoints, got {0}")]
    TooFewWaypoints(usize),
    /// Times not strictly increasing or not finite.
    #[error(
        "waypoint times must be finite and strictly increasing (waypoint {index} at t = {time} s)"
    )]
    BadTime {
        /// Index of the offending waypoint.
        index: usize,
        /// Its time (s).
        time: f64,
    },
}

/// A C² path through waypoints: one clamped cubic spline per axis in time,
/// with zero velocity at both ends, held at the end points outside its span.
/// With the `serde` feature it is written as its waypoints,
/// `points = [[t, x, y, ψ], ...]`, and checked when read.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "WaypointList", into = "WaypointList")
)]
pub struct WaypointPath {
    times: Vec<f64>,
    /// Per axis (x, y, ψ): knot values and second derivatives.
    values: [Vec<f64>; 3],
    second: [Vec<f64>; 3],
}

/// The waypoints of a [`WaypointPath`] as written: `[t, x, y, ψ]` each
/// (s, m, m, rad).
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct WaypointList {
    points: Vec<[f64; 4]>,
}

#[cfg(feature = "serde")]
impl TryFrom<WaypointList> for WaypointPath {
    type Error = ReferenceError;
    fn try_from(l: WaypointList) -> Result<Self, ReferenceError> {
        let w: Vec<(f64, f64, f64, f64)> =
            l.points.iter().map(|p| (p[0], p[1], p[2], p[3])).collect();
        WaypointPath::new(&w)
    }
}

#[cfg(feature = "serde")]
impl From<WaypointPath> for WaypointList {
    fn from(p: WaypointPath) -> Self {
        WaypointList {
            points: p.waypoints().iter().map(|w| [w.0, w.1, w.2, w.3]).collect(),
        }
    }
}

impl WaypointPath {
    /// A path through `(t, x, y, ψ)` waypoints (s, m, m, rad).
    pub fn new(waypoints: &[(f64, f64, f64, f64)]) -> Result<Self, ReferenceError> {
        if waypoints.len() < 2 {
            return Err(ReferenceError::TooFewWaypoints(waypoints.len()));
        }
        for (i, w) in waypoints.iter().enumerate() {
            if !w.0.is_finite() || (i > 0 && w.0 <= waypoints[i - 1].0) {
                return Err(ReferenceError::BadTime {
                    index: i,
                    time: w.0,
                });
            }
        }
        let times: Vec<f64> = waypoints.iter().map(|w| w.0).collect();
        let axis = |k: usize| -> Vec<f64> {
            waypoints
                .iter()
                .map(|w| match k {
                    0 => w.1,
                    1 => w.2,
                    _ => w.3,
                })
                .collect()
        };
        let values = [axis(0), axis(1), axis(2)];
        let second = [
            clamped_spline(&times, &values[0]),
            clamped_spline(&times, &values[1]),
            clamped_spline(&times, &values[2]),
        ];
        Ok(Self {
            times,
            values,
            second,
        })
    }

    /// The waypoints `(t, x, y, ψ)` the path was built from.
    pub fn waypoints(&self) -> Vec<(f64, f64, f64, f64)> {
        (0..self.times.len())
            .map(|i| {
                (
                    self.times[i],
                    self.values[0][i],
                    self.values[1][i],
                    self.values[2][i],
                )
            })
            .collect()
    }

    fn at(&self, t: f64) -> TrajectoryTarget {
        let n = self.times.len();
        let mut out = TrajectoryTarget {
            theta: Vector3::zeros(),
            theta_dot: Vector3::zeros(),
            theta_ddot: Vector3::zeros(),
        };
        if t <= self.times[0] || t >= self.times[n - 1] {
            let i = if t <= self.times[0] { 0 } else { n - 1 };
            for k in 0..3 {
                out.theta[k] = self.values[k][i];
            }
            return out;
        }
        let i = self.times.partition_point(|&ti| ti <= t) - 1;
        let h = self.times[i + 1] - self.times[i];
        let a = (self.times[i + 1] - t) / h;
        let b = (t - self.times[i]) / h;
        for k in 0..3 {
            let (y0, y1) = (self.values[k][i], self.values[k][i + 1]);
            let (m0, m1) = (self.second[k][i], self.second[k][i + 1]);
            out.theta[k] =
                a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
            out.theta_dot[k] = (y1 - y0) / h - (3.0 * a * a - 1.0) * h * m0 / 6.0
                + (3.0 * b * b - 1.0) * h * m1 / 6.0;
            out.theta_ddot[k] = a * m0 + b * m1;
        }
        out
    }
}

/// Second derivatives at the knots of the cubic spline through (t, y) with
/// zero first derivative at both ends (tridiagonal solve, Thomas algorithm).
fn clamped_spline(t: &[f64], y: &[f64]) -> Vec<f64> {
    let n = t.len();
    let mut sub = vec![0.0; n];
    let mut diag = vec![0.0; n];
    let mut sup = vec![0.0; n];
    let mut rhs = vec![0.0; n];
    let h0 = t[1] - t[0];
    diag[0] = h0 / 3.0;
    sup[0] = h0 / 6.0;
    rhs[0] = (y[1] - y[0]) / h0;
    for i in 1..n - 1 {
        let (hl, hr) = (t[i] - t[i - 1], t[i + 1] - t[i]);
        sub[i] = hl / 6.0;
        diag[i] = (hl + hr) / 3.0;
        sup[i] = hr / 6.0;
        rhs[i] = (y[i + 1] - y[i]) / hr - (y[i] - y[i - 1]) / hl;
    }
    let hn = t[n - 1] - t[n - 2];
    sub[n - 1] = hn / 6.0;
    diag[n - 1] = hn / 3.0;
    rhs[n - 1] = -(y[n - 1] - y[n - 2]) / hn;
    for i in 1..n {
        let w = sub[i] / diag[i - 1];
        diag[i] -= w * sup[i - 1];
        rhs[i] -= w * rhs[i - 1];
    }
    let mut m = vec![0.0; n];
    m[n - 1] = rhs[n - 1] / diag[n - 1];
    for i in (0..n - 1).rev() {
        m[i] = (rhs[i] - sup[i] * m[i + 1]) / diag[i];
    }
    m
}

/// References for the trajectory law. With the `serde` feature, a table
/// tagged by `kind`: `circle`, `figure-eight` or `waypoints`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)
)]
pub enum TrajectoryReference {
    /// x = cx + r cos(νt + φ), y = cy + r sin(νt + φ), ψ = 0.
    Circle {
        /// Centre (m).
        centre: [f64; 2],
        /// Radius r (m).
        radius: f64,
        /// Angular rate ν (rad/s).
        rate: f64,
        /// Phase φ (rad).
        #[cfg_attr(feature = "serde", serde(default))]
        phase: f64,
    },
    /// A lemniscate of Gerono: x = cx + a sin νt, y = cy + (b/2) sin 2νt, ψ = 0.
    FigureEight {
        /// Centre (m).
        centre: [f64; 2],
        /// Half-width along x, a (m).
        half_width: f64,
        /// Full height along y, b (m).
        height: f64,
        /// Rate ν (rad/s).
        rate: f64,
    },
    /// A smooth path through waypoints.
    Waypoints(WaypointPath),
}

impl TrajectoryReference {
    /// The paper's circle (eq 32): x = 5 cos t, y = 5 sin t, ψ_d = 0.
    pub fn paper_circle() -> Self {
        Self::Circle {
            centre: [0.0, 0.0],
            radius: 5.0,
            rate: 1.0,
            phase: 0.0,
        }
    }

    /// The target at time `t` (s).
    pub fn at(&self, t: f64) -> TrajectoryTarget {
        match self {
            Self::Circle {
                centre,
                radius,
                rate,
                phase,
            } => {
                let (s, c) = (rate * t + phase).sin_cos();
                TrajectoryTarget {
                    theta: Vector3::new(centre[0] + radius * c, centre[1] + radius * s, 0.0),
                    theta_dot: Vector3::new(-radius * rate * s, radius * rate * c, 0.0),
                    theta_ddot: Vector3::new(
                        -radius * rate * rate * c,
                        -radius * rate * rate * s,
                        0.0,
                    ),
                }
            }
            Self::FigureEight {
                centre,
                half_width: a,
                height: b,
                rate: nu,
            } => {
                let (s1, c1) = (nu * t).sin_cos();
                let (s2, c2) = (2.0 * nu * t).sin_cos();
                TrajectoryTarget {
                    theta: Vector3::new(centre[0] + a * s1, centre[1] + 0.5 * b * s2, 0.0),
                    theta_dot: Vector3::new(a * nu * c1, b * nu * c2, 0.0),
                    theta_ddot: Vector3::new(-a * nu * nu * s1, -2.0 * b * nu * nu * s2, 0.0),
                }
            }
            Self::Waypoints(p) => p.at(t),
        }
    }
}

/// Diagonal gains, per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// K_p (1/s²).
    pub kp: Vector3<f64>,
    /// K_v (1/s).
    pub kv: Vector3<f64>,
    /// K_i (1/s³).
    pub ki: Vector3<f64>,
}

/// A control law with its reference.
#[derive(Debug, Clone, PartialEq)]
pub enum Law {
    /// Eq 18: track ω_d(t).
    AngularVelocity {
        /// K_v per axis (1/s).
        kv: Vector3<f64>,
        /// ω_d(t).
        reference: AngularVelocityReference,
    },
    /// Eq 28: track θ_d(t) = [x_d, y_d, ψ_d].
    Trajectory {
        /// Gains per axis (x, y, ψ).
        gains: Gains,
        /// θ_d(t).
        reference: TrajectoryReference,
    },
}

/// What a law asks for at one instant.
#[derive(Debug, Clone, Copy)]
pub struct ControlOutput {
    /// The coordinates the generalized force is expressed in.
    pub coords: Coordinates,
    /// τ = Gᵀ g_p (N·m for ω coordinates; N, N, N·m for θ_t).
    pub generalized_force: Vector3<f64>,
    /// G (B or B_t), 6×3.
    pub g: Matrix6x3<f64>,
    /// The tracking error: ω_d − ω (rad/s) or θ_d − θ_t (m, m, rad).
    pub error: Vector3<f64>,
    /// The rate of the integral state: e for the trajectory law, 0 otherwise.
    pub integral_rate: Vector3<f64>,
    /// The contact force the commanded motion implies without rotors,
    /// λ₀ = m r̈_P − w − f_d (N, inertial); the rotors' force f_p makes it λ₀ − f_p.
    pub contact_force_without_rotors: Vector3<f64>,
    /// The unit normal at the contact (inertial).
    pub normal: Vector3<f64>,
    /// ∂λ/∂τ = m G₁ (GᵀMG)⁻¹ (G₁ the first three rows of G; N per unit of
    /// τ): how the contact force changes when the rotors produce τ + Δτ
    /// instead of τ, the motion following. Zero if GᵀMG is singular.
    pub contact_force_per_generalized_force: nalgebra::Matrix3<f64>,
}

/// The measured state a law needs.
#[derive(Debug, Clone, Copy)]
pub struct LawInput<'a> {
    /// Time (s).
    pub t: f64,
    /// Contact geometry at the estimated contact point.
    pub geom: &'a ContactGeometry,
    /// Orientation (body to inertial).
    pub q: &'a UnitQuaternion<f64>,
    /// ω (rad/s, inertial).
    pub omega: &'a Vector3<f64>,
    /// ψ, the integrated spin about the normal (rad).
    pub psi: f64,
    /// ∫e dt of the trajectory law (m·s, m·s, rad·s).
    pub integral: &'a Vector3<f64>,
}

impl Law {
    /// The coordinates this law works in.
    pub fn coordinates(&self) -> Coordinates {
        match self {
            Self::AngularVelocity { .. } => Coordinates::AngularVelocity,
            Self::Trajectory { .. } => Coordinates::ContactPoint,
        }
    }

    /// The axes of the error that have feedback (a non-zero gain): the ones
    /// the law tracks. The paper's trajectory scenario leaves ψ without.
    pub fn tracked_axes(&self) -> [bool; 3] {
        match self {
            Self::AngularVelocity { kv, .. } => [0, 1, 2].map(|i| kv[i] != 0.0),
            Self::Trajectory { gains, .. } => {
                [0, 1, 2].map(|i| gains.kp[i] != 0.0 || gains.kv[i] != 0.0 || gains.ki[i] != 0.0)
            }
        }
    }

    /// The reference's target at time `t` (s), ungoverned.
    pub fn target_at(&self, t: f64) -> Target {
        match self {
            Self::AngularVelocity { reference, .. } => Target::AngularVelocity(reference.at(t)),
            Self::Trajectory { reference, .. } => Target::Trajectory(reference.at(t)),
        }
    }

    /// Evaluates the law. Pure and allocation-free.
    pub fn evaluate(&self, body: &Body, input: &LawInput<'_>) -> ControlOutput {
        let terms = body.terms(input.geom, input.q, input.omega);
        self.evaluate_with_terms(body, input, &terms)
    }

    /// As [`Law::evaluate`], with the Newton–Euler terms already evaluated.
    pub fn evaluate_with_terms(
        &self,
        body: &Body,
        input: &LawInput<'_>,
        terms: &Terms,
    ) -> ControlOutput {
        self.evaluate_target(body, input, terms, &self.target_at(input.t))
    }

    /// As [`Law::evaluate_with_terms`], toward `target` instead of the
    /// reference's own (a governed reference, see [`crate::governor`]). A
    /// target of the other law's kind is read as zero motion.
    pub fn evaluate_target(
        &self,
        body: &Body,
        input: &LawInput<'_>,
        terms: &Terms,
        target: &Target,
    ) -> ControlOutput {
        match self {
            Self::AngularVelocity { kv, .. } => {
                let target = match target {
                    Target::AngularVelocity(t) => *t,
                    Target::Trajectory(_) => AngularVelocityTarget {
                        omega: Vector3::zeros(),
                        omega_dot: Vector3::zeros(),
                    },
                };
                let red =
                    body.reduced(input.geom, terms, Coordinates::AngularVelocity, input.omega);
                let error = target.omega - input.omega;
                let accel = target.omega_dot + kv.component_mul(&error);
                output(
                    body,
                    input.geom,
                    terms,
                    &red,
                    accel,
                    error,
                    Vector3::zeros(),
                )
            }
            Self::Trajectory { gains, .. } => {
                let target = match target {
                    Target::Trajectory(t) => *t,
                    Target::AngularVelocity(_) => TrajectoryTarget {
                        theta: Vector3::new(input.geom.contact.x, input.geom.contact.y, input.psi),
                        theta_dot: Vector3::zeros(),
                        theta_ddot: Vector3::zeros(),
                    },
                };
                let v = terms.contact_velocity;
                let theta = Vector3::new(input.geom.contact.x, input.geom.contact.y, input.psi);
                let theta_dot = Vector3::new(v.x, v.y, input.geom.n.dot(input.omega));
                let red = body.reduced(input.geom, terms, Coordinates::ContactPoint, &theta_dot);
                let e = target.theta - theta;
                let e_dot = target.theta_dot - theta_dot;
                let accel = target.theta_ddot
                    + gains.kv.component_mul(&e_dot)
                    + gains.kp.component_mul(&e)
                    + gains.ki.component_mul(input.integral);
                output(body, input.geom, terms, &red, accel, e, e)
            }
        }
    }
}

/// What a law tracks at one instant: its reference's target, or a governed one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// ω_d and ω̇_d (eq 18).
    AngularVelocity(AngularVelocityTarget),
    /// θ_d, θ̇_d, θ̈_d (eq 28).
    Trajectory(TrajectoryTarget),
}

fn output(
    body: &Body,
    geom: &ContactGeometry,
    terms: &Terms,
    red: &Reduced,
    accel: Vector3<f64>,
    error: Vector3<f64>,
    integral_rate: Vector3<f64>,
) -> ControlOutput {
    let centre_acceleration: Vector3<f64> = red.velocity_rate(&accel).fixed_rows::<3>(0).into();
    let lambda0 = body.mass * centre_acceleration - body.weight() - terms.g_d.fixed_rows::<3>(0);
    ControlOutput {
        coords: red.coords,
        generalized_force: red.generalized_force(&accel),
        g: red.g,
        error,
        integral_rate,
        contact_force_without_rotors: lambda0,
        normal: geom.n,
        contact_force_per_generalized_force: red
            .mass
            .try_inverse()
            .map_or_else(nalgebra::Matrix3::zeros, |inv| {
                body.mass * red.g.fixed_rows::<3>(0) * inv
            }),
    }
}

#[cfg(test)]
#[path = "control_tests.rs"]
mod tests;
