//! The closed loop's online identification: at each control instant the
//! follower takes the state and what the rotors were asked for since the
//! last instant, and the law's model and the allocator's rotor gains take
//! its estimates from then on; the governor's envelope is sampled again
//! for the estimated body when the estimate has moved by
//! [`ENVELOPE_RESAMPLE`] since the envelope was.

use super::*;
use crate::identification::{IdentificationCounts, Outcome, Parameters};

/// The relative change of the mass, inertia or drag scale after which the
/// governor's envelope is sampled again for the estimated body.
pub const ENVELOPE_RESAMPLE: f64 = 0.01;

/// The identified parameters after one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Identified {
    /// When (s).
    pub t: f64,
    /// The estimates, relative to the model.
    pub parameters: Parameters,
}

/// A closed loop's identification.
#[derive(Debug, Clone)]
pub(super) struct Identification {
    follower: Follower,
    /// The model the estimates scale.
    nominal: Body,
    /// The estimates the governor's envelope was sampled for.
    envelope_for: Parameters,
    /// The envelope's horizon (s): the run's duration.
    horizon: f64,
}

/// The identification of a scenario that has one; `None` without one. The
/// caller has checked that the loop has a control rate.
pub(super) fn identification(scenario: &Scenario, mode: ControlMode) -> Option<Identification> {
    let settings = scenario.identification?;
    let ControlMode::ZeroOrderHold { rate_hz } = mode else {
        return None;
    };
    let identifier = Identifier::new(scenario.body, scenario.rotors, settings);
    Some(Identification {
        follower: Follower::new(identifier, 1.0 / rate_hz),
        nominal: scenario.body,
        envelope_for: Parameters::NOMINAL,
        horizon: scenario.duration,
    })
}

/// Whether `a` and `b` differ by more than `ENVELOPE_RESAMPLE` in mass,
/// inertia or drag.
fn moved(a: &Parameters, b: &Parameters) -> bool {
    [
        (a.mass_scale, b.mass_scale),
        (a.inertia_scale, b.inertia_scale),
        (a.drag_scale, b.drag_scale),
    ]
    .iter()
    .any(|(x, y)| (x - y).abs() > ENVELOPE_RESAMPLE * y.abs().max(1e-9))
}

impl ClosedLoop {
    /// Feeds the identification the state at `t` and the thrusts since the
    /// last instant; after an update, the law's model, the allocator's
    /// gains and (once moved enough) the governor's envelope are its
    /// estimates'.
    pub(super) fn identify(&mut self, t: f64, geom: &ContactGeometry) {
        let Some(id) = self.identification.as_mut() else {
            return;
        };
        let s = self.plant.state;
        let outcome = id
            .follower
            .cycle(t, geom, &s.q, &s.omega, &self.thrusts_since);
        if outcome != Some(Outcome::Updated) {
            return;
        }
        let p = id.follower.parameters();
        self.model = p.scale(&id.nominal);
        if let Some(a) = self.allocator.as_mut() {
            a.set_gains(&p.rotor_gains);
        }
        if let Some(g) = self.governor.as_mut()
            && moved(&p, &id.envelope_for)
        {
            g.set_body(self.model);
            g.prepare(
                &mut self.plant.terrain.clone(),
                self.plant.concavity_margin,
                id.horizon,
            );
            id.envelope_for = p;
        }
        self.identified.push(Identified { t, parameters: p });
    }

    /// After the command at `t`: the mean of what the rotors will produce
    /// of it over the next period, as the allocator's model has them (N).
    pub(super) fn thrusts_since_now(&mut self, t: f64, commanded: &Vector6<f64>) {
        let (Some(_), ControlMode::ZeroOrderHold { rate_hz }) = (&self.identification, self.mode)
        else {
            return;
        };
        self.thrusts_since = match self.allocator.as_ref() {
            Some(a) => a.produced_mean_over(t, 1.0 / rate_hz),
            None => *commanded,
        };
    }

    /// What the identification counted, if the loop identifies.
    pub fn identification_counts(&self) -> Option<IdentificationCounts> {
        self.identification
            .as_ref()
            .map(|id| id.follower.identifier().counts())
    }

    /// The identified parameters now, if the loop identifies.
    pub fn parameters(&self) -> Option<Parameters> {
        self.identification
            .as_ref()
            .map(|id| id.follower.parameters())
    }
}
