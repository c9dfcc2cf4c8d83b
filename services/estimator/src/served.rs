//! Terrain jets from the terrain-map server, for the filter.
//!
//! In real time the estimator asks, after each estimate, for the jet at the
//! contact point predicted for the next sample, and evaluates every point
//! within `estimator.max_taylor_distance_m` of the newest answer by its
//! Taylor expansion (third-order jets: the height to fourth order in the
//! distance, the gradient to third); a point farther away is queried and
//! waited for, up to `estimator.terrain_deadline_us`. In lockstep every
//! point is queried exactly, so a lockstep run sees the very jets the
//! server computes.

use std::time::Duration;

use anyhow::{Result, anyhow, bail};
use nalgebra::Vector2;
use rollo_interfaces::{Header, TerrainAnswer, TerrainQuery, terrain_status};
use rollo_model::terrain::{AnalyticTerrain, Jet};
use rollo_runtime::clock::now_ns;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::{Client, Listen, Notify, Pending, wait_event};
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::validate;

use crate::eskf::JetSource;

type JetClient = Client<TerrainQuery, TerrainAnswer>;
type JetPending = Pending<TerrainQuery, TerrainAnswer>;

/// Requests in flight at most (the service allows 4 per client).
const MAX_IN_FLIGHT: usize = 3;

/// The server's jets, cached and prefetched.
pub struct ServedTerrain {
    client: JetClient,
    query_notify: Notify,
    answers: Listen,
    radius: f64,
    pending: Vec<(Vector2<f64>, u64, JetPending)>,
    /// The newest usable answer: where it was asked and its jet.
    cache: Option<(Vector2<f64>, Jet)>,
    max_distance: f64,
    deadline_ns: u64,
    lockstep: bool,
    seq: u64,
    /// Points served from the cache by Taylor expansion.
    pub taylor_hits: u64,
    /// Points queried and waited for.
    pub exact_queries: u64,
    /// Query → answer time.
    pub turnaround: Latency,
}

impl ServedTerrain {
    /// A client of the server's ports.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        client: JetClient,
        query_notify: Notify,
        answers: Listen,
        radius: f64,
        max_distance: f64,
        deadline_us: u64,
        lockstep: bool,
    ) -> Self {
        Self {
            client,
            query_notify,
            answers,
            radius,
            pending: Vec::with_capacity(MAX_IN_FLIGHT + 1),
            cache: None,
            max_distance,
            deadline_ns: if lockstep {
                5_000_000_000
            } else {
                deadline_us * 1000
            },
            lockstep,
            seq: 0,
            taylor_hits: 0,
            exact_queries: 0,
            turnaround: Latency::new(),
        }
    }

    fn send(&mut self, at: Vector2<f64>) -> Result<()> {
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
                radius: self.radius,
            })
            .map_err(|e| anyhow!("sending terrain query: {e:?}"))?;
        self.query_notify
            .notify()
            .map_err(|e| anyhow!("notifying terrain query: {e:?}"))?;
        self.pending.push((at, now, p));
        Ok(())
    }

    /// Moves every answer that has arrived into the cache; the newest wins.
    /// Returns an error for an answer refused by the server at `want`.
    fn drain(&mut self, want: Option<Vector2<f64>>) -> Result<()> {
        let mut i = 0;
        while i < self.pending.len() {
            let mut got = None;
            while let Some(r) = self.pending[i]
                .2
                .receive()
                .map_err(|e| anyhow!("receiving terrain answer: {e:?}"))?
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
            let usable = (a.status == terrain_status::OK
                || a.status == terrain_status::TOO_CONCAVE)
                && validate::finite(&a.jet);
            if usable {
                self.cache = Some((at, Jet::from_array(a.jet)));
            } else if want == Some(at) {
                bail!(
                    "terrain-map server refused ({}, {}): status {}",
                    at.x,
                    at.y,
                    a.status
                );
            }
        }
        Ok(())
    }

    /// Asks for the jet at `at` without waiting (real time only).
    pub fn prefetch(&mut self, at: Vector2<f64>) -> Result<()> {
        if !self.lockstep && at.x.is_finite() && at.y.is_finite() {
            self.drain(None)?;
            self.send(at)?;
        }
        Ok(())
    }

    fn cached(&self, c: Vector2<f64>) -> Option<Jet> {
        let (at, jet) = self.cache?;
        let near = if self.lockstep {
            at == c
        } else {
            (at - c).norm() <= self.max_distance
        };
        near.then(|| jet.taylor(c.x - at.x, c.y - at.y))
    }
}

impl JetSource for ServedTerrain {
    fn jet_at(&mut self, x: f64, y: f64) -> Result<Jet> {
        let c = Vector2::new(x, y);
        self.drain(None)?;
        if let Some(j) = self.cached(c) {
            self.taylor_hits += 1;
            return Ok(j);
        }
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
            if waited >= self.deadline_ns || terminating() {
                bail!(
                    "terrain-map server: no answer for ({x}, {y}) within {} µs",
                    self.deadline_ns / 1000
                );
            }
            wait_event(
                &self.answers,
                Duration::from_nanos(self.deadline_ns - waited),
            );
        }
    }
}

/// The estimator's terrain: served, or the scenario's own.
pub enum Jets {
    /// From the terrain-map server.
    Served(Box<ServedTerrain>),
    /// Evaluated in-process.
    Local(AnalyticTerrain),
}

impl JetSource for Jets {
    fn jet_at(&mut self, x: f64, y: f64) -> Result<Jet> {
        match self {
            Jets::Served(s) => s.jet_at(x, y),
            Jets::Local(t) => t.jet_at(x, y),
        }
    }
}
