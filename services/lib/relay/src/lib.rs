//! What the gateway decides, apart from Zenoh and iceoryx2: where each
//! service goes in the Zenoh key space ([`KeySpace`]), how often an
//! outbound service is sent ([`Decimator`]), what happens when the link is
//! slower than the set ([`SendQueue`]: the newest samples are dropped and
//! counted, the sampler never waits), what an inbound message must pass
//! before it enters the set ([`Inbound`]: the contract's checks, then this
//! computer's clock and sequence), who may connect ([`parse_credentials`])
//! and the Zenoh configuration that says all that ([`zenoh_config`]).
//!
//! Plain types on plain values; the gateway process turns Zenoh samples
//! and iceoryx2 messages into these calls.
//!
//! ```
//! use rollo_relay::KeySpace;
//! let k = KeySpace::new("rover1");
//! assert_eq!(k.topic("state/estimate"), "rollo/rover1/state/estimate");
//! assert_eq!(k.inbound("control/path"), "rollo/rover1/in/control/path");
//! assert_eq!(k.schema("rollo.StateEstimate.v2"), "rollo/rover1/@schema/rollo.StateEstimate.v2");
//! ```

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex};

use rollo_interfaces::Header;
use rollo_interfaces::validate::Reject;

/// The Zenoh key space of one robot: `rollo/{robot}/…`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeySpace {
    root: String,
}

impl KeySpace {
    /// The key space of robot `robot` (a single key-expression chunk).
    pub fn new(robot: &str) -> Self {
        Self {
            root: format!("rollo/{robot}"),
        }
    }

    /// `rollo/{robot}`.
    pub fn root(&self) -> &str {
        &self.root
    }

    /// Where an outbound service is published: `rollo/{robot}/{topic}`.
    pub fn topic(&self, topic: &str) -> String {
        format!("{}/{topic}", self.root)
    }

    /// Where another computer sends to the set: `rollo/{robot}/in/{topic}`
    /// (apart from the outbound keys, so that nothing the gateway sends
    /// comes back in).
    pub fn inbound(&self, topic: &str) -> String {
        format!("{}/in/{topic}", self.root)
    }

    /// Where the IDL schema of type `type_name` is answered:
    /// `rollo/{robot}/@schema/{type_name}`.
    pub fn schema(&self, type_name: &str) -> String {
        format!("{}/@schema/{type_name}", self.root)
    }

    /// Every schema key: the schema queryable's key expression.
    pub fn schemas(&self) -> String {
        format!("{}/@schema/**", self.root)
    }

    /// The relay's own description (JSON: each relayed topic, its
    /// direction, key and type): `rollo/{robot}/@topics`.
    pub fn topics(&self) -> String {
        format!("{}/@topics", self.root)
    }

    /// The terrain queryable: `rollo/{robot}/terrain/jet`.
    pub fn terrain(&self) -> String {
        format!("{}/terrain/jet", self.root)
    }

    /// The topic of a key of this space (outbound or inbound), if it is one.
    pub fn topic_of<'a>(&self, key: &'a str) -> Option<&'a str> {
        let rest = key.strip_prefix(self.root.as_str())?.strip_prefix('/')?;
        Some(rest.strip_prefix("in/").unwrap_or(rest))
    }
}

/// The Zenoh encoding of a message of type `type_name`: CDR, with the
/// versioned type as the encoding's schema (`application/cdr;rollo.X.vN`).
pub fn encoding(type_name: &str) -> String {
    format!("application/cdr;{type_name}")
}

/// At most `rate_hz` messages per second on average, on a schedule: a
/// message is due every `1/rate_hz` from the first one sent, so looks that
/// come a little early or late keep the rate (a tenth of the gap early is
/// on time); after a pause the schedule restarts rather than bursting.
/// The sampler offers the newest sample each time it looks; what it does
/// not send is decimated.
#[derive(Debug, Clone, Copy)]
pub struct Decimator {
    gap_ns: u64,
    next_ns: Option<u64>,
}

impl Decimator {
    /// At most `rate_hz` messages per second.
    pub fn new(rate_hz: f64) -> Self {
        Self {
            gap_ns: (1e9 / rate_hz.max(1e-3)) as u64,
            next_ns: None,
        }
    }

    /// Whether a sample offered at `now_ns` is to be sent (and, if so, it is
    /// taken as sent then).
    pub fn offer(&mut self, now_ns: u64) -> bool {
        let slack = self.gap_ns / 10;
        if let Some(n) = self.next_ns
            && now_ns + slack < n
        {
            return false;
        }
        self.next_ns = Some(match self.next_ns {
            Some(n) if now_ns < n + self.gap_ns => n + self.gap_ns,
            _ => now_ns + self.gap_ns,
        });
        true
    }
}

/// A bounded queue between the sampler (which never waits) and the sender
/// (which waits on the link): when it is full the offered message is
/// dropped and counted. The sender blocks on a condition variable until a
/// message or the close comes.
#[derive(Debug)]
pub struct SendQueue<T> {
    inner: Mutex<QueueState<T>>,
    ready: Condvar,
    capacity: usize,
}

#[derive(Debug)]
struct QueueState<T> {
    items: VecDeque<T>,
    closed: bool,
    dropped: u64,
}

impl<T> SendQueue<T> {
    /// A queue of at most `capacity` messages.
    pub fn new(capacity: usize) -> Self {
        Self {
            inner: Mutex::new(QueueState {
                items: VecDeque::with_capacity(capacity),
                closed: false,
                dropped: 0,
            }),
            ready: Condvar::new(),
            capacity: capacity.max(1),
        }
    }

    /// Queues `item` without waiting; false (and counted) if the queue was
    /// full or closed.
    pub fn offer(&self, item: T) -> bool {
        let mut s = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        if s.closed || s.items.len() >= self.capacity {
            s.dropped += 1;
            return false;
        }
        s.items.push_back(item);
        drop(s);
        self.ready.notify_one();
        true
    }

    /// The next message, blocking until one comes; `None` once closed and empty.
    pub fn take(&self) -> Option<T> {
        let mut s = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if let Some(i) = s.items.pop_front() {
                return Some(i);
            }
            if s.closed {
                return None;
            }
            s = self.ready.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Closes the queue: the sender takes what is left, then `None`.
    pub fn close(&self) {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).closed = true;
        self.ready.notify_all();
    }

    /// Messages dropped because the queue was full (count).
    pub fn dropped(&self) -> u64 {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).dropped
    }
}

/// The check of an inbound message: the contract's check of its values on
/// this computer's clock after [`Inbound::restamp`].
pub type Check<T> = fn(&T, u64) -> Result<(), Reject>;

/// Inbound messages of one topic: the other computer's clock is not this
/// one's (CLOCK_MONOTONIC starts at each boot), so the header is this
/// computer's — its own sequence, published and taken at arrival — and the
/// values must then pass the contract's checks. Refusals are counted by
/// reason.
#[derive(Debug, Default)]
pub struct Inbound {
    seq: u64,
    /// Messages let in (count).
    pub admitted: u64,
    /// Payloads that were not a CDR message of the topic's type (count).
    pub undecodable: u64,
    /// Refused by the contract's checks, by reason.
    pub refused: rollo_interfaces::validate::Rejections,
}

impl Inbound {
    /// Re-stamps `header` with this computer's clock `now_ns` and the next
    /// sequence number.
    pub fn restamp(&mut self, header: &mut Header, now_ns: u64) {
        self.seq += 1;
        *header = Header::new(self.seq, now_ns, now_ns);
    }

    /// Decodes `payload` as a `T`, re-stamps it at `now_ns` and checks it;
    /// the message to publish, or `None` (counted).
    pub fn admit<T: rollo_interfaces::schema::Message>(
        &mut self,
        payload: &[u8],
        now_ns: u64,
        header: fn(&mut T) -> &mut Header,
        check: Check<T>,
    ) -> Option<T> {
        let Some(mut m) = rollo_interfaces::schema::from_cdr::<T>(payload) else {
            self.undecodable += 1;
            return None;
        };
        self.restamp(header(&mut m), now_ns);
        match check(&m, now_ns) {
            Ok(()) => {
                self.admitted += 1;
                Some(m)
            }
            Err(why) => {
                self.refused.record(why);
                None
            }
        }
    }

    /// Messages refused for any reason (count).
    pub fn refused_total(&self) -> u64 {
        self.undecodable + self.refused.total()
    }
}

/// What is wrong with a credentials file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CredentialsError {
    /// A line that is not `user:password`.
    #[error("{origin}:{line}: expected `user:password`, got `{text}`")]
    Malformed {
        /// The file.
        origin: String,
        /// Its line (1-based).
        line: usize,
        /// The line's text (the password part hidden).
        text: String,
    },
    /// No credentials at all.
    #[error("{origin}: no `user:password` line")]
    Empty {
        /// The file.
        origin: String,
    },
}

/// Parses a credentials file (`user:password` per line; blank lines and
/// `#` comments skipped); errors name the file and the line.
pub fn parse_credentials(
    text: &str,
    origin: &str,
) -> Result<Vec<(String, String)>, CredentialsError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        match l.split_once(':') {
            Some((u, p)) if !u.is_empty() && !p.is_empty() && !u.contains(char::is_whitespace) => {
                out.push((u.to_string(), p.to_string()))
            }
            _ => {
                return Err(CredentialsError::Malformed {
                    origin: origin.to_string(),
                    line: i + 1,
                    text: l.split(':').next().unwrap_or("").to_string() + ":…",
                });
            }
        }
    }
    if out.is_empty() {
        return Err(CredentialsError::Empty {
            origin: origin.to_string(),
        });
    }
    Ok(out)
}

/// Who a Zenoh session is and whom it lets in.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SessionSettings {
    /// `peer`, `router` or `client`.
    pub mode: String,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// Multicast scouting on or off.
    pub multicast_scouting: bool,
    /// This session's own user and password, presented to peers.
    pub user: Option<(String, String)>,
    /// The `user:password` file peers must match (usrpwd authentication).
    pub dictionary_file: Option<String>,
}

/// The Zenoh configuration (JSON5, here plain JSON) of `s`: only the named
/// endpoints, scouting by multicast on or off, gossip kept to the links
/// given, user/password authentication when a user or a dictionary is set.
pub fn zenoh_config(s: &SessionSettings) -> String {
    let mut usrpwd = serde_json::Map::new();
    if let Some((u, p)) = &s.user {
        usrpwd.insert("user".into(), u.clone().into());
        usrpwd.insert("password".into(), p.clone().into());
    }
    if let Some(d) = &s.dictionary_file {
        usrpwd.insert("dictionary_file".into(), d.clone().into());
    }
    let mut v = serde_json::json!({
        "mode": s.mode,
        "listen": { "endpoints": s.listen },
        "connect": { "endpoints": s.connect },
        "scouting": {
            "multicast": { "enabled": s.multicast_scouting },
            "gossip": { "enabled": false },
        },
    });
    if !usrpwd.is_empty() {
        v["transport"] = serde_json::json!({ "auth": { "usrpwd": usrpwd } });
    }
    v.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_interfaces::{PathCommand, path_kind, validate};

    #[test]
    fn keys_split_back_into_topics() {
        let k = KeySpace::new("r");
        assert_eq!(
            k.topic_of(&k.topic("state/estimate")),
            Some("state/estimate")
        );
        assert_eq!(k.topic_of(&k.inbound("control/path")), Some("control/path"));
        assert_eq!(k.topic_of("rollo/other/state/estimate"), None);
        assert_eq!(
            encoding("rollo.PathCommand.v1"),
            "application/cdr;rollo.PathCommand.v1"
        );
    }

    #[test]
    fn the_decimator_sends_at_most_its_rate() {
        let mut d = Decimator::new(50.0);
        let sent: Vec<u64> = (0..1000u64)
            .map(|i| i * 1_000_000)
            .filter(|t| d.offer(*t))
            .collect();
        // 1 s of 1 kHz samples at 50 Hz: one every 20 ms (the first at 0 and
        // the schedule's slack of 2 ms make it 51 in [0, 1 s)), none closer
        // than 90 % of the gap.
        assert_eq!(sent.len(), 51);
        assert!(sent.windows(2).all(|w| w[1] - w[0] >= 18_000_000));
        // Looks every 10 ms, each up to 0.9 ms late or 0.5 ms early: still
        // 50 a second, never two within 10 ms.
        let mut d = Decimator::new(50.0);
        let jitter = [900_000i64, -500_000, 300_000, 0, -200_000, 700_000];
        let times: Vec<u64> = (1..=100)
            .map(|k| (k * 10_000_000 + jitter[k as usize % 6]) as u64)
            .collect();
        let sent: Vec<u64> = times.iter().copied().filter(|t| d.offer(*t)).collect();
        assert!((49..=51).contains(&sent.len()), "{}", sent.len());
        assert!(sent.windows(2).all(|w| w[1] - w[0] > 10_000_000));
        // After a pause, no burst.
        assert!(d.offer(5_000_000_000));
        assert!(!d.offer(5_010_000_000));
    }

    #[test]
    fn a_full_queue_drops_the_offered_message_and_counts_it() {
        let q = SendQueue::new(2);
        assert!(q.offer(1) && q.offer(2));
        assert!(!q.offer(3));
        assert_eq!(q.dropped(), 1);
        assert_eq!(q.take(), Some(1));
        assert!(q.offer(4));
        q.close();
        assert!(!q.offer(5), "closed");
        assert_eq!((q.take(), q.take(), q.take()), (Some(2), Some(4), None));
        assert_eq!(q.dropped(), 2);
    }

    #[test]
    fn a_sender_blocked_on_an_empty_queue_wakes_on_a_message_and_on_close() {
        let q = std::sync::Arc::new(SendQueue::new(4));
        let q2 = q.clone();
        let t = std::thread::spawn(move || {
            let mut got = Vec::new();
            while let Some(i) = q2.take() {
                got.push(i);
            }
            got
        });
        for i in 0..3 {
            q.offer(i);
        }
        q.close();
        let got = t.join().unwrap();
        assert_eq!(got, vec![0, 1, 2]);
    }

    fn circle_cdr(radius: f64) -> Vec<u8> {
        let m = PathCommand {
            // A far computer's clock: nothing like this one's.
            header: Header::new(99, 5, 5),
            start_time_s: 1.0,
            kind: path_kind::CIRCLE,
            command_id: 3,
            parameters: [0.0, 0.0, radius, 0.5, 0.0, 0.0],
        };
        rollo_interfaces::schema::to_cdr(&m).unwrap()
    }

    #[test]
    fn inbound_messages_get_this_computer_s_header_then_the_contract_s_checks() {
        let mut inb = Inbound::default();
        let now = 7_000_000_000;
        let m = inb
            .admit::<PathCommand>(
                &circle_cdr(2.0),
                now,
                |m| &mut m.header,
                validate::path_command,
            )
            .expect("a good circle");
        assert_eq!(m.header, Header::new(1, now, now));
        assert_eq!(m.parameters[2], 2.0);
        assert!(
            inb.admit::<PathCommand>(
                &circle_cdr(-1.0),
                now,
                |m| &mut m.header,
                validate::path_command
            )
            .is_none()
        );
        assert!(
            inb.admit::<PathCommand>(&[1, 2, 3], now, |m| &mut m.header, validate::path_command)
                .is_none()
        );
        assert_eq!(
            (
                inb.admitted,
                inb.undecodable,
                inb.refused.of(Reject::OutOfRange)
            ),
            (1, 1, 1)
        );
        assert_eq!(inb.refused_total(), 2);
    }

    #[test]
    fn credentials_files_name_the_bad_line_and_hide_the_password() {
        let ok = parse_credentials("# who\nground:s3cret\n\nperception:p:w\n", "c.txt").unwrap();
        assert_eq!(ok[1], ("perception".to_string(), "p:w".to_string()));
        let e = parse_credentials("ground:s3cret\nintruder\n", "c.txt").unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.txt:2: expected `user:password`, got `intruder:…`"
        );
        let e = parse_credentials("ground:\n", "c.txt")
            .unwrap_err()
            .to_string();
        assert!(e.contains("c.txt:1") && !e.contains("s3cret"), "{e}");
        assert!(matches!(
            parse_credentials("# none\n", "c.txt"),
            Err(CredentialsError::Empty { .. })
        ));
    }

    #[test]
    fn the_zenoh_configuration_says_endpoints_scouting_and_authentication() {
        let c = zenoh_config(&SessionSettings {
            mode: "router".into(),
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: vec![],
            multicast_scouting: false,
            user: None,
            dictionary_file: Some("/etc/rollo/credentials".into()),
        });
        let v: serde_json::Value = serde_json::from_str(&c).unwrap();
        assert_eq!(v["mode"], "router");
        assert_eq!(v["listen"]["endpoints"][0], "tcp/127.0.0.1:7447");
        assert_eq!(v["scouting"]["multicast"]["enabled"], false);
        assert_eq!(
            v["transport"]["auth"]["usrpwd"]["dictionary_file"],
            "/etc/rollo/credentials"
        );
        let open = zenoh_config(&SessionSettings::default());
        assert!(!open.contains("auth"), "{open}");
    }
}
