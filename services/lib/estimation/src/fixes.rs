//! Which pose fix goes with which IMU sample.
//!
//! A fix is either a sample's own (same origin time: the plant's, or a
//! synchronous positioning driver's) or asynchronous (another computer's
//! through the gateway, a slow GNSS or motion-capture source). The filter
//! takes at most one fix per update, so a sample that has its own fix
//! leaves the asynchronous ones waiting for the next sample; an
//! asynchronous fix goes with the first sample after its arrival, only
//! while that is within [`ASYNC_FIX_WINDOW_NS`], and the filter compares it
//! with its estimate of the fix's own instant ([`crate::history`]).
//!
//! Every fix admitted ends in exactly one count of [`FixCounts`] (or is
//! still queued): fused, superseded by a newer one, expired, evicted
//! from a full queue, orphaned with a sample the filter did not take, or
//! too old by its own time when its sample came.

/// How long after its time a fix that is not a sample's own may still be
/// fused (ns).
pub const ASYNC_FIX_WINDOW_NS: u64 = 100_000_000;

/// What became of the fixes taken in by a [`FixQueue`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FixCounts {
    /// Fixes fused with their own sample (same origin time).
    pub own_fused: u64,
    /// Asynchronous fixes fused with the first sample after them.
    pub async_fused: u64,
    /// Fixes never fused because a newer one was fused first.
    pub superseded: u64,
    /// Fixes never fused because no sample came within
    /// [`ASYNC_FIX_WINDOW_NS`] after them.
    pub expired: u64,
    /// Fixes dropped unfused because the queue was full.
    pub evicted: u64,
    /// Fixes dropped with their own sample, which the filter did not take
    /// (a refused IMU sample).
    pub orphaned: u64,
    /// Asynchronous fixes that arrived in time but were taken too long
    /// before the sample (by their own sample time: a remote source or
    /// link lagging), with the older ones they would have superseded.
    pub too_old: u64,
}

/// The pose fixes not yet fused, in arrival order, at most `capacity`.
#[derive(Clone, Debug)]
pub struct FixQueue<T> {
    queued: Vec<(u64, T)>,
    capacity: usize,
    counts: FixCounts,
}

impl<T: Copy> FixQueue<T> {
    /// An empty queue of at most `capacity` fixes (at least 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            queued: Vec::with_capacity(capacity),
            capacity,
            counts: FixCounts::default(),
        }
    }

    /// Takes in a fix taken at `origin_ns`; when the queue is full the
    /// oldest queued fix is dropped, counted as evicted.
    pub fn push(&mut self, origin_ns: u64, fix: T) {
        if self.queued.len() == self.capacity {
            self.queued.remove(0);
            self.counts.evicted += 1;
        }
        self.queued.push((origin_ns, fix));
    }

    /// The fix to fuse with the sample taken at `origin_ns`, taken out of
    /// the queue: the sample's own, else the newest taken at or before the
    /// sample within [`ASYNC_FIX_WINDOW_NS`]. Asynchronous fixes older than
    /// the one returned leave the queue as superseded, those older than
    /// the window as expired; fixes from after the sample stay.
    pub fn take_for(&mut self, origin_ns: u64) -> Option<T> {
        self.take_fresh_for(origin_ns, |_| true)
    }

    /// [`Self::take_for`], where an asynchronous fix that is not `fresh`
    /// (taken too long before the sample, by its own time) is dropped
    /// with the older ones, counted as too old.
    pub fn take_fresh_for(&mut self, origin_ns: u64, fresh: impl Fn(&T) -> bool) -> Option<T> {
        self.expire(origin_ns);
        if let Some(i) = self.queued.iter().rposition(|(o, _)| *o == origin_ns) {
            self.counts.own_fused += 1;
            return Some(self.queued.remove(i).1);
        }
        let i = self.queued.iter().rposition(|(o, _)| *o <= origin_ns)?;
        let fix = self.queued.remove(i).1;
        let before = self.queued.len();
        self.queued.retain(|(o, _)| *o > origin_ns);
        let older = (before - self.queued.len()) as u64;
        if !fresh(&fix) {
            self.counts.too_old += 1 + older;
            return None;
        }
        self.counts.superseded += older;
        self.counts.async_fused += 1;
        Some(fix)
    }

    /// Drops the own fix of the sample taken at `origin_ns`, which the
    /// filter will not take (counted as orphaned); asynchronous fixes wait
    /// for the next sample.
    pub fn drop_for(&mut self, origin_ns: u64) {
        let before = self.queued.len();
        self.queued.retain(|(o, _)| *o != origin_ns);
        self.counts.orphaned += (before - self.queued.len()) as u64;
    }

    /// Drops, counted as expired, the fixes too old for the sample taken
    /// at `origin_ns`.
    fn expire(&mut self, origin_ns: u64) {
        let before = self.queued.len();
        self.queued
            .retain(|(o, _)| *o > origin_ns || origin_ns - *o <= ASYNC_FIX_WINDOW_NS);
        self.counts.expired += (before - self.queued.len()) as u64;
    }

    /// How many fixes wait.
    pub fn len(&self) -> usize {
        self.queued.len()
    }

    /// Whether no fix waits.
    pub fn is_empty(&self) -> bool {
        self.queued.is_empty()
    }

    /// What became of the fixes so far.
    pub fn counts(&self) -> FixCounts {
        self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn queue(origins: &[u64]) -> FixQueue<u64> {
        let mut q = FixQueue::new(8);
        for &o in origins {
            q.push(o, o);
        }
        q
    }

    #[test]
    fn a_sample_s_own_fix_comes_first_and_leaves_the_asynchronous_one_waiting() {
        // The far computer's fix at 11 ms, the plant's own at 12 ms: the
        // sample at 12 ms fuses its own, the next sample the far one.
        let mut q = queue(&[11 * MS, 12 * MS]);
        assert_eq!(q.take_for(12 * MS), Some(12 * MS));
        assert_eq!(q.take_for(13 * MS), Some(11 * MS));
        assert_eq!(q.take_for(14 * MS), None, "fused once");
        let c = q.counts();
        assert_eq!((c.own_fused, c.async_fused, c.superseded), (1, 1, 0));
    }

    #[test]
    fn a_refused_sample_s_own_fix_is_orphaned_not_fused_late() {
        let mut q = queue(&[11 * MS, 12 * MS]);
        q.drop_for(12 * MS);
        assert_eq!(q.counts().orphaned, 1);
        assert_eq!(q.take_for(13 * MS), Some(11 * MS), "the far one waited");
        assert_eq!(q.counts().async_fused, 1);
    }

    #[test]
    fn the_newest_asynchronous_fix_wins_the_older_are_counted_superseded() {
        let mut q = queue(&[10 * MS, 12 * MS, 15 * MS]);
        assert_eq!(q.take_for(14 * MS), Some(12 * MS));
        assert_eq!(q.counts().superseded, 1);
        // The one from after the sample waited for its sample.
        assert_eq!(q.len(), 1);
        assert_eq!(q.take_for(16 * MS), Some(15 * MS));
        assert!(q.is_empty());
    }

    #[test]
    fn a_fix_older_than_the_window_expires_and_a_full_queue_evicts_the_oldest() {
        let mut q = queue(&[10 * MS]);
        assert_eq!(q.take_for(10 * MS + ASYNC_FIX_WINDOW_NS + 1), None);
        assert_eq!(q.counts().expired, 1);
        assert!(q.is_empty());
        // At the window's edge it is still fused.
        let mut q = queue(&[10 * MS]);
        assert_eq!(q.take_for(10 * MS + ASYNC_FIX_WINDOW_NS), Some(10 * MS));

        let mut q = FixQueue::new(2);
        for o in [1, 2, 3] {
            q.push(o * MS, o);
        }
        assert_eq!(q.counts().evicted, 1);
        assert_eq!(q.take_for(3 * MS), Some(3));
        assert_eq!(q.take_for(4 * MS), Some(2));
    }

    #[test]
    fn every_fix_taken_in_is_accounted_for() {
        // Fixes every 7 ms, samples every 5 ms with gaps, some own.
        let mut q = FixQueue::new(4);
        let mut pushed = 0u64;
        let mut t = 0;
        for k in 0..2000u64 {
            t += if k % 97 == 0 { 150 * MS } else { 5 * MS };
            if k % 3 == 0 {
                q.push(t, t);
                pushed += 1;
            }
            if k % 2 == 0 {
                q.push(t - 2 * MS, t);
                pushed += 1;
            }
            if k % 11 != 0 {
                // Some asynchronous fixes are too old by their own time.
                q.take_fresh_for(t, |v| k % 13 != 0 || *v == t);
            } else if k % 22 == 0 {
                q.drop_for(t);
            }
        }
        let c = q.counts();
        assert_eq!(
            c.own_fused
                + c.async_fused
                + c.superseded
                + c.expired
                + c.evicted
                + c.orphaned
                + c.too_old
                + q.len() as u64,
            pushed,
            "{c:?}"
        );
        assert!(c.own_fused > 0 && c.async_fused > 0 && c.superseded > 0);
        assert!(c.expired > 0 && c.orphaned > 0 && c.too_old > 0);
    }

    #[test]
    fn a_fix_too_old_by_its_own_time_is_dropped_with_the_older_ones() {
        // Two far fixes arrived in time; the newer was taken long before
        // the sample: neither is fused, both counted too old.
        let mut q = queue(&[11 * MS, 12 * MS]);
        assert_eq!(q.take_fresh_for(13 * MS, |v| *v != 12 * MS), None);
        assert_eq!(q.counts().too_old, 2);
        assert_eq!(q.counts().async_fused + q.counts().superseded, 0);
        assert!(q.is_empty());
        // A sample's own fix is its own instant's: never too old.
        let mut q = queue(&[13 * MS]);
        assert_eq!(q.take_fresh_for(13 * MS, |_| false), Some(13 * MS));
    }
}
