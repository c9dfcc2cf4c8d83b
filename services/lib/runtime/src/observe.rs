//! The one observer tap: how every observer of the set (the recorder, the
//! Foxglove live view, the Zenoh gateway, the ROS 2 bridge) takes the
//! chain's traffic.
//!
//! A [`Tap`] subscribes to topics of the table
//! ([`rollo_interfaces::topic_types`]) with the recorder's 256-sample
//! buffers, so the chain never waits on an observer. [`Tap::drain`] takes
//! what each service holds and hands each sample to the observer as its
//! CDR bytes with its topic, type and header:
//!
//! - gaps in a publisher's sequence numbers are counted as missed, with
//!   [`Sequences`] keyed by the publisher's id (`origin`), never waited for;
//! - a topic at [`Rate::Every`] hands on every sample in order; one at
//!   [`Rate::AtMost`] keeps each publisher's newest sample and hands it on
//!   when that publisher's [`Decimator`] is due (the replaced ones are
//!   counted as decimated).

use iceoryx2::prelude::ZeroCopySend;
use rollo_interfaces::schema::{Message, header_of, to_cdr};
use rollo_interfaces::validate::Sequences;
use rollo_interfaces::{Header, topic_types, with_topic_type};
use rollo_relay::Decimator;
use thiserror::Error;

use crate::ipc::{SetNode, Sub, origin};

/// Why a tap could not be opened or drained.
#[derive(Debug, Error)]
pub enum ObserveError {
    /// The topic is not a pub-sub topic of the table.
    #[error("`{0}` is not a topic of the set (known: {known})", known = topic_types::PUBSUB.join(", "))]
    UnknownTopic(String),
    /// iceoryx2 refused the subscriber.
    #[error("subscribing to `{topic}`: {detail}")]
    Subscribe {
        /// The topic.
        topic: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// Receiving failed.
    #[error("receiving `{topic}`: {detail}")]
    Receive {
        /// The topic.
        topic: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// The message type is not laid out as CDR (never for the set's types).
    #[error("`{0}`: the message is not laid out as CDR")]
    NotCdr(&'static str),
}

/// How many samples a topic's observer is handed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rate {
    /// Every sample, in order (the recorder).
    Every,
    /// At most this many per second and publisher (Hz), the newest each time.
    AtMost(f64),
}

/// One sample as the observer is handed it.
#[derive(Debug, Clone, Copy)]
pub struct Observed<'a> {
    /// The topic's index in the tap (the order of [`Tap::subscribe`]).
    pub index: usize,
    /// The topic.
    pub topic: &'static str,
    /// Its versioned type name.
    pub type_name: &'static str,
    /// The publisher's id (iceoryx2's, as a number).
    pub publisher: u128,
    /// The message's header (sequence number, publish and origin times in
    /// ns CLOCK_MONOTONIC).
    pub header: Header,
    /// The message as CDR: the 4-byte little-endian header, then the bytes
    /// of the struct ([`rollo_interfaces::schema::from_cdr`] reads it back).
    pub cdr: &'a [u8],
}

/// What a tap did with one topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct TapCounts {
    /// Samples taken from the service.
    pub received: u64,
    /// Samples handed to the observer.
    pub delivered: u64,
    /// Samples replaced by a newer one of the same publisher before they were due.
    pub decimated: u64,
    /// Samples the publishers' sequence numbers say were never received.
    pub missed: u64,
}

/// One sample taken from a service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Taken {
    /// The publisher's id.
    pub publisher: u128,
    /// The message as CDR.
    pub cdr: Vec<u8>,
}

/// Where a tap's samples come from: an iceoryx2 subscriber in the set, or
/// a scripted one in tests.
pub trait Source {
    /// The next sample the service holds, if any, without waiting.
    fn take(&mut self) -> Result<Option<Taken>, ObserveError>;
}

struct Subscribed<T: Message + ZeroCopySend + std::fmt::Debug> {
    topic: &'static str,
    sub: Sub<T>,
}

impl<T: Message + ZeroCopySend + std::fmt::Debug> Source for Subscribed<T> {
    fn take(&mut self) -> Result<Option<Taken>, ObserveError> {
        let Some(s) = self.sub.receive().map_err(|e| ObserveError::Receive {
            topic: self.topic,
            detail: format!("{e:?}"),
        })?
        else {
            return Ok(None);
        };
        let publisher = origin(&s);
        let m = *s;
        drop(s);
        let cdr = to_cdr(&m).ok_or(ObserveError::NotCdr(self.topic))?;
        Ok(Some(Taken { publisher, cdr }))
    }
}

struct Stream {
    topic: &'static str,
    type_name: &'static str,
    source: Box<dyn Source>,
    rate: Rate,
    sequences: Sequences,
    /// At [`Rate::AtMost`]: per publisher, its decimator and its newest
    /// sample not yet handed on.
    pending: Vec<(u128, Decimator, Option<Vec<u8>>)>,
    counts: TapCounts,
}

/// The observer's subscriptions (see the module's doc).
#[derive(Default)]
pub struct Tap {
    streams: Vec<Stream>,
}

/// The topic of the table that `topic` names, as the table's `'static` name.
fn known(topic: &str) -> Result<&'static str, ObserveError> {
    topic_types::PUBSUB
        .iter()
        .find(|t| **t == topic)
        .copied()
        .ok_or_else(|| ObserveError::UnknownTopic(topic.to_string()))
}

impl Tap {
    /// A tap of nothing yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Subscribes to `topic` of the set under `node`'s prefix, at `rate`.
    pub fn subscribe(
        &mut self,
        node: &SetNode,
        topic: &str,
        rate: Rate,
    ) -> Result<(), ObserveError> {
        let topic = known(topic)?;
        macro_rules! open {
            ($t:ty) => {
                Box::new(Subscribed::<$t> {
                    topic,
                    sub: node.recording_subscriber::<$t>(topic).map_err(|e| {
                        ObserveError::Subscribe {
                            topic,
                            detail: format!("{e:#}"),
                        }
                    })?,
                }) as Box<dyn Source>
            };
        }
        let source = with_topic_type!(topic, open, unreachable!("a topic of the table"));
        self.add(topic, source, rate)
    }

    /// Adds `topic` taken from `source` (a test's scripted service).
    pub fn add(
        &mut self,
        topic: &str,
        source: Box<dyn Source>,
        rate: Rate,
    ) -> Result<(), ObserveError> {
        let topic = known(topic)?;
        self.streams.push(Stream {
            topic,
            type_name: topic_types::type_name(topic).expect("a topic of the table"),
            source,
            rate,
            sequences: Sequences::default(),
            pending: Vec::new(),
            counts: TapCounts::default(),
        });
        Ok(())
    }

    /// Takes what every service holds and hands `observe` what is due at
    /// `now_ns` (ns CLOCK_MONOTONIC), topic by topic in the order
    /// subscribed. An error of `observe` ends the drain and is returned.
    pub fn drain<E: From<ObserveError>>(
        &mut self,
        now_ns: u64,
        mut observe: impl FnMut(Observed<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        for (index, s) in self.streams.iter_mut().enumerate() {
            fn hand<'a>(index: usize, s: &Stream, publisher: u128, cdr: &'a [u8]) -> Observed<'a> {
                Observed {
                    index,
                    topic: s.topic,
                    type_name: s.type_name,
                    publisher,
                    header: header_of(cdr).unwrap_or_default(),
                    cdr,
                }
            }
            while let Some(t) = s.source.take()? {
                s.counts.received += 1;
                let seq = header_of(&t.cdr).map_or(0, |h| h.seq);
                // A number 0 or not above the last is no gap: counted nowhere.
                if let Ok(skipped) = s.sequences.check(t.publisher, seq) {
                    s.counts.missed += skipped;
                }
                match s.rate {
                    Rate::Every => {
                        s.counts.delivered += 1;
                        observe(hand(index, s, t.publisher, &t.cdr))?;
                    }
                    Rate::AtMost(hz) => {
                        let slot = match s.pending.iter().position(|p| p.0 == t.publisher) {
                            Some(i) => i,
                            None => {
                                s.pending.push((t.publisher, Decimator::new(hz), None));
                                s.pending.len() - 1
                            }
                        };
                        if s.pending[slot].2.replace(t.cdr).is_some() {
                            s.counts.decimated += 1;
                        }
                    }
                }
            }
            for i in 0..s.pending.len() {
                let (publisher, d, newest) = &mut s.pending[i];
                if newest.is_some() && d.offer(now_ns) {
                    let (publisher, cdr) = (*publisher, newest.take().expect("checked"));
                    s.counts.delivered += 1;
                    observe(hand(index, s, publisher, &cdr))?;
                }
            }
        }
        Ok(())
    }

    /// Each topic's counts, in the order subscribed.
    pub fn counts(&self) -> impl Iterator<Item = (&'static str, TapCounts)> + '_ {
        self.streams.iter().map(|s| (s.topic, s.counts))
    }

    /// The topics, in the order subscribed, with their type names.
    pub fn topics(&self) -> impl Iterator<Item = (&'static str, &'static str)> + '_ {
        self.streams.iter().map(|s| (s.topic, s.type_name))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_interfaces::{ImuSample, StateEstimate, topics};
    use std::collections::VecDeque;
    use std::sync::{Arc, Mutex};

    /// A service whose samples a test puts in.
    #[derive(Clone, Default)]
    struct Script(Arc<Mutex<VecDeque<Taken>>>);

    impl Script {
        fn put(&self, publisher: u128, seq: u64) {
            let m = ImuSample {
                header: Header::new(seq, 1000 + seq, 900 + seq),
                sample_time_s: seq as f64,
                ..ImuSample::default()
            };
            self.0.lock().unwrap().push_back(Taken {
                publisher,
                cdr: to_cdr(&m).unwrap(),
            });
        }
    }

    impl Source for Script {
        fn take(&mut self) -> Result<Option<Taken>, ObserveError> {
            Ok(self.0.lock().unwrap().pop_front())
        }
    }

    fn seqs(tap: &mut Tap, now: u64) -> Vec<(u128, u64)> {
        let mut got = Vec::new();
        tap.drain::<ObserveError>(now, |o| {
            assert_eq!(o.topic, topics::IMU);
            assert_eq!(o.type_name, "rollo.ImuSample.v1");
            let m: ImuSample = rollo_interfaces::schema::from_cdr(o.cdr).unwrap();
            assert_eq!(m.header, o.header);
            got.push((o.publisher, o.header.seq));
            Ok(())
        })
        .unwrap();
        got
    }

    #[test]
    fn every_sample_is_handed_on_in_order_and_gaps_are_counted_per_publisher() {
        let s = Script::default();
        let mut tap = Tap::new();
        tap.add(topics::IMU, Box::new(s.clone()), Rate::Every)
            .unwrap();
        for (p, q) in [(1, 1), (2, 1), (1, 2), (1, 5), (2, 2), (2, 4)] {
            s.put(p, q);
        }
        assert_eq!(
            seqs(&mut tap, 0),
            [(1, 1), (2, 1), (1, 2), (1, 5), (2, 2), (2, 4)]
        );
        let c = tap.counts().next().unwrap().1;
        // Publisher 1 skipped 3 and 4, publisher 2 skipped 3: one counting
        // per publisher, not one sequence across them.
        assert_eq!(
            c,
            TapCounts {
                received: 6,
                delivered: 6,
                decimated: 0,
                missed: 3
            }
        );
    }

    #[test]
    fn at_most_a_rate_each_publishers_newest_is_handed_on_when_due() {
        let s = Script::default();
        let mut tap = Tap::new();
        // 100 Hz: one sample per publisher each 10 ms.
        tap.add(topics::IMU, Box::new(s.clone()), Rate::AtMost(100.0))
            .unwrap();
        for q in 1..=4 {
            s.put(7, q);
        }
        s.put(8, 1);
        assert_eq!(seqs(&mut tap, 0), [(7, 4), (8, 1)]);
        // 5 ms later: not due; the newest waits and replaces nothing yet.
        s.put(7, 5);
        assert_eq!(seqs(&mut tap, 5_000_000), []);
        s.put(7, 6);
        assert_eq!(seqs(&mut tap, 10_000_000), [(7, 6)]);
        assert_eq!(seqs(&mut tap, 20_000_000), []);
        let c = tap.counts().next().unwrap().1;
        assert_eq!(
            c,
            TapCounts {
                received: 7,
                delivered: 3,
                decimated: 4,
                missed: 0
            }
        );
    }

    #[test]
    fn a_repeated_or_restarted_number_is_no_gap() {
        let s = Script::default();
        let mut tap = Tap::new();
        tap.add(topics::IMU, Box::new(s.clone()), Rate::Every)
            .unwrap();
        for q in [1, 2, 2, 1, 3] {
            s.put(3, q);
        }
        assert_eq!(seqs(&mut tap, 0).len(), 5);
        assert_eq!(tap.counts().next().unwrap().1.missed, 0);
    }

    #[test]
    fn an_unknown_topic_is_refused_by_name_and_the_type_comes_from_the_table() {
        let mut tap = Tap::new();
        let e = tap
            .add("state/estimat", Box::new(Script::default()), Rate::Every)
            .unwrap_err();
        assert!(matches!(&e, ObserveError::UnknownTopic(t) if t == "state/estimat"));
        assert!(e.to_string().contains("state/estimate"), "{e}");
        tap.add(topics::ESTIMATE, Box::new(Script::default()), Rate::Every)
            .unwrap();
        assert_eq!(
            tap.topics().collect::<Vec<_>>(),
            [(topics::ESTIMATE, StateEstimate::TYPE_NAME)]
        );
    }

    #[test]
    fn an_observers_error_ends_the_drain_and_is_returned() {
        let s = Script::default();
        let mut tap = Tap::new();
        tap.add(topics::IMU, Box::new(s.clone()), Rate::Every)
            .unwrap();
        s.put(1, 1);
        s.put(1, 2);
        let mut n = 0;
        let r: Result<(), String> = tap.drain(0, |_| {
            n += 1;
            Err("full".to_string())
        });
        assert_eq!((r, n), (Err("full".into()), 1));
    }

    impl From<ObserveError> for String {
        fn from(e: ObserveError) -> Self {
            e.to_string()
        }
    }
}
