//! Unit tests of the controller's decisions: the estimator lock and hand-over, admission, terrain choice, holds.

use super::*;
use rollo_model::terrain::{AnalyticTerrain, Terrain};

const MS: u64 = 1_000_000;

#[test]
fn estimates_are_admitted_fresh_valid_and_any_age_in_lockstep() {
    let rt = Admission {
        stale_ns: 20 * MS,
        lockstep: false,
    };
    assert_eq!(rt.check(true, 100 * MS, 120 * MS), Ok(()));
    assert_eq!(rt.check(true, 100 * MS, 121 * MS), Err(Hold::StaleEstimate));
    assert_eq!(
        rt.check(false, 100 * MS, 101 * MS),
        Err(Hold::InvalidEstimate)
    );
    let ls = Admission {
        lockstep: true,
        ..rt
    };
    assert_eq!(ls.check(true, 0, 10_000 * MS), Ok(()));
    assert_eq!(ls.check(false, 0, 0), Err(Hold::InvalidEstimate));
    // An estimate stamped after the cycle (clock skew) is not stale.
    assert_eq!(rt.check(true, 200 * MS, 100 * MS), Ok(()));
}

#[test]
fn the_first_estimator_is_locked_and_a_second_one_is_refused_while_it_is_fresh() {
    let mut l = EstimatorLock::new(20, MS);
    assert!(l.accept(1, 0, 0, 0));
    for k in 1..100u64 {
        assert!(l.accept(1, k * MS, k * MS, k));
        assert!(!l.accept(2, k * MS + 1, k * MS + 1, k), "cycle {k}");
    }
    assert_eq!(l.active(), Some(1));
    assert_eq!(l.counts().conflicting, 99);
    assert_eq!(l.counts().switches, 0);
}

#[test]
fn another_estimator_takes_over_after_the_silence_and_a_run_of_its_own() {
    let mut l = EstimatorLock::new(20, MS);
    for k in 0..50u64 {
        assert!(l.accept(1, k * MS, k * MS, k));
        l.controlled(k, k * MS);
    }
    // Estimator 1 falls silent at cycle 49; estimator 7 starts at 100.
    let mut took_over = None;
    for k in 100..200u64 {
        if l.accept(7, k * MS, k * MS, k) {
            took_over = Some(k);
            l.controlled(k, k * MS);
            break;
        }
    }
    // Silent since 49 ms, so the bound holds at once; 7 needs 20 in a row.
    assert_eq!(took_over, Some(119));
    assert_eq!(l.active(), Some(7));
    let c = l.counts();
    assert_eq!(
        (c.switches, c.last_gap_cycles, c.max_gap_cycles),
        (1, 70, 70)
    );
    assert_eq!(
        (c.max_recovery_cycles, c.max_recovery_samples),
        (19, 19),
        "{c:?}"
    );
    // The old one coming back is now the foreign one.
    assert!(!l.accept(1, 120 * MS, 120 * MS, 120));
    assert_eq!(l.counts().conflicting, 1);
}

#[test]
fn a_new_estimator_that_falls_behind_while_it_starts_recovers_in_its_own_samples() {
    let mut l = EstimatorLock::new(20, MS);
    assert!(l.accept(1, 0, 0, 0));
    l.controlled(0, 0);
    // Estimator 7's estimates of consecutive samples arrive one every
    // other cycle: 20 of them take 38 cycles, but 19 sample periods.
    let mut took_over = None;
    for i in 0..40u64 {
        let (sample, cycle) = ((100 + i) * MS, 100 + 2 * i);
        if l.accept(7, sample, cycle * MS, cycle) {
            took_over = Some(i);
            l.controlled(cycle, sample);
            break;
        }
    }
    assert_eq!(took_over, Some(19));
    let c = l.counts();
    assert_eq!(
        (c.max_recovery_cycles, c.max_recovery_samples),
        (38, 19),
        "{c:?}"
    );
}

#[test]
fn a_stall_that_delays_both_estimators_does_not_flip_the_lock() {
    let mut l = EstimatorLock::new(20, MS);
    assert!(l.accept(1, 0, 0, 0));
    // A 30 ms stall: 1 has been silent past the bound, and the other's
    // estimates of the stall arrive before 1's.
    for i in 0..19u64 {
        assert!(!l.accept(2, 30 * MS + i, 30 * MS + i, 30));
    }
    assert!(
        l.accept(1, 30 * MS + 19, 30 * MS + 19, 30),
        "the current one is back"
    );
    for i in 0..19u64 {
        assert!(!l.accept(2, 31 * MS + i, 31 * MS + i, 31));
    }
    assert_eq!(l.active(), Some(1));
    assert_eq!(l.counts().switches, 0);
}

#[test]
fn holds_are_counted_by_reason() {
    let mut h = HoldCounts::default();
    for r in [
        Hold::NoEstimate,
        Hold::StaleEstimate,
        Hold::StaleEstimate,
        Hold::InvalidEstimate,
        Hold::NoTerrain,
        Hold::TooConcave,
        Hold::TooConcave,
        Hold::TooConcave,
    ] {
        h.record(r);
    }
    assert_eq!(
        h,
        HoldCounts {
            no_estimate: 1,
            stale_estimate: 2,
            invalid_estimate: 1,
            no_terrain: 1,
            too_concave: 3,
            run_ended: 0
        }
    );
}

#[test]
fn a_failed_query_falls_back_to_the_expansion_or_holds() {
    let t = AnalyticTerrain::paper_bowl();
    let jet = t.jet(0.3, 0.2).unwrap();
    let failed = || {
        Err(JetUnavailable::NoAnswer {
            x: 0.3,
            y: 0.2,
            deadline_us: 300,
        })
    };
    assert_eq!(
        TerrainChoice::of(Ok(jet), || None),
        TerrainChoice::Fresh(jet)
    );
    assert_eq!(
        TerrainChoice::of(failed(), || Some(jet)),
        TerrainChoice::Fallback(jet)
    );
    assert_eq!(TerrainChoice::of(failed(), || None), TerrainChoice::None);
    // A fresh answer never asks for the fallback.
    assert_eq!(
        TerrainChoice::of(Ok(jet), || panic!("fallback asked for")),
        TerrainChoice::Fresh(jet)
    );
}

#[test]
fn the_integral_is_frozen_while_the_rotors_are_saturated() {
    let mut i = Integrator::default();
    let rate = Vector3::new(1.0, -2.0, 0.5);
    i.advance(&rate, 0.001);
    i.set_saturated(true);
    for _ in 0..100 {
        i.advance(&rate, 0.001);
    }
    assert_eq!(i.value(), rate * 0.001);
    i.set_saturated(false);
    i.advance(&rate, 0.001);
    assert_eq!(i.value(), rate * 0.001 + rate * 0.001);
}

fn circle_law() -> Law {
    Law::Trajectory {
        gains: rollo_model::control::Gains {
            kp: Vector3::repeat(4.0),
            kv: Vector3::repeat(4.0),
            ki: Vector3::zeros(),
        },
        reference: TrajectoryReference::paper_circle(),
    }
}

fn small_circle(start: f64, id: u32) -> NewPath {
    NewPath {
        start_time_s: start,
        id,
        reference: NewReference::Trajectory(TrajectoryReference::Circle {
            centre: [1.0, 2.0],
            radius: 0.5,
            rate: 2.0,
            phase: 0.0,
        }),
    }
}

#[test]
fn a_path_starts_at_the_first_cycle_at_or_after_its_start_time() {
    let mut law = circle_law();
    let mut s = PathSwitch::default();
    assert!(!s.at_cycle(0.999, &mut law));
    s.offer(small_circle(1.5, 7), &law).unwrap();
    assert!(!s.at_cycle(1.499, &mut law));
    assert_eq!(law, circle_law(), "not before its start");
    assert!(s.at_cycle(1.5, &mut law));
    assert_eq!((s.active(), s.taken, s.origin_s()), (7, 1, 1.5));
    // The path's own time starts at its start: at t = 1.5 the target is
    // the new circle's point at s = 0, (1.5, 2).
    let tgt = law.target_at(s.path_time(1.5));
    let rollo_model::control::Target::Trajectory(t) = tgt else {
        panic!("a trajectory law")
    };
    assert!((t.theta - Vector3::new(1.5, 2.0, 0.0)).norm() < 1e-12);
    assert!((t.theta_dot - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    assert!(!s.at_cycle(1.501, &mut law), "taken once");
}

#[test]
fn offers_for_the_other_law_or_the_past_are_refused_and_counted() {
    let mut law = circle_law();
    let mut s = PathSwitch::default();
    let spin = NewPath {
        start_time_s: 3.0,
        id: 1,
        reference: NewReference::AngularVelocity(AngularVelocityReference::Constant {
            omega: [0.0, 1.0, 0.0],
        }),
    };
    assert_eq!(s.offer(spin, &law), Err(PathRefused::WrongLaw));
    s.at_cycle(2.0, &mut law);
    assert_eq!(
        s.offer(small_circle(1.0, 2), &law),
        Err(PathRefused::InThePast)
    );
    s.offer(small_circle(4.0, 3), &law).unwrap();
    s.offer(small_circle(5.0, 4), &law).unwrap();
    assert!(
        !s.at_cycle(4.5, &mut law),
        "the newer offer replaced the first"
    );
    assert!(s.at_cycle(5.0, &mut law));
    assert_eq!(
        (
            s.wrong_law,
            s.in_the_past,
            s.superseded,
            s.taken,
            s.active()
        ),
        (1, 1, 1, 1, 4)
    );
}
