//! ROS time and the set's clock, in one place.
//!
//! The set stamps with CLOCK_MONOTONIC (ns since boot); ROS 2 stamps with
//! ROS time, which without `use_sim_time` is the system clock
//! (CLOCK_REALTIME, ns since 1970). A [`RosClock`] holds their offset,
//! taken once when the bridge starts: a stamp is a sample's own monotonic
//! time plus that offset, so stamps keep the set's spacing exactly even
//! when NTP later steps the system clock (the bridge's stamps then differ
//! from `ros2`'s clock by the step, until it restarts).

use crate::msgs::Time;

/// CLOCK_MONOTONIC ↔ ROS time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RosClock {
    /// ROS time − monotonic time (ns).
    offset_ns: i128,
}

impl RosClock {
    /// The clock with ROS time − monotonic time `offset_ns` (ns).
    pub fn with_offset(offset_ns: i128) -> Self {
        Self { offset_ns }
    }

    /// The offset from a reading of the system clock `real_ns` (ns since
    /// 1970) taken between two monotonic reads `before_ns` and `after_ns`,
    /// against their middle.
    pub fn from_readings(before_ns: u64, real_ns: u64, after_ns: u64) -> Self {
        Self::with_offset(real_ns as i128 - (before_ns as i128 + after_ns as i128) / 2)
    }

    /// ROS time − monotonic time (ns).
    pub fn offset_ns(&self) -> i128 {
        self.offset_ns
    }

    /// The ROS stamp of monotonic time `mono_ns` (ns).
    pub fn stamp(&self, mono_ns: u64) -> Time {
        let t = (mono_ns as i128 + self.offset_ns).max(0);
        Time {
            sec: i32::try_from(t / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (t % 1_000_000_000) as u32,
        }
    }

    /// The monotonic time (ns) of ROS stamp `t`; `None` for a stamp before
    /// boot or with `nanosec` ≥ 10⁹.
    pub fn monotonic(&self, t: &Time) -> Option<u64> {
        if t.nanosec >= 1_000_000_000 {
            return None;
        }
        let ros = t.sec as i128 * 1_000_000_000 + t.nanosec as i128;
        u64::try_from(ros - self.offset_ns).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stamp_is_the_sample_time_plus_the_offset_and_maps_back() {
        // Booted 1.5 s ago at ROS time 1 700 000 000 s.
        let c = RosClock::from_readings(1_000, 1_700_000_001_500_001_000, 1_000);
        let t = c.stamp(1_000);
        assert_eq!((t.sec, t.nanosec), (1_700_000_001, 500_001_000));
        assert_eq!(c.monotonic(&t), Some(1_000));
        assert_eq!(c.monotonic(&c.stamp(123_456_789)), Some(123_456_789));
        // Before boot, or a malformed nanosec: no monotonic time.
        assert_eq!(c.monotonic(&Time { sec: 0, nanosec: 0 }), None);
        let bad = Time {
            sec: t.sec,
            nanosec: 1_000_000_000,
        };
        assert_eq!(c.monotonic(&bad), None);
    }
}
