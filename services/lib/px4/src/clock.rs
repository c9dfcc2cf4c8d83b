//! PX4's clock (µs; since its boot, or the agent's time base when
//! `UXRCE_DDS_SYNCT` synchronises them) mapped to this computer's
//! `CLOCK_MONOTONIC`.
//!
//! Every sample gives one bound: its arrival is after its own time plus the
//! link's latency, so arrival − stamp ≥ offset + the link's minimum latency.
//! The smallest arrival − stamp over a sliding window (10 s by default) is
//! that bound met by the window's fastest sample; minus the link's known
//! floor (`px4.link_latency_us`: the uXRCE-DDS frame's time on the wire) it
//! is the offset.
//!
//! The offset applied to the samples changes smoothly: a sample's time
//! differences are PX4's own, and the filter integrates its IMU over them.
//! A faster sample proves the offset lower, and it is taken at once; a
//! bound that rises (the window's fastest sample left it: the link got
//! slower, or PX4's clock runs slow) is followed at most `slew_ppm` of
//! PX4's time, enough for any crystal's drift. A 1 s window with its bound
//! taken at once moved sample times by up to 0.2 ms in one step whenever a
//! loaded link's fastest sample left it: a 5 % error in one IMU sample's
//! interval at 250 Hz.
//!
//! A sample whose arrival − stamp is more than `max_step_ns` above the
//! offset is old (it maps to its old time and is refused as stale by its
//! user), unless [`STEP_SAMPLES`] such samples in a row agree with each
//! other: then PX4 rebooted or its time sync stepped back, and the map
//! starts again from them, counted. A step forward lowers the bound and is
//! taken at once.

use std::collections::VecDeque;

/// The map from PX4's clock to `CLOCK_MONOTONIC`.
#[derive(Debug, Clone)]
pub struct ClockMap {
    window_ns: u64,
    floor_ns: u64,
    max_step_ns: u64,
    /// How fast the applied offset may rise (ns per ns of PX4's time).
    slew: f64,
    /// (arrival ns, arrival − stamp ns), offsets increasing from the front.
    lows: VecDeque<(u64, i128)>,
    /// The offset applied (arrival − stamp, ns, before the floor), and the
    /// stamp it was last moved at (µs).
    applied: Option<(i128, u64)>,
    /// Samples in a row above the offset by more than `max_step_ns`, and
    /// the first of them: (count, its offset, its stamp µs, its arrival ns).
    pending: (u32, i128, u64, u64),
    /// Samples the map has learnt from since it last started (count), and
    /// the arrivals of the first and the last of them (ns).
    learnt: (u32, u64, u64),
    resets: u64,
}

/// How many old-looking samples in a row, agreeing with each other, make a
/// new clock (a reboot, a time-sync step back); and how many a map learns
/// from before it is known.
pub const STEP_SAMPLES: u32 = 10;

/// How long samples must have been arriving before the map is known (ns).
pub const KNOWN_AFTER_NS: u64 = 100_000_000;

/// How many lower bounds the window keeps at most (older ones go first):
/// 10 s of offsets that rise with every sample (a slow PX4 clock) at
/// 1.6 kHz.
const CAPACITY: usize = 16_384;

impl ClockMap {
    /// A map over `window_ns` of samples, for a link whose minimum latency
    /// is `floor_ns`, whose applied offset rises at most `slew_ppm` (µs per
    /// s of PX4's time); an offset step over `max_step_ns` restarts it.
    pub fn new(window_ns: u64, floor_ns: u64, max_step_ns: u64, slew_ppm: f64) -> Self {
        Self {
            window_ns,
            floor_ns,
            max_step_ns,
            slew: slew_ppm * 1e-6,
            lows: VecDeque::with_capacity(CAPACITY),
            applied: None,
            pending: (0, 0, 0, 0),
            learnt: (0, 0, 0),
            resets: 0,
        }
    }

    /// Takes a sample stamped `stamp_us` (PX4's clock) that arrived at
    /// `arrival_ns` (CLOCK_MONOTONIC) and returns its time on
    /// CLOCK_MONOTONIC (ns), never after its arrival.
    pub fn observe(&mut self, stamp_us: u64, arrival_ns: u64) -> u64 {
        let offset = i128::from(arrival_ns) - i128::from(stamp_us) * 1000;
        let step = i128::from(self.max_step_ns);
        if let Some(&(_, low)) = self.lows.front()
            && offset - low > step
        {
            let (n, first, first_stamp, first_arrival) = self.pending;
            self.pending = if n > 0 && (offset - first).abs() <= step {
                (n + 1, first, first_stamp, first_arrival)
            } else {
                (1, offset, stamp_us, arrival_ns)
            };
            // A new clock also runs like one: its stamps advance with the
            // arrivals (half to twice as fast), not a burst of old samples.
            let stamps = stamp_us.saturating_sub(self.pending.2) as f64 * 1e3;
            let arrivals = arrival_ns.saturating_sub(self.pending.3) as f64;
            let runs = arrivals > 0.0 && (0.5 * arrivals..=2.0 * arrivals).contains(&stamps);
            if self.pending.0 < STEP_SAMPLES || !runs {
                return self.map(stamp_us).min(arrival_ns);
            }
            self.lows.clear();
            self.applied = None;
            self.learnt = (0, 0, 0);
            self.resets += 1;
        }
        self.pending = (0, 0, 0, 0);
        let (n, first, _) = self.learnt;
        self.learnt = match n {
            0 => (1, arrival_ns, arrival_ns),
            _ => (n.saturating_add(1), first, arrival_ns),
        };
        while self.lows.back().is_some_and(|&(_, o)| o >= offset) {
            self.lows.pop_back();
        }
        if self.lows.len() == CAPACITY {
            self.lows.pop_front();
        }
        self.lows.push_back((arrival_ns, offset));
        while self
            .lows
            .front()
            .is_some_and(|&(at, _)| at + self.window_ns < arrival_ns)
        {
            self.lows.pop_front();
        }
        self.apply(stamp_us);
        self.map(stamp_us).min(arrival_ns)
    }

    /// Moves the applied offset towards the window's bound: down at once,
    /// up at most `slew` of the stamps' advance; while the clock is being
    /// learnt, to the bound.
    fn apply(&mut self, stamp_us: u64) {
        let Some(&(_, bound)) = self.lows.front() else {
            return;
        };
        self.applied = Some(match self.applied {
            Some((a, at_us)) if self.is_known() && bound > a => {
                let room = (stamp_us.saturating_sub(at_us) as f64 * 1e3 * self.slew) as i128;
                (bound.min(a + room), stamp_us.max(at_us))
            }
            _ => (bound, stamp_us),
        });
    }

    /// The offset applied (ns, before the floor; 0 before the first sample).
    fn offset(&self) -> i128 {
        self.applied.map_or(0, |(a, _)| a)
    }

    /// PX4's `stamp_us` on CLOCK_MONOTONIC (ns) with the current offset
    /// (`stamp` itself, in ns, before the first sample).
    pub fn map(&self, stamp_us: u64) -> u64 {
        let t = i128::from(stamp_us) * 1000 + self.offset() - i128::from(self.floor_ns);
        t.clamp(0, i128::from(u64::MAX)) as u64
    }

    /// CLOCK_MONOTONIC `mono_ns` on PX4's clock (µs), for the commands'
    /// timestamps.
    pub fn to_px4_us(&self, mono_ns: u64) -> u64 {
        let t = i128::from(mono_ns) - self.offset() + i128::from(self.floor_ns);
        (t.max(0) / 1000) as u64
    }

    /// How often the map started again (PX4 reboots, time-sync steps).
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// True once the map has learnt from [`STEP_SAMPLES`] samples arriving
    /// over [`KNOWN_AFTER_NS`] since it started: before, the bound may
    /// still be a burst of samples that waited in a queue (a reader's
    /// history when the driver starts, drained in microseconds), and a
    /// sample's time is not known.
    pub fn is_known(&self) -> bool {
        let (n, first, last) = self.learnt;
        n >= STEP_SAMPLES && last - first >= KNOWN_AFTER_NS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// PX4 booted 12.3 s after this computer; samples at 250 Hz arrive
    /// 0.6 ms (the wire) plus a jitter of up to 2 ms late.
    #[test]
    fn the_offset_is_the_fastest_samples_minus_the_wire() {
        let boot_ns = 12_300_000_000u64;
        let mut map = ClockMap::new(1_000_000_000, 600_000, 500_000_000, 100.0);
        let mut worst = 0i64;
        for k in 0..1000u64 {
            let stamp_us = 5_000_000 + k * 4000;
            let true_ns = boot_ns + stamp_us * 1000;
            let jitter = (k * 7919 % 2000) * 1000;
            let arrival = true_ns + 600_000 + jitter;
            let t = map.observe(stamp_us, arrival);
            assert!(t <= arrival);
            if k > 10 {
                worst = worst.max((t as i64 - true_ns as i64).abs());
            }
        }
        // After the first few samples, within the fastest sample's jitter.
        assert!(worst < 100_000, "worst error {worst} ns");
        assert_eq!(map.resets(), 0);
        assert!(map.is_known());
        let back = map.to_px4_us(map.map(6_000_000));
        assert_eq!(back, 6_000_000);
    }

    #[test]
    fn old_samples_map_to_their_old_time_and_a_reboot_restarts_the_map() {
        let mut map = ClockMap::new(1_000_000_000, 0, 100_000_000, 100.0);
        map.observe(10_000_000, 50_000_000_000);
        assert!(!map.is_known());
        map.observe(10_004_000, 50_004_000_000);
        // A sample stamped 5 s ago is old, and does not move the map; nor
        // does a burst of them whose stamps do not run like a clock.
        let t = map.observe(5_008_000, 50_008_000_000);
        assert_eq!(t, 45_008_000_000);
        for k in 0..100 {
            map.observe(5_008_001 + k, 50_008_000_000 + k * 200_000);
        }
        assert_eq!(map.resets(), 0);
        // PX4 reboots: its clock starts near zero again, 2 s later; after
        // STEP_SAMPLES samples that agree, the map follows.
        for k in 0..u64::from(STEP_SAMPLES) {
            let t = map.observe(1_000 + k * 4000, 52_000_000_000 + k * 4_000_000);
            assert_eq!(map.resets(), u64::from(k + 1 == u64::from(STEP_SAMPLES)));
            if k + 1 == u64::from(STEP_SAMPLES) {
                assert_eq!(t, 52_000_000_000 + k * 4_000_000);
            }
        }
        // The new clock is learnt again from scratch.
        assert!(!map.is_known());
    }

    /// The driver starts with 16 samples queued (the last 64 ms at 250 Hz,
    /// taken in one burst): none of them, nor any sample before 100 ms of
    /// fresh ones, is given a time; after that every time is right.
    #[test]
    fn a_queued_burst_at_start_is_not_given_times() {
        let mut map = ClockMap::new(1_000_000_000, 0, 100_000_000, 100.0);
        let boot = 7_000_000_000u64;
        let taken = boot + 64_000_000;
        for k in 0..16u64 {
            map.observe(k * 4000, taken + k * 1000);
            assert!(!map.is_known(), "sample {k} of the burst");
        }
        let mut k = 16u64;
        while !map.is_known() {
            let stamp = k * 4000;
            map.observe(stamp, boot + stamp * 1000 + 100_000);
            k += 1;
        }
        assert!(k >= 16 + 25, "known after {} fresh samples", k - 16);
        // Right up to the fastest sample's 0.1 ms, which the floor (0 here)
        // would have to give.
        let t = map.observe(k * 4000, boot + k * 4_000_000 + 100_000);
        assert_eq!(t, boot + k * 4_000_000 + 100_000);
    }

    #[test]
    fn slow_drift_is_followed_through_the_window() {
        // PX4's clock runs 20 ppm slow.
        let mut map = ClockMap::new(1_000_000_000, 0, 500_000_000, 100.0);
        let mut err = 0i64;
        for k in 0..60_000u64 {
            let mono = 1_000_000_000 + k * 1_000_000;
            let stamp_us = (k as f64 * 1000.0 * (1.0 - 20e-6)) as u64;
            let arrival = mono + 100_000 + (k % 5) * 50_000;
            let t = map.observe(stamp_us, arrival);
            err = (t as i64 - mono as i64).abs();
        }
        // 1 s of window at 20 ppm: 20 µs, plus the wire's 0.1 ms floor.
        assert!(err < 150_000, "error after a minute {err} ns");
    }
    /// PX4's clock runs 20 ppm fast: every new sample is the fastest, and
    /// the offset falls with it, at once.
    #[test]
    fn a_fast_clock_is_followed_sample_by_sample() {
        let mut map = ClockMap::new(10_000_000_000, 0, 500_000_000, 100.0);
        let mut err = 0i64;
        for k in 0..60_000u64 {
            let mono = 1_000_000_000 + k * 1_000_000;
            let stamp_us = (k as f64 * 1000.0 * (1.0 + 20e-6)) as u64;
            let arrival = mono + 100_000 + (k % 5) * 50_000;
            let t = map.observe(stamp_us, arrival);
            assert!(t <= arrival);
            err = (t as i64 - mono as i64).abs();
        }
        assert!(err < 150_000, "error after a minute {err} ns");
    }

    /// The link's floor is 0.1 ms for 3 s, 0.4 ms for 20 s (a loaded
    /// companion), then 0.1 ms again; samples at 250 Hz on a clock with
    /// PX4's rate. The sample intervals stay PX4's within the slew while the
    /// bound rises; the one step is down, when a faster sample proves it.
    #[test]
    fn a_slower_link_moves_sample_times_slowly_and_a_faster_one_at_once() {
        let slew_ppm = 100.0;
        let mut map = ClockMap::new(10_000_000_000, 0, 100_000_000, slew_ppm);
        let boot = 3_000_000_000u64;
        let (mut last, mut steps_down, mut worst_up) = (None::<(u64, u64)>, Vec::new(), 0i64);
        let mut err_at_end_of_slow = 0i64;
        for k in 0..6_500u64 {
            let stamp_us = 1_000_000 + k * 4000;
            let true_ns = boot + stamp_us * 1000;
            let s = k as f64 * 0.004;
            let floor = if (3.0..23.0).contains(&s) {
                400_000
            } else {
                100_000
            };
            let arrival = true_ns + floor + (k * 7919 % 50) * 1000;
            let t = map.observe(stamp_us, arrival);
            assert!(t <= arrival, "sample {k} after its arrival");
            if !map.is_known() {
                continue;
            }
            if let Some((t0, s0)) = last {
                let dev = (t - t0) as i64 - ((stamp_us - s0) * 1000) as i64;
                let room = ((stamp_us - s0) as f64 * 1e3 * slew_ppm * 1e-6) as i64 + 1;
                if dev < 0 {
                    steps_down.push((k, dev));
                }
                worst_up = worst_up.max(dev);
                assert!(
                    dev <= room,
                    "sample {k}: interval {dev} ns longer than PX4's"
                );
            }
            last = Some((t, stamp_us));
            if k == 5_749 {
                err_at_end_of_slow = t as i64 - true_ns as i64;
            }
        }
        // The bound rose 10 s into the slow link (when its last fast
        // sample left the window), and the map followed within 3 s.
        assert!(worst_up > 0);
        assert!(
            (400_000..450_000).contains(&err_at_end_of_slow),
            "{err_at_end_of_slow} ns late at the slow link's end"
        );
        // Down: steps of the fastest samples while learning the floor's
        // jitter, and the one of ~0.3 ms when the link is fast again.
        let big: Vec<_> = steps_down.iter().filter(|(_, d)| *d < -100_000).collect();
        assert_eq!(big.len(), 1, "{steps_down:?}");
        assert_eq!(big[0].0, 5_750);
    }
}
