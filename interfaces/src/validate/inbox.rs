//! What a receiver keeps per input: its publishers' sequence numbers
//! ([`Sequences`]), its refusals by reason ([`Rejections`]), and the two
//! together as one admission ([`Inbox`]).

use super::Reject;

/// Refusals counted per reason, and sequence gaps (samples lost upstream,
/// counted but not refused: the newer sample is still good).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rejections {
    /// Count per reason, in the order of [`Reject::ALL`].
    pub counts: [u64; 7],
    /// Samples missing between consecutive sequence numbers (count).
    pub gaps: u64,
}

impl Rejections {
    /// Counts one refusal.
    pub fn record(&mut self, r: Reject) {
        self.counts[r.index()] += 1;
    }

    /// Refusals of reason `r`.
    pub fn of(&self, r: Reject) -> u64 {
        self.counts[r.index()]
    }

    /// All refusals.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// (name, count) of every reason, then `("sequence_gaps", gaps)`.
    pub fn named(&self) -> impl Iterator<Item = (&'static str, u64)> + '_ {
        Reject::ALL
            .iter()
            .map(|r| (r.name(), self.of(*r)))
            .chain(std::iter::once(("sequence_gaps", self.gaps)))
    }
}

/// Each publisher's last sequence number, keyed by the publisher's unique
/// id (iceoryx2's `UniquePublisherId`): a restarted publisher is a new
/// publisher and starts again at 1; within one publisher a number not above
/// the last is [`Reject::Repeated`], and a jump counts the numbers skipped
/// as gaps. Fixed size, no allocation: the least recently heard of eight
/// publishers is forgotten for a ninth.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sequences {
    slots: [(u128, u64, u64); 8],
    used: usize,
    clock: u64,
}

impl Sequences {
    /// Checks `sequence` from `publisher`; `Ok` with the number of samples
    /// skipped since this publisher's last (0 when consecutive or first).
    pub fn check(&mut self, publisher: u128, sequence: u64) -> Result<u64, Reject> {
        if sequence == 0 {
            return Err(Reject::Malformed);
        }
        self.clock += 1;
        if let Some(s) = self.slots[..self.used]
            .iter_mut()
            .find(|s| s.0 == publisher)
        {
            if sequence <= s.1 {
                return Err(Reject::Repeated);
            }
            let skipped = sequence - s.1 - 1;
            s.1 = sequence;
            s.2 = self.clock;
            return Ok(skipped);
        }
        let slot = if self.used < self.slots.len() {
            self.used += 1;
            self.used - 1
        } else {
            (0..self.slots.len())
                .min_by_key(|i| self.slots[*i].2)
                .expect("eight slots")
        };
        self.slots[slot] = (publisher, sequence, self.clock);
        Ok(0)
    }
}

/// One input of a receiver: its publishers' sequences and its refusals.
#[derive(Debug, Clone, Copy, Default)]
pub struct Inbox {
    /// Sequence numbers per publisher.
    pub sequences: Sequences,
    /// Refusals and gaps.
    pub rejections: Rejections,
}

impl Inbox {
    /// Whether to use a message numbered `sequence` from `publisher` whose
    /// content check gave `check`: the sequence is checked (and recorded)
    /// first, so a refused message still advances its publisher's number;
    /// a refusal is counted under its reason.
    pub fn admit(&mut self, publisher: u128, sequence: u64, check: Result<(), Reject>) -> bool {
        let verdict = self
            .sequences
            .check(publisher, sequence)
            .map(|skipped| self.rejections.gaps += skipped)
            .and(check);
        match verdict {
            Ok(()) => true,
            Err(r) => {
                self.rejections.record(r);
                false
            }
        }
    }

    /// Adds this input's counts to `counters` as `input.{name}.{reason}`.
    pub fn counters(&self, name: &str) -> impl Iterator<Item = (String, u64)> + '_ {
        let name = name.to_string();
        self.rejections
            .named()
            .map(move |(r, n)| (format!("input.{name}.{r}"), n))
    }
}
