//! Lift-off and slip: the contact a plant checks.

use super::*;

/// Bits of [`Sample::events`].
pub mod contact_events {
    /// λ·n < 0: the sphere would leave the ground.
    pub const CONTACT_LOST: u32 = 1;
    /// |λ_t| > μ λ·n: the sphere would slip.
    pub const SLIP: u32 = 2;

    /// The bits of a contact force under friction `mu`.
    pub fn of(force: &crate::dynamics::ContactForce, mu: f64) -> u32 {
        if force.normal < 0.0 {
            CONTACT_LOST
        } else if force.tangential > mu * force.normal {
            SLIP
        } else {
            0
        }
    }
}

/// Lift-off and slip as the plant saw them, checked at every control
/// instant (or every sample in continuous mode).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ContactLog {
    /// Instants checked.
    pub checks: u64,
    /// Instants with λ·n < 0.
    pub lost: u64,
    /// Instants with |λ_t| > μ λ·n (in contact).
    pub slipping: u64,
    /// When the sphere first would leave the ground (s).
    pub first_lost: Option<f64>,
    /// When it first would slip (s).
    pub first_slip: Option<f64>,
    /// Lift-off episodes (rising edges).
    pub lost_episodes: u64,
    /// Slip episodes (rising edges).
    pub slip_episodes: u64,
    /// The bits of the last check.
    pub last: u32,
}

impl ContactLog {
    /// Records one check of `force` at time `t` with friction `mu`; returns
    /// its [`contact_events`] bits.
    pub fn record(&mut self, t: f64, force: &ContactForce, mu: f64) -> u32 {
        let bits = contact_events::of(force, mu);
        self.checks += 1;
        if bits & contact_events::CONTACT_LOST != 0 {
            self.lost += 1;
            self.first_lost.get_or_insert(t);
            if self.last & contact_events::CONTACT_LOST == 0 {
                self.lost_episodes += 1;
            }
        }
        if bits & contact_events::SLIP != 0 {
            self.slipping += 1;
            self.first_slip.get_or_insert(t);
            if self.last & contact_events::SLIP == 0 {
                self.slip_episodes += 1;
            }
        }
        self.last = bits;
        bits
    }
}
