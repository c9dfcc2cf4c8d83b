//! A path through timed waypoints for the controller (from a ROS 2
//! planner through the bridge, or any other sender): the trajectory law's
//! reference becomes the C² spline through them (MODEL.md's waypoint
//! reference, `rollo_model::control::WaypointPath`), taken as a
//! [`crate::PathCommand`] is, at the first cycle at or after its start.

use iceoryx2::prelude::ZeroCopySend;

use crate::Header;
use crate::validate::{Reject, finite, header, limits, sample_time, within};

/// The most waypoints a [`WaypointCommand`] carries.
pub const MAX_WAYPOINTS: usize = 32;

/// [`WaypointCommand`], on demand, the ROS 2 bridge (or another sender) →
/// controller.
pub const TOPIC: &str = "control/waypoints";

crate::message! {
    /// A new trajectory through timed waypoints: x, y of the contact point
    /// and ψ, at times of the path's own clock, which starts at scenario
    /// time `start_time_s`. The first `count` entries of each array are
    /// used; the rest are zero.
    #[type_name("rollo.WaypointCommand.v1")]
    pub struct WaypointCommand {
        /// Common header.
        pub header: Header,
        /// Scenario time at which the path starts (s).
        pub start_time_s: f64,
        /// The sender's number for this command (count), echoed in the
        /// controller's report.
        pub command_id: u32,
        /// Waypoints used, 2 to [`MAX_WAYPOINTS`] (count).
        pub count: u32,
        /// Each waypoint's time on the path's own clock (s), strictly increasing.
        pub t: [f64; 32],
        /// Contact point x (m, inertial).
        pub x: [f64; 32],
        /// Contact point y (m, inertial).
        pub y: [f64; 32],
        /// Spin about the normal ψ (rad).
        pub psi: [f64; 32],
    }
}

impl WaypointCommand {
    /// The used waypoints as `(t, x, y, ψ)` (s, m, m, rad).
    pub fn waypoints(&self) -> Vec<(f64, f64, f64, f64)> {
        (0..(self.count as usize).min(MAX_WAYPOINTS))
            .map(|i| (self.t[i], self.x[i], self.y[i], self.psi[i]))
            .collect()
    }
}

/// A waypoint command: 2 to 32 waypoints, finite, times strictly
/// increasing from zero or later, inside the position bound, no leg faster
/// than [`limits::SPEED_MPS`], unused entries zero, a start time of the
/// scenario's clock and a header of the receiver's.
pub fn check(m: &WaypointCommand, now: impl Into<crate::validate::Now>) -> Result<(), Reject> {
    let n = m.count as usize;
    if !(2..=MAX_WAYPOINTS).contains(&n) {
        return Err(Reject::OutOfRange);
    }
    for a in [&m.t, &m.x, &m.y, &m.psi] {
        finite(&a[..])?;
        if a[n..].iter().any(|v| *v != 0.0) {
            return Err(Reject::Malformed);
        }
    }
    sample_time(m.start_time_s)?;
    within(&m.x[..n], limits::POSITION_M)?;
    within(&m.y[..n], limits::POSITION_M)?;
    within(&m.psi[..n], limits::POSITION_M)?;
    if m.t[0] < 0.0 {
        return Err(Reject::OutOfRange);
    }
    for i in 1..n {
        let dt = m.t[i] - m.t[i - 1];
        if dt <= 0.0 {
            return Err(Reject::Malformed);
        }
        let leg = ((m.x[i] - m.x[i - 1]).powi(2) + (m.y[i] - m.y[i - 1]).powi(2)).sqrt();
        within(&[leg / dt], limits::SPEED_MPS)?;
    }
    header(&m.header, now)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn command(points: &[(f64, f64, f64)]) -> WaypointCommand {
        let mut m = WaypointCommand {
            header: Header::new(1, 1_000, 1_000),
            start_time_s: 2.0,
            command_id: 7,
            count: points.len() as u32,
            ..WaypointCommand::default()
        };
        for (i, p) in points.iter().enumerate() {
            (m.t[i], m.x[i], m.y[i]) = *p;
        }
        m
    }

    #[test]
    fn a_timed_path_passes_and_gives_its_waypoints() {
        let m = command(&[(0.0, 0.0, 0.0), (1.0, 0.5, 0.0), (2.0, 0.5, 0.5)]);
        assert_eq!(check(&m, 1_000), Ok(()));
        assert_eq!(m.waypoints()[2], (2.0, 0.5, 0.5, 0.0));
    }

    #[test]
    fn nan_unordered_too_many_too_fast_or_stray_entries_are_refused() {
        let ok = [(0.0, 0.0, 0.0), (1.0, 0.5, 0.0)];
        let mut m = command(&ok);
        m.x[1] = f64::NAN;
        assert_eq!(check(&m, 1_000), Err(Reject::NonFinite));
        let m = command(&[(0.0, 0.0, 0.0), (1.0, 0.5, 0.0), (1.0, 1.0, 0.0)]);
        assert_eq!(check(&m, 1_000), Err(Reject::Malformed));
        let mut m = command(&ok);
        m.count = 33;
        assert_eq!(check(&m, 1_000), Err(Reject::OutOfRange));
        let m = command(&[(0.0, 0.0, 0.0)]);
        assert_eq!(check(&m, 1_000), Err(Reject::OutOfRange));
        let m = command(&[(0.0, 0.0, 0.0), (0.01, 5.0, 0.0)]);
        assert_eq!(check(&m, 1_000), Err(Reject::OutOfRange));
        let mut m = command(&ok);
        m.y[5] = 1.0;
        assert_eq!(check(&m, 1_000), Err(Reject::Malformed));
        let mut m = command(&ok);
        m.t[0] = -1.0;
        assert_eq!(check(&m, 1_000), Err(Reject::OutOfRange));
    }
}
