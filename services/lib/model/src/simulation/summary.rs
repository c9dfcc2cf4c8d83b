//! The figures of a run's samples.

use super::*;

/// The norm of `e` over the `tracked` axes (see [`Law::tracked_axes`]).
pub fn tracked_norm(e: &Vector3<f64>, tracked: [bool; 3]) -> f64 {
    (0..3)
        .filter(|&i| tracked[i])
        .map(|i| e[i] * e[i])
        .sum::<f64>()
        .sqrt()
}

/// The time (s, from the samples' spacing) with τ not produced on `axes`:
/// samples whose unallocated τ over those axes exceeds `relative`·(1 + |τ|).
pub fn saturated_time(samples: &[Sample], axes: [bool; 3], relative: f64) -> f64 {
    let dt = match (samples.first(), samples.last()) {
        (Some(a), Some(b)) if samples.len() > 1 => (b.t - a.t) / (samples.len() - 1) as f64,
        _ => 0.0,
    };
    samples
        .iter()
        .filter(|s| {
            tracked_norm(&s.unallocated, axes) > relative * (1.0 + s.generalized_force.norm())
        })
        .count() as f64
        * dt
}

/// The figures `rollo sim` prints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// The axes the error figures cover.
    pub tracked: [bool; 3],
    /// |e| at the last sample.
    pub final_error: f64,
    /// max |e| over the run.
    pub peak_error: f64,
    /// |e(0)|.
    pub initial_error: f64,
    /// First time after which |e| stays within `settle_fraction`·|e(0)| (s); `None` if never.
    pub settle_time: Option<f64>,
    /// The band used for the settle time (fraction of |e(0)|).
    pub settle_fraction: f64,
    /// max |e| after the settle time.
    pub max_error_after_settle: f64,
    /// RMS of |e| over the run.
    pub rms_error: f64,
    /// max |τ| (norm of the generalized force).
    pub peak_generalized_force: f64,
    /// min λ·n (N).
    pub min_normal_force: f64,
    /// max tangential/normal force ratio over the samples in contact: the
    /// friction coefficient needed not to slip.
    pub max_required_friction: f64,
    /// Samples where λ·n ≤ 0: the sphere would leave the ground.
    pub contact_lost_samples: usize,
    /// max rotor thrust with ideal allocation (N).
    pub peak_thrust: f64,
    /// min rotor thrust with ideal allocation (N).
    pub min_thrust: f64,
    /// Time with τ not fully produced (s, from the samples' spacing).
    pub saturated_time: f64,
    /// max |unallocated τ|.
    pub peak_unallocated: f64,
}

impl Summary {
    /// Computes the summary of a run's samples (at least one). The error
    /// figures are norms over the `tracked` axes (see [`Law::tracked_axes`]):
    /// an axis without feedback is not tracked, by design, and its drift is
    /// not a tracking error.
    pub fn of(samples: &[Sample], settle_fraction: f64, tracked: [bool; 3]) -> Option<Self> {
        let first = samples.first()?;
        let last = samples.last()?;
        let norm = |s: &Sample| tracked_norm(&s.error, tracked);
        let e0 = norm(first);
        let band = settle_fraction * e0;
        let mut settle_index = Some(samples.len() - 1);
        for (i, s) in samples.iter().enumerate().rev() {
            if norm(s) > band {
                settle_index = if i + 1 < samples.len() {
                    Some(i + 1)
                } else {
                    None
                };
                break;
            }
            settle_index = Some(i);
        }
        let settle_time = settle_index.map(|i| samples[i].t);
        let max_error_after_settle = settle_index.map_or(f64::NAN, |i| {
            samples[i..].iter().map(norm).fold(0.0, f64::max)
        });
        let fold = |f: &dyn Fn(&Sample) -> f64, init: f64, m: fn(f64, f64) -> f64| {
            samples.iter().map(f).fold(init, m)
        };
        Some(Self {
            tracked,
            final_error: norm(last),
            peak_error: fold(&norm, 0.0, f64::max),
            initial_error: e0,
            settle_time,
            settle_fraction,
            max_error_after_settle,
            rms_error: (samples.iter().map(|s| norm(s).powi(2)).sum::<f64>()
                / samples.len() as f64)
                .sqrt(),
            peak_generalized_force: fold(&|s| s.generalized_force.norm(), 0.0, f64::max),
            min_normal_force: fold(&|s| s.contact_force.normal, f64::INFINITY, f64::min),
            max_required_friction: samples
                .iter()
                .filter(|s| s.contact_force.normal > 0.0)
                .map(|s| s.contact_force.required_friction())
                .fold(0.0, f64::max),
            contact_lost_samples: samples
                .iter()
                .filter(|s| s.contact_force.normal <= 0.0)
                .count(),
            peak_thrust: fold(&|s| s.thrusts.max(), f64::NEG_INFINITY, f64::max),
            min_thrust: fold(&|s| s.thrusts.min(), f64::INFINITY, f64::min),
            saturated_time: saturated_time(samples, [true; 3], 1e-9),
            peak_unallocated: fold(&|s| s.unallocated.norm(), 0.0, f64::max),
        })
    }
}
