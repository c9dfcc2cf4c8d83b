//! The identifier fed from a control loop's own values: each cycle's ω
//! (the estimate's) and the thrusts the rotors produce (the allocator's
//! model of them). What the identifier needs besides, ω̇, no estimate
//! carries. A difference of ω over one cycle would carry the estimator's
//! noise on ω times the rate (at 1 kHz, 1.4 rad/s² for 1 mrad/s); over a
//! window of [`FOLLOW_WINDOW`] cycles it is N^{3/2} times smaller. The
//! follower pairs that mean ω̇ with the window's middle state and the
//! thrusts' mean over the window: one observation a window. (The mean of
//! each cycle's rotor forces instead, the rotors turning with the body
//! within a window, was tried: it moved one gain's bias from 3.6 % to
//! 5.8 % and tracked no better on the robot's corners.)

use nalgebra::{UnitQuaternion, Vector3, Vector6};

use super::{Identifier, Observation, Outcome, Parameters};
use crate::geometry::ContactGeometry;

/// Cycles per observation (even: the middle one is a cycle).
pub const FOLLOW_WINDOW: usize = 10;

/// One cycle's values.
#[derive(Debug, Clone, Copy)]
struct Cycle {
    t: f64,
    geometry: ContactGeometry,
    q: UnitQuaternion<f64>,
    omega: Vector3<f64>,
    /// The mean thrusts over the period ending here (N).
    thrusts: Vector6<f64>,
}

/// An [`Identifier`] fed cycle by cycle.
#[derive(Debug, Clone)]
pub struct Follower {
    identifier: Identifier,
    period_s: f64,
    window: [Option<Cycle>; FOLLOW_WINDOW + 1],
    len: usize,
    /// Windows begun again because a cycle was missing or held.
    restarts: u64,
}

impl Follower {
    /// Feeds `identifier` from a loop of period `period_s` (s).
    pub fn new(identifier: Identifier, period_s: f64) -> Self {
        Self {
            identifier,
            period_s,
            window: [None; FOLLOW_WINDOW + 1],
            len: 0,
            restarts: 0,
        }
    }

    /// The current estimates.
    pub fn parameters(&self) -> Parameters {
        self.identifier.parameters()
    }

    /// The identifier (its counts, its uncertainty).
    pub fn identifier(&self) -> &Identifier {
        &self.identifier
    }

    /// Windows begun again because a cycle was missing or held (count).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// A cycle that ran no law (a hold, a gap): the window begins again.
    pub fn interrupt(&mut self) {
        if self.len > 0 {
            self.restarts += 1;
        }
        self.len = 0;
    }

    /// The cycle at `t` (s): the contact's geometry, orientation (body →
    /// inertial), ω (rad/s, inertial), and the mean of the thrusts the
    /// rotors produced over the period that ends at `t` (N, before their
    /// gains). Returns what became of the window's observation when this
    /// cycle ends a window.
    pub fn cycle(
        &mut self,
        t: f64,
        geometry: &ContactGeometry,
        q: &UnitQuaternion<f64>,
        omega: &Vector3<f64>,
        thrusts: &Vector6<f64>,
    ) -> Option<Outcome> {
        let c = Cycle {
            t,
            geometry: *geometry,
            q: *q,
            omega: *omega,
            thrusts: *thrusts,
        };
        if let Some(last) = self.len.checked_sub(1).and_then(|i| self.window[i])
            && ((t - last.t) - self.period_s).abs() > 0.5 * self.period_s
        {
            self.interrupt();
        }
        self.window[self.len] = Some(c);
        self.len += 1;
        if self.len < FOLLOW_WINDOW + 1 {
            return None;
        }
        let w = self.window.map(|c| c.expect("a full window"));
        let (first, last, middle) = (w[0], w[FOLLOW_WINDOW], w[FOLLOW_WINDOW / 2]);
        // The periods of the window end at its cycles 1 … N.
        let thrusts =
            w[1..].iter().fold(Vector6::zeros(), |s, c| s + c.thrusts) / FOLLOW_WINDOW as f64;
        let outcome = self.identifier.update(&Observation {
            geometry: &middle.geometry,
            q: middle.q,
            omega: middle.omega,
            omega_dot: (last.omega - first.omega) / (last.t - first.t),
            rotor_forces: self
                .identifier
                .rotor_forces(&middle.geometry, &middle.q, &thrusts),
        });
        // The window's last cycle begins the next.
        self.window[0] = Some(last);
        self.len = 1;
        Some(outcome)
    }
}
