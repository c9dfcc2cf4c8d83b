//! The filter's own recent past, for pose fixes that arrive late.
//!
//! A fix from another computer (through the gateway) or a slow positioning
//! source reaches the filter tens of milliseconds after it was taken; a
//! sphere rolling at 5 m/s has moved 25 cm in 50 ms, five standard
//! deviations of a 5 cm fix. The filters therefore compare a late fix with
//! their own estimate *of the fix's instant*, kept here, and apply the
//! correction to the present estimate (the delayed-measurement update
//! without state augmentation: the error at the fix's instant is taken as
//! the present error, which holds while the error changes slowly over the
//! delay, a few hundredths of a second).

use std::collections::VecDeque;

use nalgebra::{UnitQuaternion, Vector2, Vector3};

/// How far back the history reaches (s): twice the window in which the
/// estimator fuses an asynchronous fix ([`crate::ASYNC_FIX_WINDOW_NS`]).
pub const HISTORY_S: f64 = 2.0 * crate::ASYNC_FIX_WINDOW_NS as f64 * 1e-9;

/// The most entries a history keeps, whatever the sample rate.
const MAX_ENTRIES: usize = 1 << 16;

/// The entries allocated up front: [`HISTORY_S`] of samples at 1 kHz.
const INITIAL_ENTRIES: usize = 256;

/// The estimates of the last [`HISTORY_S`] (and the one just before):
/// contact point (m, inertial x, y) and orientation (body → inertial) at
/// each sample time (s, the run's clock), oldest first. Room for 1 kHz is
/// allocated up front; at a faster rate it grows in the first
/// [`HISTORY_S`], and never after.
#[derive(Debug, Clone)]
pub struct PoseHistory {
    past: VecDeque<(f64, Vector2<f64>, UnitQuaternion<f64>)>,
}

impl Default for PoseHistory {
    fn default() -> Self {
        Self::new()
    }
}

impl PoseHistory {
    /// An empty history.
    pub fn new() -> Self {
        Self {
            past: VecDeque::with_capacity(INITIAL_ENTRIES),
        }
    }

    /// Forgets everything (the filter restarted).
    pub fn clear(&mut self) {
        self.past.clear();
    }

    /// Records the estimate of sample time `t` (s), after the previous ones.
    pub fn push(&mut self, t: f64, contact: Vector2<f64>, q: UnitQuaternion<f64>) {
        while self.past.len() >= 2 && self.past[1].0 <= t - HISTORY_S
            || self.past.len() >= MAX_ENTRIES
        {
            self.past.pop_front();
        }
        self.past.push_back((t, contact, q));
    }

    /// The estimate at time `t` (s): interpolated between the samples around
    /// it (linearly for the contact, by slerp for the orientation); the
    /// newest at or after it, the oldest before it (a fix older than the
    /// filter's start is compared with its start). `None` when empty.
    pub fn at(&self, t: f64) -> Option<(Vector2<f64>, UnitQuaternion<f64>)> {
        let (t1, c1, q1) = *self.past.back()?;
        if t >= t1 || t.is_nan() {
            return Some((c1, q1));
        }
        let i = self.past.partition_point(|(ti, _, _)| *ti <= t);
        if i == 0 {
            let (_, c0, q0) = self.past[0];
            return Some((c0, q0));
        }
        let (ta, ca, qa) = self.past[i - 1];
        let (tb, cb, qb) = self.past[i];
        let s = if tb > ta { (t - ta) / (tb - ta) } else { 1.0 };
        Some((ca + (cb - ca) * s, qa.slerp(&qb, s)))
    }

    /// Applies a correction found at time `t` (s) to the estimates from `t`
    /// on: the contact moved by `dc` (m), the orientation turned by `dtheta`
    /// (rad, body: q ← q ⊗ Exp(δθ)). The error a fix measured at its
    /// instant is the one the filter takes for the present, so the
    /// estimates in between share it; a later fix of an instant in between
    /// then compares with the corrected estimate and does not count the
    /// correction twice.
    pub fn correct_since(&mut self, t: f64, dc: Vector2<f64>, dtheta: Vector3<f64>) {
        let turn = UnitQuaternion::from_scaled_axis(dtheta);
        let i = self.past.partition_point(|(ti, _, _)| *ti < t);
        for (_, c, q) in self.past.range_mut(i..) {
            *c += dc;
            *q *= turn;
        }
    }

    /// How many estimates are kept.
    pub fn len(&self) -> usize {
        self.past.len()
    }

    /// Whether none is.
    pub fn is_empty(&self) -> bool {
        self.past.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(t: f64) -> (Vector2<f64>, UnitQuaternion<f64>) {
        (
            Vector2::new(5.0 * t, -2.0 * t),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 20.0 * t, 0.0)),
        )
    }

    #[test]
    fn a_time_between_samples_is_interpolated_and_the_ends_are_held() {
        let mut h = PoseHistory::new();
        for k in 0..50 {
            let t = k as f64 * 1e-3;
            let (c, q) = pose(t);
            h.push(t, c, q);
        }
        // Between samples: the contact moves linearly here, the rotation
        // about one axis at a constant rate: both exact to rounding.
        let (c, q) = h.at(0.0123).unwrap();
        let (ce, qe) = pose(0.0123);
        assert!((c - ce).norm() < 1e-12, "{c} vs {ce}");
        assert!(q.angle_to(&qe) < 1e-12, "{}", q.angle_to(&qe));
        // On a sample, at the ends and beyond them.
        assert_eq!(h.at(0.02).unwrap().0, pose(0.02).0);
        assert_eq!(h.at(1.0).unwrap().0, pose(0.049).0);
        assert_eq!(h.at(-1.0).unwrap().0, pose(0.0).0);
        assert_eq!(h.at(f64::NAN).unwrap().0, pose(0.049).0);
        assert!(PoseHistory::new().at(0.0).is_none());
    }

    #[test]
    fn the_history_keeps_its_reach_without_growing() {
        let mut h = PoseHistory::new();
        let cap = h.past.capacity();
        for k in 0..5000 {
            let t = k as f64 * 1e-3;
            let (c, q) = pose(t);
            h.push(t, c, q);
        }
        // At 1 kHz: the samples of the reach and the one before it.
        let n = h.len();
        assert!((201..=203).contains(&n), "{n} kept");
        assert_eq!(h.past.capacity(), cap, "pushing allocated");
        // The oldest kept is HISTORY_S (and two samples) back: a time within
        // the reach is interpolated, an older one held at the oldest.
        let newest = 4.999;
        let back = newest - HISTORY_S;
        assert!((h.at(back).unwrap().0 - pose(back).0).norm() < 1e-9);
        let oldest = h.past[0].0;
        assert!(oldest < back && oldest > back - 3e-3, "{oldest}");
        assert_eq!(h.at(back - 1.0).unwrap().0, pose(oldest).0);
        h.clear();
        assert!(h.is_empty());
    }

    #[test]
    fn a_correction_moves_the_estimates_from_its_instant_on() {
        let mut h = PoseHistory::new();
        for k in 0..10 {
            let t = k as f64 * 1e-3;
            let (c, q) = pose(t);
            h.push(t, c, q);
        }
        let dc = Vector2::new(0.1, -0.2);
        let dth = Vector3::new(0.0, 0.0, 0.3);
        h.correct_since(0.0045, dc, dth);
        for (k, (t, c, q)) in h.past.iter().enumerate() {
            let (c0, q0) = pose(*t);
            if k < 5 {
                assert_eq!((*c, *q), (c0, q0), "before the correction's instant");
            } else {
                assert!((c - (c0 + dc)).norm() < 1e-15);
                assert!(q.angle_to(&(q0 * UnitQuaternion::from_scaled_axis(dth))) < 1e-12);
            }
        }
    }
}
