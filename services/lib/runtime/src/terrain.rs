//! The one client of the terrain-map server, for the controller and the
//! estimator alike.
//!
//! It keeps the newest usable answer and serves every point within
//! `reuse_distance` of where that answer was asked by the answer's Taylor
//! expansion (third-order jets: the height to fourth order in the distance,
//! the gradient to third). A point farther away is queried and waited for,
//! on the answer event, up to the deadline. [`TerrainClient::prefetch`] asks
//! for a point without waiting — the contact predicted for the next cycle —
//! so that its answer is there when the cycle needs it. In lockstep the
//! reuse distance is zero and nothing is prefetched: every jet is the very
//! one the server computes for that point, which keeps a lockstep run
//! deterministic.

use nalgebra::Vector2;
use rollo_interfaces::validate::{self as contract, Rejections};
use rollo_interfaces::{Header, TerrainAnswer, TerrainQuery, terrain_status, topics};
use rollo_model::terrain::{Jet, JetSource, JetUnavailable};

use crate::clock::now_ns;
use crate::histogram::Latency;
use crate::ipc::{Client, Listen, Notify, Pending, SetNode, wait_event_until};
use crate::lifecycle::terminating;

type JetClient = Client<TerrainQuery, TerrainAnswer>;
type JetPending = Pending<TerrainQuery, TerrainAnswer>;

/// Requests in flight at most (the service allows 4 per client).
const MAX_IN_FLIGHT: usize = 3;

/// How long a lockstep run waits for an answer: the chain steps only when
/// each stage has answered, so this is a liveness bound, not a deadline.
const LOCKSTEP_DEADLINE_NS: u64 = 5_000_000_000;

/// How the client uses the server's answers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TerrainClientConfig {
    /// Sphere radius sent with every query (m).
    pub radius: f64,
    /// A cached answer serves points this close to where it was asked (m),
    /// by its Taylor expansion; 0: only the very point.
    pub reuse_distance: f64,
    /// How far from a cached answer [`TerrainClient::fallback`] still
    /// expands it (m).
    pub fallback_distance: f64,
    /// How long a query is waited for (µs), in real time.
    pub deadline_us: u64,
    /// Lockstep: the exact jet of every point, waited for as long as it takes.
    pub lockstep: bool,
}

/// The server's jets, cached, prefetched and waited for.
pub struct TerrainClient {
    client: JetClient,
    query_notify: Notify,
    answers: Listen,
    cfg: TerrainClientConfig,
    pending: Vec<(Vector2<f64>, u64, JetPending)>,
    /// The newest usable answer: where it was asked and its jet.
    cache: Option<(Vector2<f64>, Jet)>,
    seq: u64,
    /// Points served from the cache by Taylor expansion (count).
    pub taylor_hits: u64,
    /// Points queried and waited for (count).
    pub exact_queries: u64,
    /// Query sent → answer published by the server.
    pub turnaround: Latency,
    /// Answers refused by the contract's checks, by reason.
    pub answer_rejections: Rejections,
}

impl std::fmt::Debug for TerrainClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TerrainClient")
            .field("cfg", &self.cfg)
            .field("cache", &self.cache)
            .field("pending", &self.pending.len())
            .finish()
    }
}

fn transport(what: &str, e: impl std::fmt::Debug) -> JetUnavailable {
    JetUnavailable::Transport(format!("{what}: {e:?}"))
}

impl TerrainClient {
    /// A client of the terrain-map server of `node`'s set.
    pub fn open(node: &SetNode, cfg: TerrainClientConfig) -> Result<Self, crate::ipc::IpcError> {
        let service = node.request_response::<TerrainQuery, TerrainAnswer>(topics::TERRAIN_JET)?;
        let client = service
            .client_builder()
            .create()
            .map_err(crate::ipc::IpcError::refused(
                "creating the terrain client on",
                topics::TERRAIN_JET,
            ))?;
        let mut cfg = cfg;
        if cfg.lockstep {
            cfg.reuse_distance = 0.0;
        }
        Ok(Self {
            client,
            query_notify: node.notifier(topics::TERRAIN_REQUEST_EVENT)?,
            answers: node.listener(topics::TERRAIN_ANSWER_EVENT)?,
            cfg,
            pending: Vec::with_capacity(MAX_IN_FLIGHT + 1),
            cache: None,
            seq: 0,
            taylor_hits: 0,
            exact_queries: 0,
            turnaround: Latency::new(),
            answer_rejections: Rejections::default(),
        })
    }

    fn deadline_ns(&self) -> u64 {
        if self.cfg.lockstep {
            LOCKSTEP_DEADLINE_NS
        } else {
            self.cfg.deadline_us * 1000
        }
    }

    fn send(&mut self, at: Vector2<f64>) -> Result<(), JetUnavailable> {
        if self.pending.len() >= MAX_IN_FLIGHT {
            self.pending.remove(0);
        }
        self.seq += 1;
        let now = now_ns();
        let p = self
            .client
            .send_copy(TerrainQuery {
                header: Header::new(self.seq, now, now),
                x: at.x,
                y: at.y,
                radius: self.cfg.radius,
            })
            .map_err(|e| transport("sending a query", e))?;
        self.query_notify
            .notify()
            .map_err(|e| transport("notifying a query", e))?;
        self.pending.push((at, now, p));
        Ok(())
    }

    /// Moves every answer that has arrived into the cache; the newest wins.
    /// An answer at `want` that is not a jet is an error.
    fn drain(&mut self, want: Option<Vector2<f64>>) -> Result<(), JetUnavailable> {
        let mut i = 0;
        while i < self.pending.len() {
            let mut got = None;
            while let Some(r) = self.pending[i]
                .2
                .receive()
                .map_err(|e| transport("receiving an answer", e))?
            {
                got = Some(*r.payload());
            }
            let Some(a) = got else {
                i += 1;
                continue;
            };
            let (at, sent, _) = self.pending.remove(i);
            self.turnaround
                .record_ns(a.header.publish_ns.saturating_sub(sent));
            let admitted = match contract::terrain_answer(&a) {
                Ok(()) => true,
                Err(r) => {
                    self.answer_rejections.record(r);
                    false
                }
            };
            let jet = admitted
                && (a.status == terrain_status::OK || a.status == terrain_status::TOO_CONCAVE);
            if jet {
                self.cache = Some((at, Jet::from_array(a.jet)));
            } else if want == Some(at) {
                return Err(JetUnavailable::Refused {
                    x: at.x,
                    y: at.y,
                    status: a.status,
                });
            }
        }
        Ok(())
    }

    /// Asks for the jet at `at` without waiting (real time only: in
    /// lockstep every point is asked when it is needed).
    pub fn prefetch(&mut self, at: Vector2<f64>) -> Result<(), JetUnavailable> {
        if !self.cfg.lockstep && at.x.is_finite() && at.y.is_finite() {
            self.drain(None)?;
            self.send(at)?;
        }
        Ok(())
    }

    fn expanded(&self, c: Vector2<f64>, within: f64) -> Option<Jet> {
        let (at, jet) = self.cache?;
        ((at - c).norm() <= within).then(|| jet.taylor(c.x - at.x, c.y - at.y))
    }

    /// The newest good answer expanded to `c`, if it was asked within the
    /// fallback distance: what a cycle uses when its own query failed.
    pub fn fallback(&self, c: Vector2<f64>) -> Option<Jet> {
        self.expanded(c, self.cfg.fallback_distance)
    }
}

impl JetSource for TerrainClient {
    fn jet_at(&mut self, x: f64, y: f64) -> Result<Jet, JetUnavailable> {
        let c = Vector2::new(x, y);
        self.drain(None)?;
        if let Some(j) = self.expanded(c, self.cfg.reuse_distance) {
            self.taylor_hits += 1;
            return Ok(j);
        }
        let deadline_ns = self.deadline_ns();
        self.exact(c, deadline_ns)
    }
}

/// A [`TerrainClient`] that asks for the exact jet of every point and
/// waits for each as long as lockstep does: for the work before a run
/// (the governor's envelope), where an answer late on a cold start must
/// not become a point with no terrain.
pub struct Patient<'a>(&'a mut TerrainClient);

impl TerrainClient {
    /// This client, asking for every jet and waiting for it ([`Patient`]).
    pub fn patient(&mut self) -> Patient<'_> {
        Patient(self)
    }

    /// Asks for the jet at `c` and waits up to `deadline_ns` for it.
    fn exact(&mut self, c: Vector2<f64>, deadline_ns: u64) -> Result<Jet, JetUnavailable> {
        let (x, y) = (c.x, c.y);
        self.exact_queries += 1;
        self.send(c)?;
        let start = now_ns();
        loop {
            self.drain(Some(c))?;
            if let Some((at, jet)) = self.cache
                && at == c
            {
                return Ok(jet);
            }
            let waited = now_ns() - start;
            if waited >= deadline_ns || terminating() {
                return Err(JetUnavailable::NoAnswer {
                    x,
                    y,
                    deadline_us: deadline_ns / 1000,
                });
            }
            wait_event_until(&self.answers, start + deadline_ns);
        }
    }
}

impl JetSource for Patient<'_> {
    fn jet_at(&mut self, x: f64, y: f64) -> Result<Jet, JetUnavailable> {
        // No cached answer is used, so nothing to drain first: the wait
        // drains as it goes.
        self.0.exact(Vector2::new(x, y), LOCKSTEP_DEADLINE_NS)
    }
}
