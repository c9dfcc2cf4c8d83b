//! The controller's trigger logic, without a process: which estimate each
//! cycle runs on, when it holds and why, and what is counted.

use super::*;
use rollo_interfaces::Header;

const MS: u64 = 1_000_000;
const PERIOD: u64 = MS;
/// The staleness bound: 20 periods.
const STALE: u64 = 20;

/// A valid estimate of estimator `id` for the sample at `origin_ns`
/// (sample time = origin since the epoch at 0), published 50 µs later.
fn estimate(id: u32, seq: u64, origin_ns: u64) -> StateEstimate {
    StateEstimate {
        header: Header::new(seq, origin_ns + 50_000, origin_ns),
        sample_time_s: origin_ns as f64 * 1e-9,
        orientation: [1.0, 0.0, 0.0, 0.0],
        flags: estimate_flags::ALL_VALID,
        estimator_id: id,
        ..StateEstimate::default()
    }
}

fn gate(trigger: Trigger) -> EstimateGate {
    EstimateGate::new(
        trigger,
        EstimatorLock::new(STALE, PERIOD),
        Admission {
            stale_ns: STALE * PERIOD,
            lockstep: trigger == Trigger::Lockstep,
        },
        0,
    )
}

const SYNC: Trigger = Trigger::Estimate {
    period_ns: PERIOD,
    allowance_ns: 500_000,
};
const FIXED: Trigger = Trigger::FixedRate { period_ns: PERIOD };

fn controlled_on(d: Option<Decision>) -> u64 {
    match d {
        Some(Decision::Control(e)) => e.header.seq,
        other => panic!("expected control, got {other:?}"),
    }
}

#[test]
fn lockstep_decides_every_estimate_at_once_and_never_by_the_wall_clock() {
    let mut g = gate(Trigger::Lockstep);
    assert!(g.per_estimate());
    assert_eq!(g.wake_by_ns(), u64::MAX);
    // Two estimates in one wake-up: two cycles, none skipped.
    for seq in 1..=2 {
        assert!(g.offer(1, &estimate(1, seq, seq * PERIOD), 2 * PERIOD));
        assert_eq!(controlled_on(g.decide(2 * PERIOD, None)), seq);
        // Published an hour late: lockstep time is the step, no miss.
        g.published(3_600_000 * MS);
    }
    // An hour old at the wall clock: still taken and controlled on.
    let old = estimate(1, 3, 3 * PERIOD);
    assert!(g.offer(1, &old, 3_600_000 * MS));
    assert_eq!(controlled_on(g.decide(3_600_000 * MS, None)), 3);
    assert_eq!(g.decide(3_600_000 * MS, None), None, "nothing taken since");
    let c = g.counts();
    assert_eq!((c.cycles, c.skipped_cycles, c.deadline_misses), (3, 0, 0));
}

#[test]
fn sensor_synchronous_runs_the_newest_of_a_wake_up_and_counts_the_other_skipped_and_missed() {
    let mut g = gate(SYNC);
    assert!(!g.per_estimate());
    // Deadline: the first sample's tick + the allowance.
    assert_eq!(g.wake_by_ns(), PERIOD + 500_000);
    let woke = 2 * PERIOD + 100_000;
    assert!(g.offer(1, &estimate(1, 1, PERIOD), woke));
    assert!(g.offer(1, &estimate(1, 2, 2 * PERIOD), woke));
    assert_eq!(controlled_on(g.decide(woke, None)), 2);
    // The first sample's answer was due at 2 ms and never came: a miss.
    assert_eq!(g.counts().deadline_misses, 1);
    // The second's is due at the plant's next tick after it: 3 ms.
    g.published(3 * PERIOD - 1);
    assert_eq!(g.counts().deadline_misses, 1);
    // The next deadline: that sample's next tick + the allowance.
    assert_eq!(g.wake_by_ns(), 3 * PERIOD + 500_000);
    // An event without a taken estimate before the deadline: no cycle.
    assert_eq!(g.decide(3 * PERIOD, None), None);
    let c = g.counts();
    assert_eq!((c.cycles, c.skipped_cycles), (1, 1));
}

#[test]
fn one_rule_counts_a_miss_the_request_after_the_plants_next_tick() {
    let mut g = gate(SYNC);
    assert!(g.offer(1, &estimate(1, 1, PERIOD), PERIOD + 10_000));
    g.decide(PERIOD + 10_000, None).unwrap();
    g.published(2 * PERIOD + 1);
    assert_eq!(g.counts().deadline_misses, 1);
    // A second report for the same cycle counts nothing more.
    g.published(5 * PERIOD);
    assert_eq!(g.counts().deadline_misses, 1);

    // The fixed rate by the same rule, the tick it answers given.
    let mut f = gate(FIXED);
    assert!(f.offer(1, &estimate(1, 1, PERIOD), PERIOD + 300_000));
    f.decide(PERIOD + 300_000, Some(PERIOD)).unwrap();
    f.published(2 * PERIOD - 1);
    assert_eq!(f.counts().deadline_misses, 0);
    f.decide(2 * PERIOD + 300_000, Some(2 * PERIOD)).unwrap();
    f.published(3 * PERIOD + 1);
    // And each tick the clock skipped is a cycle that missed.
    f.ticks_skipped(2);
    let c = f.counts();
    assert_eq!((c.deadline_misses, c.skipped_cycles), (3, 2));
}

#[test]
fn with_no_estimate_by_the_deadline_the_cycle_holds_once_per_period() {
    let mut g = gate(SYNC);
    // Never one yet: no estimate, not a stale one.
    let first = g.wake_by_ns();
    assert_eq!(
        g.decide(first, None),
        Some(Decision::Hold(Hold::NoEstimate, None))
    );
    assert_eq!(g.wake_by_ns(), first + PERIOD);
    // Woken late, far past it: the next deadline is half a period on at
    // the earliest, not a burst of holds.
    let late = first + 10 * PERIOD;
    assert!(matches!(g.decide(late, None), Some(Decision::Hold(..))));
    assert_eq!(g.wake_by_ns(), late + PERIOD / 2);
    // After an estimate, a silent deadline is a stale-estimate hold on it.
    let t = late + PERIOD / 2;
    assert!(g.offer(1, &estimate(1, 1, t - 100_000), t));
    controlled_on(g.decide(t, None));
    let d = g.wake_by_ns();
    match g.decide(d, None) {
        Some(Decision::Hold(Hold::StaleEstimate, Some(e))) => assert_eq!(e.header.seq, 1),
        other => panic!("{other:?}"),
    }
    let c = g.counts();
    assert_eq!((c.cycles, c.estimate_deadline_holds), (4, 3));
    assert_eq!(
        c.deadline_misses, 0,
        "a hold on the watchdog answers no sample"
    );
}

/// The run's last sample is at 3 ms: its estimate is on time, the deadline
/// for a 4 ms sample holds as the run's end (the set stopping), and only a
/// missing estimate within the run counts as a deadline hold.
#[test]
fn after_the_runs_last_sample_the_cycle_holds_for_the_runs_end_not_a_missing_estimate() {
    let mut g = gate(SYNC).with_last_sample(3 * PERIOD);
    for k in 1..=2u64 {
        assert!(g.offer(1, &estimate(1, k, k * PERIOD), k * PERIOD + 100_000));
        controlled_on(g.decide(k * PERIOD + 100_000, None));
    }
    // The 3 ms sample's estimate does not come: a hold within the run.
    let d = g.wake_by_ns();
    assert_eq!(d, 3 * PERIOD + 500_000);
    assert!(matches!(
        g.decide(d, None),
        Some(Decision::Hold(Hold::StaleEstimate, Some(_)))
    ));
    // The deadlines of 4 and 5 ms are after the run's last sample.
    for _ in 0..2 {
        let d = g.wake_by_ns();
        assert!(matches!(
            g.decide(d, None),
            Some(Decision::Hold(Hold::RunEnded, Some(_)))
        ));
    }
    let c = g.counts();
    assert_eq!((c.cycles, c.estimate_deadline_holds), (5, 1));
}

/// The same at a fixed rate: the ticks after the run's last sample (3 ms)
/// hold for the run's end, neither repeating the last estimate nor
/// holding on it as stale.
#[test]
fn at_a_fixed_rate_the_ticks_after_the_runs_last_sample_hold_for_the_runs_end() {
    let mut g = gate(FIXED).with_last_sample(3 * PERIOD);
    for k in 1..=3u64 {
        assert!(g.offer(1, &estimate(1, k, k * PERIOD), k * PERIOD + 100_000));
        controlled_on(g.decide(k * PERIOD + 300_000, Some(k * PERIOD)));
    }
    for k in 4..30u64 {
        assert!(matches!(
            g.decide(k * PERIOD + 300_000, Some(k * PERIOD)),
            Some(Decision::Hold(Hold::RunEnded, Some(_)))
        ));
    }
    let c = g.counts();
    assert_eq!((c.cycles, c.repeated_estimates), (29, 0));
}

#[test]
fn the_fixed_rate_repeats_the_last_estimate_until_it_is_stale() {
    let mut g = gate(FIXED);
    assert_eq!(g.wake_by_ns(), u64::MAX);
    assert_eq!(
        g.decide(PERIOD, Some(PERIOD)),
        Some(Decision::Hold(Hold::NoEstimate, None))
    );
    assert!(g.offer(1, &estimate(1, 1, 2 * PERIOD), 2 * PERIOD + 300_000));
    assert_eq!(
        controlled_on(g.decide(2 * PERIOD + 300_000, Some(2 * PERIOD))),
        1
    );
    // Nothing fresh: the same estimate again, counted, while it is young.
    assert_eq!(
        controlled_on(g.decide(3 * PERIOD + 300_000, Some(3 * PERIOD))),
        1
    );
    assert_eq!(g.counts().repeated_estimates, 1);
    // Older than the staleness bound at the cycle: a hold on it.
    let t = (3 + STALE) * PERIOD;
    assert!(matches!(
        g.decide(t, Some(t)),
        Some(Decision::Hold(Hold::StaleEstimate, Some(_)))
    ));
    assert_eq!(g.counts().cycles, 4);
}

#[test]
fn refused_estimates_never_reach_a_cycle_and_flagged_ones_hold() {
    let mut g = gate(SYNC);
    let woke = PERIOD + 100_000;
    // Non-finite: refused by the contract, counted by reason.
    let mut nan = estimate(1, 1, PERIOD);
    nan.omega[0] = f64::NAN;
    assert!(!g.offer(1, &nan, woke));
    // Not a unit quaternion: refused likewise.
    let mut skew = estimate(1, 2, PERIOD);
    skew.orientation = [2.0, 0.0, 0.0, 0.0];
    assert!(!g.offer(1, &skew, woke));
    assert_eq!(g.decide(woke, None), None);
    assert_eq!(g.inbox().rejections.total(), 2);
    // Finite but flagged invalid by its estimator: taken, and the cycle holds.
    let mut flagged = estimate(1, 3, PERIOD);
    flagged.flags = 0;
    assert!(g.offer(1, &flagged, woke));
    assert!(matches!(
        g.decide(woke, None),
        Some(Decision::Hold(Hold::InvalidEstimate, Some(_)))
    ));
}

#[test]
fn a_second_estimator_is_not_mixed_in_and_takes_over_after_the_staleness_bound() {
    let mut g = gate(SYNC);
    let mut t = PERIOD;
    assert!(g.offer(1, &estimate(1, 1, t), t + 100_000));
    controlled_on(g.decide(t + 100_000, None));
    // Estimator 2 while 1 is fresh: not taken, counted as conflicting.
    assert!(!g.offer(2, &estimate(2, 1, t), t + 200_000));
    assert_eq!(g.lock().counts().conflicting, 1);
    // Estimator 1 falls silent; 2 answers every sample from then on.
    let mut taken_at = None;
    for seq in 2..60 {
        t += PERIOD;
        if g.offer(2, &estimate(2, seq, t), t + 100_000) {
            taken_at.get_or_insert(seq);
            if let Some(Decision::Control(e)) = g.decide(t + 100_000, None) {
                g.controlled(&e);
                break;
            }
        }
    }
    assert_eq!(g.lock().active(), Some(2));
    assert_eq!(g.lock().counts().switches, 1);
    assert!(taken_at.is_some());
}
