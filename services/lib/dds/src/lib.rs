//! The set's DDS side, apart from what it carries: one participant
//! ([`Participant`]) on a domain, restricted to named interfaces if asked,
//! with readers and writers of raw XCDR1 bodies by topic and type name (the
//! message types and their encoding belong to their users, e.g.
//! `rollo-px4`), and one descriptor ([`Participant::wait_fd`]) that is
//! readable when any reader has data or any endpoint's matching changed,
//! for a `poll(2)` beside the set's own descriptors: no thread spins and
//! nothing is looked at on a timer. Each endpoint counts the peers matched
//! to it ([`Reader::matched`], [`Writer::matched`]).
//!
//! RustDDS (pure Rust; interoperability tested by its authors with Fast
//! DDS, Cyclone DDS, Connext and OpenDDS) does the RTPS.

use std::net::IpAddr;
use std::os::fd::{AsRawFd, BorrowedFd};

use bytes::Bytes;
use mio::{Events, Interest, Poll, Token};
use rustdds::dds::adapters::no_key::{
    Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter,
};
use rustdds::dds::statusevents::{DataReaderStatus, DataWriterStatus, StatusEvented};
use rustdds::policy::{Durability, History, Reliability};
use rustdds::{
    DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, TopicKind,
};
use thiserror::Error;

/// What went wrong on the DDS side.
#[derive(Debug, Error)]
pub enum DdsError {
    /// Creating the participant or an entity failed.
    #[error("DDS: creating {what}: {detail}")]
    Create {
        /// What was being created.
        what: String,
        /// RustDDS's error.
        detail: String,
    },
    /// A write failed.
    #[error("DDS: writing {topic}: {detail}")]
    Write {
        /// The topic.
        topic: String,
        /// RustDDS's error.
        detail: String,
    },
    /// Waiting failed.
    #[error("DDS: waiting: {0}")]
    Wait(#[from] std::io::Error),
}

/// A reader's or writer's QoS in the terms that matter here.
pub use rollo_cdr::Qos;

/// `qos` as RustDDS's policies.
fn policies(qos: Qos) -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(if qos.reliable {
            Reliability::Reliable {
                max_blocking_time: rustdds::Duration::from_millis(100),
            }
        } else {
            Reliability::BestEffort
        })
        .durability(if qos.transient_local {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        })
        .history(History::KeepLast {
            depth: qos.depth.max(1) as i32,
        })
        .build()
}

/// A sample's body as it came: the bytes after the encapsulation header
/// and whether they are little-endian XCDR1 (anything else is its user's
/// to refuse).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Body {
    /// True for `CDR_LE`; false for `CDR_BE`.
    pub little_endian: bool,
    /// The body.
    pub bytes: Vec<u8>,
}

/// Hands bodies through unchanged.
#[derive(Debug, Clone, Copy)]
pub struct Raw;

/// The decoder of [`Raw`].
#[derive(Debug, Clone, Copy)]
pub struct RawDecoder;

/// Never: a raw body always decodes.
#[derive(Debug, Error)]
#[error("never")]
pub struct Never;

impl<'de> Decode<'de, Body> for RawDecoder {
    type Error = Never;
    fn decode_bytes(
        self,
        input: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<Body, Never> {
        Ok(Body {
            little_endian: encoding == RepresentationIdentifier::CDR_LE,
            bytes: input.to_vec(),
        })
    }
}

impl DeserializerAdapter<Body> for Raw {
    type Error = Never;
    type Decoded = Body;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[
            RepresentationIdentifier::CDR_LE,
            RepresentationIdentifier::CDR_BE,
        ]
    }
    fn transform_decoded(decoded: Body) -> Body {
        decoded
    }
}

impl DefaultDecoder<Body> for Raw {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl SerializerAdapter<Vec<u8>> for Raw {
    type Error = Never;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &Vec<u8>) -> Result<Bytes, Never> {
        Ok(Bytes::copy_from_slice(value))
    }
}

/// A reader of one topic's raw bodies.
pub struct Reader {
    topic: String,
    inner: rustdds::no_key::DataReader<Body, Raw>,
    matched: usize,
}

impl Reader {
    /// How many writers are matched to it now (discovery's count, its
    /// status events taken without blocking).
    pub fn matched(&mut self) -> usize {
        while let Some(s) = self.inner.try_recv_status() {
            if let DataReaderStatus::SubscriptionMatched { current, .. } = s {
                self.matched = usize::try_from(current.count()).unwrap_or(0);
            }
        }
        self.matched
    }

    /// The next sample, if any.
    pub fn take(&mut self) -> Option<Body> {
        match self.inner.take_next_sample() {
            Ok(Some(s)) => Some(s.into_value()),
            Ok(None) | Err(_) => None,
        }
    }

    /// The topic's name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A writer of one topic's raw bodies (XCDR1 little-endian).
pub struct Writer {
    topic: String,
    inner: rustdds::no_key::DataWriter<Vec<u8>, Raw>,
    matched: usize,
}

impl Writer {
    /// How many readers are matched to it now (discovery's count, its
    /// status events taken without blocking).
    pub fn matched(&mut self) -> usize {
        while let Some(s) = self.inner.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = s {
                self.matched = usize::try_from(current.count()).unwrap_or(0);
            }
        }
        self.matched
    }

    /// Writes one body.
    pub fn write(&self, body: Vec<u8>) -> Result<(), DdsError> {
        self.inner.write(body, None).map_err(|e| DdsError::Write {
            topic: self.topic.clone(),
            detail: format!("{e:?}"),
        })
    }

    /// The topic's name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// One DDS participant of the set.
pub struct Participant {
    dp: DomainParticipant,
    publisher: rustdds::Publisher,
    subscriber: rustdds::Subscriber,
    poll: Poll,
    events: Events,
    /// Tokens given out to registered sources.
    tokens: usize,
}

fn create<T, E: std::fmt::Debug>(what: &str, r: Result<T, E>) -> Result<T, DdsError> {
    r.map_err(|e| DdsError::Create {
        what: what.to_string(),
        detail: format!("{e:?}"),
    })
}

impl Participant {
    /// A participant on `domain`; with `interfaces` non-empty, only those
    /// local addresses are used for multicast and advertised in discovery.
    pub fn new(domain: u16, interfaces: &[IpAddr]) -> Result<Self, DdsError> {
        let mut b = DomainParticipantBuilder::new(domain);
        if !interfaces.is_empty() {
            b = b.with_only_networks(interfaces.iter().copied());
        }
        let dp = create("the participant", b.build())?;
        let qos = QosPolicyBuilder::new().build();
        Ok(Self {
            publisher: create("a publisher", dp.create_publisher(&qos))?,
            subscriber: create("a subscriber", dp.create_subscriber(&qos))?,
            dp,
            poll: Poll::new()?,
            events: Events::with_capacity(16),
            tokens: 0,
        })
    }

    /// The topic `topic` of type `type_name`, and `qos` as RustDDS's policies.
    fn topic(
        &self,
        topic: &str,
        type_name: &str,
        qos: Qos,
    ) -> Result<(rustdds::Topic, QosPolicies), DdsError> {
        let q = policies(qos);
        let t = create(
            topic,
            self.dp
                .create_topic(topic.into(), type_name.into(), &q, TopicKind::NoKey),
        )?;
        Ok((t, q))
    }

    /// A reader of `topic` of type `type_name`; its data and its matching
    /// make [`Self::wait_fd`] readable.
    pub fn reader(&mut self, topic: &str, type_name: &str, qos: Qos) -> Result<Reader, DdsError> {
        let (t, q) = self.topic(topic, type_name, qos)?;
        let mut inner = create(
            topic,
            self.subscriber
                .create_datareader_no_key::<Body, Raw>(&t, Some(q)),
        )?;
        let data = self.token();
        self.poll
            .registry()
            .register(&mut inner, data, Interest::READABLE)?;
        let status = self.token();
        self.poll
            .registry()
            .register(inner.as_status_source_mio1(), status, Interest::READABLE)?;
        Ok(Reader {
            topic: topic.into(),
            inner,
            matched: 0,
        })
    }

    /// A writer of `topic` of type `type_name`; its matching makes
    /// [`Self::wait_fd`] readable.
    pub fn writer(&mut self, topic: &str, type_name: &str, qos: Qos) -> Result<Writer, DdsError> {
        let (t, q) = self.topic(topic, type_name, qos)?;
        let mut inner = create(
            topic,
            self.publisher
                .create_datawriter_no_key::<Vec<u8>, Raw>(&t, Some(q)),
        )?;
        let status = self.token();
        self.poll
            .registry()
            .register(inner.as_status_source_mio1(), status, Interest::READABLE)?;
        Ok(Writer {
            topic: topic.into(),
            inner,
            matched: 0,
        })
    }

    fn token(&mut self) -> Token {
        self.tokens += 1;
        Token(self.tokens - 1)
    }

    /// The descriptor that is readable when a reader may have data (an
    /// epoll set): poll it with the set's own, then [`Self::clear`] and
    /// take from every reader until empty.
    pub fn wait_fd(&self) -> BorrowedFd<'_> {
        // SAFETY: the Poll owns this descriptor and lives as long as `self`.
        #[allow(unsafe_code)]
        unsafe {
            BorrowedFd::borrow_raw(self.poll.as_raw_fd())
        }
    }

    /// Takes the readiness events without blocking (the readers are then
    /// drained by their owner).
    pub fn clear(&mut self) -> Result<(), DdsError> {
        self.poll
            .poll(&mut self.events, Some(std::time::Duration::ZERO))?;
        Ok(())
    }
}
