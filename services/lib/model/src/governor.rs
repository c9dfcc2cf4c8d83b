//! A reference governor: the paper's references made followable with real
//! rotors.
//!
//! The paper's laws assume unbounded actuators: its trajectory scenario asks
//! 60 N of a 1 kg robot in its first instant (the reference starts 6.3 m away
//! and 5 m/s faster than the robot), and its circle at 5 m/s needs more than
//! six 6 N rotors give. The governor keeps the **path** and lets the
//! **timing** give way. It feeds the law a target built from the reference
//! evaluated at a path time s(t) instead of t, plus a transition offset:
//!
//! θ_d(t) = P(s) + δ(t), θ̇_d = P′(s) σ + δ̇, θ̈_d = P″(s) σ² + P′(s) σ̇ + δ̈,
//!
//! with σ = ṡ ∈ [0, 1] the path rate (1 = the reference's own timing) and
//! P the reference (θ, θ̇, θ̈ as functions of its own time).
//!
//! - **Transition.** At the first cycle the path time starts at the point
//!   of the path nearest the robot (s₀), σ₀ the robot's speed along the
//!   path's tangent (clamped to [0, 1]), and δ carries the robot's offset from
//!   P(s₀) (position and velocity) to zero along a quintic with zero
//!   acceleration at both ends, over the shortest time whose peak
//!   acceleration stays within `transition_acceleration`. The law's error
//!   starts at zero, so its feedback asks nothing at t₀.
//! - **Speed envelope ahead.** Before the run the governor samples the path
//!   every `profile_step` of path time, takes the terrain's jet there, and
//!   finds the largest σ ≤ 1 for which the motion along the path (zero error,
//!   σ̇ = 0) keeps λ·n ≥ `normal_force_margin`, the tangential force of that
//!   motion inside the friction cone of μ, and the generalized force the law
//!   then asks within `force_budget` (the part of the rotors' capability the
//!   feed-forward may use; the rest is left to the feedback). At each cycle
//!   the rate aims at the smallest, over the `lookahead`, of
//!   √(σ*(s_j)² + 2 a (s_j − s)): the speed from which braking at
//!   `rate_acceleration` a reaches σ*(s_j) in time.
//! - **Lag.** Where the robot cannot keep up (the capability of rotors fixed
//!   in a rolling shell turns with the shell), the rate also aims at
//!   1 − |e| / (2 `lag_tolerance`) (half the rate at the tolerance, none
//!   from twice it): the reference waits for the robot rather than running
//!   away from it.
//!
//! σ̇ = clamp(`rate_gain`·(σ_aim − σ), ±a). The governor is a plain type:
//! deterministic (the same states give the same targets bit for bit), no
//! allocation per cycle, and O(lookahead/profile_step) per cycle.
//!
//! For an angular-velocity profile ω_d(s) the same holds without the
//! envelope (the robot's path is not known ahead): ω_d = ω_d(s) + δ(t),
//! ω̇_d = ω̇_d(s) σ + δ̇, with the transition a smooth step from the
//! robot's ω, and the lag rule on |ω_d − ω|.
//!
//! ```
//! use rollo_model::governor::{Governor, GovernorSettings, Measured};
//! use rollo_model::control::Target;
//! use rollo_model::simulation::Scenario;
//! use nalgebra::Vector3;
//! let scn = Scenario::paper_trajectory();
//! let mut g = Governor::new(&scn.law, scn.body, GovernorSettings::default());
//! g.prepare(&mut scn.terrain.clone(), scn.concavity_margin, scn.duration);
//! // The robot at (3, 6) moving at 1 m/s along y: the target starts there.
//! let m = Measured {
//!     theta: Vector3::new(3.0, 6.0, 0.0),
//!     theta_dot: Vector3::new(0.0, 1.0, 0.0),
//!     omega: Vector3::zeros(),
//! };
//! let Target::Trajectory(t) = g.step(0.0, &m) else { unreachable!() };
//! assert!((t.theta - m.theta).norm() < 1e-12);
//! assert!((t.theta_dot - m.theta_dot).norm() < 1e-12);
//! ```

use nalgebra::{UnitQuaternion, Vector2, Vector3};

use crate::control::{
    AngularVelocityReference, AngularVelocityTarget, Law, LawInput, Target, TrajectoryReference,
    TrajectoryTarget,
};
use crate::dynamics::Body;
use crate::geometry::ContactGeometry;
use crate::terrain::JetSource;

mod envelope;

/// The governor's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct GovernorSettings {
    /// Peak acceleration of the transition offset (m/s² on x, y; rad/s² on
    /// ψ; rad/s² of ω for the angular-velocity law).
    pub transition_acceleration: f64,
    /// Shortest transition (s).
    pub min_transition: f64,
    /// Largest |σ̇|, the path rate's rate (1/s).
    pub rate_acceleration: f64,
    /// Gain of the path rate toward its aim (1/s).
    pub rate_gain: f64,
    /// Tracking error at which the rate's aim halves, and from twice which
    /// it is zero (m on x, y; rad/s for the angular-velocity law).
    pub lag_tolerance: f64,
    /// The generalized force the motion along the path may ask at zero error
    /// (N on x, y; N·m for the angular-velocity law).
    pub force_budget: f64,
    /// How far ahead the envelope is read (s of path time).
    pub lookahead: f64,
    /// Path-time spacing of the envelope's samples (s).
    pub profile_step: f64,
    /// Keep λ·n of the path's motion at least this (N).
    pub normal_force_margin: f64,
    /// Friction coefficient μ the path's motion must stay within.
    pub friction: f64,
    /// The path's motion stays within μ − this (dimensionless), as the
    /// allocator's `friction_margin`.
    pub friction_margin: f64,
}

impl Default for GovernorSettings {
    fn default() -> Self {
        Self {
            transition_acceleration: 2.0,
            min_transition: 0.5,
            rate_acceleration: 0.5,
            rate_gain: 2.0,
            lag_tolerance: 0.15,
            force_budget: 1.5,
            lookahead: 2.0,
            profile_step: 0.02,
            normal_force_margin: 0.5,
            friction: 0.8,
            friction_margin: 0.0,
        }
    }
}

impl GovernorSettings {
    /// The first setting that is not a positive finite number (μ and the
    /// margin may be zero), by name.
    pub fn check(&self) -> Result<(), &'static str> {
        let positive = [
            (self.transition_acceleration, "transition_acceleration"),
            (self.rate_acceleration, "rate_acceleration"),
            (self.rate_gain, "rate_gain"),
            (self.lag_tolerance, "lag_tolerance"),
            (self.force_budget, "force_budget"),
            (self.lookahead, "lookahead"),
            (self.profile_step, "profile_step"),
        ];
        for (v, name) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(name);
            }
        }
        for (v, name) in [
            (self.min_transition, "min_transition"),
            (self.normal_force_margin, "normal_force_margin"),
            (self.friction, "friction"),
            (self.friction_margin, "friction_margin"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(name);
            }
        }
        Ok(())
    }
}

/// What the governor reads of the robot each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// θ_t = [x_C, y_C, ψ] (m, m, rad).
    pub theta: Vector3<f64>,
    /// θ̇_t (m/s, m/s, rad/s).
    pub theta_dot: Vector3<f64>,
    /// ω (rad/s, inertial).
    pub omega: Vector3<f64>,
}

/// Where the governor stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Path time s (s of the reference's own time).
    pub path_time: f64,
    /// Path rate σ = ṡ (1 = the reference's timing).
    pub rate: f64,
    /// Path-rate rate σ̇ (1/s).
    pub rate_dot: f64,
    /// When the transition ends (s).
    pub transition_end: f64,
    /// The envelope's σ* at s.
    pub envelope: f64,
}

#[derive(Debug, Clone, Copy)]
struct Started {
    t0: f64,
    duration: f64,
    delta0: Vector3<f64>,
    delta_dot0: Vector3<f64>,
    t_last: f64,
    s: f64,
    sigma: f64,
    sigma_dot: f64,
    last_target: Target,
}

/// The reference governor (see the module's text).
#[derive(Debug, Clone)]
pub struct Governor {
    law: Law,
    body: Body,
    settings: GovernorSettings,
    /// (σ_lo, σ*) at path times k·profile_step over the envelope's span.
    envelope: Vec<(f64, f64)>,
    /// The envelope's span (s of path time) and whether it repeats.
    span: f64,
    periodic: bool,
    /// Envelope samples the terrain gave no jet for (σ* = 0 there).
    missing_jets: usize,
    started: Option<Started>,
}

/// The quintic Hermite blend from (1, 0, 0) to (0, 0, 0) (value) and from
/// (0, 1, 0) to (0, 0, 0) (rate), with their first two derivatives in u.
fn hermite(u: f64) -> ([f64; 3], [f64; 3]) {
    let u = u.clamp(0.0, 1.0);
    let (u2, u3, u4, u5) = (u * u, u * u * u, u.powi(4), u.powi(5));
    (
        [
            1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5,
            -30.0 * u2 + 60.0 * u3 - 30.0 * u4,
            -60.0 * u + 180.0 * u2 - 120.0 * u3,
        ],
        [
            u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5,
            1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4,
            -36.0 * u + 96.0 * u2 - 60.0 * u3,
        ],
    )
}

/// Peak |H0″| and |H1″| of [`hermite`] on [0, 1].
const H0_PEAK: f64 = 5.773_502_691_896_258;
const H1_PEAK: f64 = 3.940_3;

impl Governor {
    /// A governor for `law`'s reference with the controller's model `body`.
    /// Without [`Governor::prepare`] the envelope is open (σ* = 1).
    pub fn new(law: &Law, body: Body, settings: GovernorSettings) -> Self {
        let (span, periodic) = match law {
            Law::Trajectory { reference, .. } => match reference {
                TrajectoryReference::Circle { rate, .. }
                | TrajectoryReference::FigureEight { rate, .. }
                    if *rate != 0.0 =>
                {
                    (std::f64::consts::TAU / rate.abs(), true)
                }
                TrajectoryReference::Waypoints(p) => {
                    (p.waypoints().last().map_or(0.0, |w| w.0), false)
                }
                _ => (0.0, false),
            },
            Law::AngularVelocity { .. } => (0.0, false),
        };
        Self {
            law: law.clone(),
            body,
            settings,
            envelope: Vec::new(),
            span,
            periodic,
            missing_jets: 0,
            started: None,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &GovernorSettings {
        &self.settings
    }

    /// How many envelope samples the terrain gave no jet for at the last
    /// [`Governor::prepare`]: σ* = 0 there, and the path is slowed for them.
    pub fn envelope_missing_jets(&self) -> usize {
        self.missing_jets
    }

    /// The controller's model of the body (the envelope's).
    pub fn body(&self) -> &Body {
        &self.body
    }

    /// Takes `body` as the controller's model from now on (an
    /// identification's estimate). The envelope is the old body's until
    /// [`Governor::prepare`] samples it again; the path's progress is kept.
    pub fn set_body(&mut self, body: Body) {
        self.body = body;
    }

    /// True for a path (trajectory law), false for an angular-velocity profile.
    pub fn follows_path(&self) -> bool {
        matches!(self.law, Law::Trajectory { .. })
    }

    /// Where the governor stands, once started.
    pub fn progress(&self) -> Option<Progress> {
        self.started.map(|st| Progress {
            path_time: st.s,
            rate: st.sigma,
            rate_dot: st.sigma_dot,
            transition_end: st.t0 + st.duration,
            envelope: self.envelope(st.s),
        })
    }

    /// The path time nearest `point` (x, y), over the path's span (or the
    /// first `horizon` s of a path without one), sampled every ms then
    /// refined: where the transition starts.
    fn nearest(reference: &TrajectoryReference, point: Vector2<f64>, span: f64) -> f64 {
        let dist = |s: f64| {
            let p = reference.at(s).theta;
            (Vector2::new(p.x, p.y) - point).norm_squared()
        };
        let n = ((span / 1e-3).ceil() as usize).clamp(1, 2_000_000);
        let mut best = (dist(0.0), 0.0);
        for k in 1..=n {
            let s = span * k as f64 / n as f64;
            let d = dist(s);
            if d < best.0 {
                best = (d, s);
            }
        }
        best.1
    }

    /// The target for the cycle at time `t` (s), from the robot's state
    /// `m`: the first call starts the transition, the later ones advance the
    /// path time over the time since the last call.
    pub fn step(&mut self, t: f64, m: &Measured) -> Target {
        let Some(mut st) = self.started else {
            let st = self.start(t, m);
            self.started = Some(st);
            return st.last_target;
        };
        let dt = (t - st.t_last).max(0.0);
        let set = self.settings;
        // The error of the last target against where the robot is now.
        let lag = match st.last_target {
            Target::Trajectory(tt) => {
                Vector2::new(tt.theta.x - m.theta.x, tt.theta.y - m.theta.y).norm()
            }
            Target::AngularVelocity(w) => (w.omega - m.omega).norm(),
        };
        let aim_lag = (1.0 - lag / (2.0 * set.lag_tolerance)).clamp(0.0, 1.0);
        let aim_ahead = self.ahead(st.s, st.sigma);
        // Not below the band's floor where the path needs speed to be held.
        let floor = self.envelope_band(st.s).0.min(aim_ahead);
        let aim = aim_lag.min(aim_ahead).min(1.0).max(floor);
        st.s += st.sigma * dt;
        st.sigma_dot =
            (set.rate_gain * (aim - st.sigma)).clamp(-set.rate_acceleration, set.rate_acceleration);
        st.sigma = (st.sigma + st.sigma_dot * dt).clamp(0.0, 1.0);
        if (st.sigma == 0.0 && st.sigma_dot < 0.0) || (st.sigma == 1.0 && st.sigma_dot > 0.0) {
            st.sigma_dot = 0.0;
        }
        st.t_last = t;
        st.last_target = self.target(&st, t);
        self.started = Some(st);
        st.last_target
    }

    /// The rate the envelope allows now: braking at the rate acceleration
    /// must reach every σ* within the lookahead in time.
    fn ahead(&self, s: f64, sigma: f64) -> f64 {
        if self.envelope.is_empty() {
            return 1.0;
        }
        let set = &self.settings;
        let h = set.profile_step;
        // Look as far as the path goes at the current rate, at least one step.
        let reach = (set.lookahead * sigma.max(0.05)).max(h);
        let n = (reach / h).ceil() as usize;
        let mut allowed = self.envelope(s);
        for j in 1..=n {
            let ds = j as f64 * h;
            let e = self.envelope(s + ds);
            allowed = allowed.min((e * e + 2.0 * set.rate_acceleration * ds).sqrt());
        }
        allowed
    }

    fn start(&self, t: f64, m: &Measured) -> Started {
        let set = &self.settings;
        let (s0, sigma0, delta0, delta_dot0, duration) = match &self.law {
            Law::Trajectory { reference, .. } => {
                let span = if self.span > 0.0 { self.span } else { 10.0 };
                let s0 = Self::nearest(reference, m.theta.xy(), span);
                let p = reference.at(s0);
                let tangent = p.theta_dot.xy();
                let sigma0 = if tangent.norm_squared() > 1e-12 {
                    (m.theta_dot.xy().dot(&tangent) / tangent.norm_squared()).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let d0 = m.theta - p.theta;
                let v0 = m.theta_dot - p.theta_dot * sigma0;
                // Shortest T with H0_PEAK |d|/T² + H1_PEAK |v|/T ≤ a, per
                // part (x, y together; ψ alone).
                let a = set.transition_acceleration;
                let time = |d: f64, v: f64| {
                    (H1_PEAK * v + (H1_PEAK * H1_PEAK * v * v + 4.0 * a * H0_PEAK * d).sqrt())
                        / (2.0 * a)
                };
                let duration = time(d0.xy().norm(), v0.xy().norm())
                    .max(time(d0.z.abs(), v0.z.abs()))
                    .max(set.min_transition);
                (s0, sigma0, d0, v0, duration)
            }
            Law::AngularVelocity { reference, .. } => {
                let w = reference.at(0.0);
                let d0 = m.omega - w.omega;
                // Smooth step: peak rate 1.875 |δ₀| / T.
                let duration =
                    (1.875 * d0.norm() / set.transition_acceleration).max(set.min_transition);
                (0.0, 1.0, d0, Vector3::zeros(), duration)
            }
        };
        let mut st = Started {
            t0: t,
            duration,
            delta0,
            delta_dot0,
            t_last: t,
            s: s0,
            sigma: sigma0,
            sigma_dot: 0.0,
            last_target: Target::Trajectory(TrajectoryTarget {
                theta: m.theta,
                theta_dot: m.theta_dot,
                theta_ddot: Vector3::zeros(),
            }),
        };
        st.last_target = self.target(&st, t);
        st
    }

    /// The governed target at `t` for the state `st`.
    fn target(&self, st: &Started, t: f64) -> Target {
        let tau = t - st.t0;
        let big_t = st.duration;
        let u = tau / big_t;
        match &self.law {
            Law::Trajectory { reference, .. } => {
                let p = reference.at(st.s);
                let (h0, h1) = hermite(u);
                let (delta, delta_dot, delta_ddot) = if u >= 1.0 {
                    (Vector3::zeros(), Vector3::zeros(), Vector3::zeros())
                } else {
                    (
                        st.delta0 * h0[0] + st.delta_dot0 * (big_t * h1[0]),
                        st.delta0 * (h0[1] / big_t) + st.delta_dot0 * h1[1],
                        st.delta0 * (h0[2] / (big_t * big_t)) + st.delta_dot0 * (h1[2] / big_t),
                    )
                };
                Target::Trajectory(TrajectoryTarget {
                    theta: p.theta + delta,
                    theta_dot: p.theta_dot * st.sigma + delta_dot,
                    theta_ddot: p.theta_ddot * (st.sigma * st.sigma)
                        + p.theta_dot * st.sigma_dot
                        + delta_ddot,
                })
            }
            Law::AngularVelocity { reference, .. } => {
                let w = reference.at(st.s);
                let (delta, delta_dot) = if u >= 1.0 {
                    (Vector3::zeros(), Vector3::zeros())
                } else {
                    let uc = u.clamp(0.0, 1.0);
                    let smooth = 10.0 * uc.powi(3) - 15.0 * uc.powi(4) + 6.0 * uc.powi(5);
                    let rate = (30.0 * uc * uc - 60.0 * uc.powi(3) + 30.0 * uc.powi(4)) / big_t;
                    (st.delta0 * (1.0 - smooth), -st.delta0 * rate)
                };
                Target::AngularVelocity(AngularVelocityTarget {
                    omega: w.omega + delta,
                    omega_dot: w.omega_dot * st.sigma + delta_dot,
                })
            }
        }
    }

    /// The distance (m) from `point` (x, y) to the path, searched within
    /// ±`window` s of path time around `near` (sampled every ms): the path
    /// error of a governed run (the timing is free, the path is not).
    pub fn distance_to_path(&self, point: Vector2<f64>, near: f64, window: f64) -> Option<f64> {
        let Law::Trajectory { reference, .. } = &self.law else {
            return None;
        };
        let n = ((2.0 * window / 1e-3).ceil() as usize).max(2);
        let lo = near - window;
        let mut best = f64::INFINITY;
        for k in 0..=n {
            let s = lo + 2.0 * window * k as f64 / n as f64;
            let s = if self.periodic || self.span <= 0.0 {
                s
            } else {
                s.clamp(0.0, self.span)
            };
            let p = reference.at(s).theta;
            best = best.min((Vector2::new(p.x, p.y) - point).norm());
        }
        Some(best)
    }

    /// The distance (rad/s) from `omega` to the profile ω_d(s), within
    /// ±`window` s of `near`: the profile error of a governed
    /// angular-velocity run.
    pub fn distance_to_profile(&self, omega: &Vector3<f64>, near: f64, window: f64) -> Option<f64> {
        let Law::AngularVelocity { reference, .. } = &self.law else {
            return None;
        };
        let n = ((2.0 * window / 1e-3).ceil() as usize).max(2);
        let lo = (near - window).max(0.0);
        let mut best = f64::INFINITY;
        for k in 0..=n {
            let s = lo + 2.0 * window * k as f64 / n as f64;
            best = best.min((AngularVelocityReference::at(reference, s).omega - omega).norm());
        }
        Some(best)
    }

    /// The speed (m/s, or rad/s of ω̇ for a profile) of the reference's own
    /// timing at path time `s`: what σ = 1 would go.
    pub fn nominal_speed(&self, s: f64) -> f64 {
        match &self.law {
            Law::Trajectory { reference, .. } => reference.at(s).theta_dot.xy().norm(),
            Law::AngularVelocity { reference, .. } => reference.at(s).omega_dot.norm(),
        }
    }
}

#[cfg(test)]
#[path = "governor_tests.rs"]
mod tests;
