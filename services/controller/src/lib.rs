//! The controller process: the fixed-rate loop of the set.
//!
//! Each cycle (real time: on an absolute deadline `phase_us` after the
//! plant's tick; lockstep: when a new estimate arrives):
//! 1. take the newest [`StateEstimate`] without waiting, and check it
//!    (finite, unit quaternion, valid flags, not older than
//!    `stale_estimate_cycles`); otherwise **hold** (τ = 0, flag `HOLD`) and count why;
//! 2. get the terrain jet at the estimated contact point: in `predicted`
//!    mode the answer to last cycle's query for the predicted point is
//!    already there and its cubic Taylor expansion is exact enough; in
//!    `exact` mode (and when the prediction is missing or too far) it asks now
//!    and waits on the answer event up to `terrain_deadline_us`; a late or
//!    failed answer falls back to the Taylor expansion of the last good jet,
//!    counted;
//! 3. evaluate eq 18 or eq 28 (the model's [`Law`]) and publish the
//!    [`WrenchRequest`], waking the allocator;
//! 4. off the critical path: the reference, the next predicted query, the
//!    histograms, and diagnostics at 10 Hz.
//!
//! Histograms: wake-up lateness, cycle time (wake → publish, terrain
//! included), in-cycle terrain time, terrain turnaround (query sent → answer
//! published by the server), deadline misses (publish after the plant's next tick).

use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};
use rollo_interfaces::validate::{self as contract, Inbox, Rejections, limits};
use rollo_interfaces::{
    ControlReference, Diagnostics, Header, RotorCommand, StateEstimate, TerrainAnswer,
    TerrainQuery, WrenchRequest, coordinates, estimate_flags, process_name, rotor_flags,
    terrain_status, topics, wrench_flags,
};
use rollo_model::control::{
    AngularVelocityReference, ControlOutput, Law, LawInput, TrajectoryReference,
};
use rollo_model::dynamics::{Body, Coordinates};
use rollo_model::geometry::ContactGeometry;
use rollo_model::terrain::Jet;
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::config::{RunConfig, TerrainQueryMode};
use rollo_runtime::faults::Injector;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::origin;
use rollo_runtime::ipc::{Listen, Notify, Pub, SetNode, wait_event};
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::results::ServiceResult;
use rollo_runtime::validate;

type Client = rollo_runtime::ipc::Client<TerrainQuery, TerrainAnswer>;
type Pending = rollo_runtime::ipc::Pending<TerrainQuery, TerrainAnswer>;

/// Why a cycle held.
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    cycles: u64,
    holds_no_estimate: u64,
    holds_stale_estimate: u64,
    holds_invalid_estimate: u64,
    holds_no_terrain: u64,
    holds_too_concave: u64,
    terrain_fallbacks: u64,
    terrain_predicted_hits: u64,
    terrain_exact_queries: u64,
    deadline_misses: u64,
    skipped_cycles: u64,
    repeated_estimates: u64,
    estimator_switches: u64,
    conflicting_estimates: u64,
    last_gap_cycles: u64,
    max_gap_cycles: u64,
    max_recovery_cycles: u64,
}

struct Ports {
    wrench: Pub<WrenchRequest>,
    wrench_notify: Notify,
    reference: Pub<ControlReference>,
    diagnostics: Pub<Diagnostics>,
    client: Client,
    query_notify: Notify,
    answers: Listen,
    rotors: rollo_runtime::ipc::Sub<RotorCommand>,
}

struct Controller<'a> {
    cfg: &'a RunConfig,
    body: Body,
    law: Law,
    margin: f64,
    mode: TerrainQueryMode,
    integral: Vector3<f64>,
    /// The last good terrain answer: where it was asked and its jet.
    last_good: Option<(Vector2<f64>, Jet)>,
    pending: Option<(Vector2<f64>, u64, Pending)>,
    last_estimate_seq: u64,
    /// The newest rotor command said the request was not fully produced.
    saturated: bool,
    /// The estimator the controller listens to, and when its last estimate arrived (ns).
    locked_estimator: Option<u32>,
    last_locked_ns: u64,
    /// The cycle of the new estimator's first estimate, until control resumes.
    switched_at_cycle: Option<u64>,
    /// Estimates in a row from another estimator, and the cycle of the first.
    foreign_run: u64,
    first_foreign_cycle: Option<u64>,
    /// When the last wrench request was published (ns).
    last_publish_ns: u64,
    seq: u64,
    /// Diagnostics published (their own sequence, +1 per message).
    diagnostics_seq: u64,
    /// References published (their own sequence: holds publish none).
    reference_seq: u64,
    query_seq: u64,
    counts: Counts,
    wake: Latency,
    cycle: Latency,
    terrain_query: Latency,
    terrain_turnaround: Latency,
    /// Estimates admitted by the contract's checks.
    est_inbox: Inbox,
    /// Rotor commands (read for the saturation flag) admitted.
    rotor_inbox: Inbox,
    /// Terrain answers refused by the contract's checks.
    answer_rejections: Rejections,
    inject: Injector,
}

/// The outcome of asking for the terrain.
enum TerrainJet {
    Fresh(Jet),
    Fallback(Jet),
    None,
}

impl Controller<'_> {
    fn send_query(&mut self, ports: &Ports, at: Vector2<f64>) -> Result<()> {
        self.query_seq += 1;
        let now = now_ns();
        let pending = ports
            .client
            .send_copy(TerrainQuery {
                header: Header::new(self.query_seq, now, now),
                x: at.x,
                y: at.y,
                radius: self.body.radius,
            })
            .map_err(|e| anyhow!("sending terrain query: {e:?}"))?;
        ports
            .query_notify
            .notify()
            .context("notifying terrain query")?;
        self.pending = Some((at, now, pending));
        Ok(())
    }

    /// The newest answer to the pending query, if it has arrived.
    fn take_answer(&mut self) -> Result<Option<(Vector2<f64>, TerrainAnswer)>> {
        let Some((at, sent, pending)) = &self.pending else {
            return Ok(None);
        };
        let mut got = None;
        while let Some(r) = pending
            .receive()
            .map_err(|e| anyhow!("receiving terrain answer: {e:?}"))?
        {
            got = Some(*r.payload());
        }
        if let Some(a) = got {
            if let Err(r) = contract::terrain_answer(&a) {
                self.answer_rejections.record(r);
            }
            self.terrain_turnaround
                .record_ns(a.header.publish_ns.saturating_sub(*sent));
            let at = *at;
            self.pending = None;
            return Ok(Some((at, a)));
        }
        Ok(None)
    }

    fn usable(&self, at: &Vector2<f64>, a: &TerrainAnswer, c: &Vector2<f64>) -> Option<Jet> {
        let ok = (a.status == terrain_status::OK || a.status == terrain_status::TOO_CONCAVE)
            && validate::finite(&a.jet)
            && (at - c).norm() <= self.cfg.deployment.controller.max_taylor_distance_m;
        ok.then(|| Jet::from_array(a.jet))
    }

    /// The terrain jet at `c`, timed into the `terrain_query` histogram.
    fn terrain(&mut self, ports: &Ports, c: Vector2<f64>, lockstep: bool) -> Result<TerrainJet> {
        let t0 = now_ns();
        let r = self.terrain_inner(ports, c, lockstep);
        self.terrain_query.record_ns(now_ns() - t0);
        r
    }

    fn terrain_inner(
        &mut self,
        ports: &Ports,
        c: Vector2<f64>,
        lockstep: bool,
    ) -> Result<TerrainJet> {
        if self.mode == TerrainQueryMode::Predicted
            && !lockstep
            && let Some((at, a)) = self.take_answer()?
            && let Some(jet) = self.usable(&at, &a, &c)
        {
            self.last_good = Some((at, jet));
            self.counts.terrain_predicted_hits += 1;
            return Ok(TerrainJet::Fresh(jet.taylor(c.x - at.x, c.y - at.y)));
        }
        // Ask for the exact point and wait for the answer up to the deadline.
        self.counts.terrain_exact_queries += 1;
        self.send_query(ports, c)?;
        let deadline_ns = if lockstep {
            5_000_000_000
        } else {
            self.cfg.deployment.controller.terrain_deadline_us * 1000
        };
        let start = now_ns();
        loop {
            if let Some((at, a)) = self.take_answer()? {
                if let Some(jet) = self.usable(&at, &a, &c) {
                    self.last_good = Some((at, jet));
                    return Ok(TerrainJet::Fresh(jet.taylor(c.x - at.x, c.y - at.y)));
                }
                break;
            }
            let waited = now_ns() - start;
            if waited >= deadline_ns || terminating() {
                break;
            }
            wait_event(&ports.answers, Duration::from_nanos(deadline_ns - waited));
        }
        self.counts.terrain_fallbacks += 1;
        Ok(match self.last_good {
            Some((at, jet))
                if (at - c).norm() <= self.cfg.deployment.controller.max_taylor_distance_m =>
            {
                TerrainJet::Fallback(jet.taylor(c.x - at.x, c.y - at.y))
            }
            _ => TerrainJet::None,
        })
    }

    fn hold(&mut self, ports: &Ports, e: Option<&StateEstimate>) -> Result<()> {
        self.seq += 1;
        let now = now_ns();
        self.last_publish_ns = now;
        let mut w = WrenchRequest {
            header: Header::new(self.seq, now, e.map_or(now, |e| e.header.origin_ns)),
            flags: wrench_flags::HOLD,
            ..WrenchRequest::default()
        };
        if let Some(e) = e {
            w.sample_time_s = e.sample_time_s;
            w.estimate_sequence = e.header.sequence;
            w.orientation = e.orientation;
        } else {
            w.orientation = [1.0, 0.0, 0.0, 0.0];
        }
        self.inject
            .send(&ports.wrench, w)
            .context("publishing wrench")?;
        ports.wrench_notify.notify().context("notifying wrench")?;
        Ok(())
    }

    /// Whether to take estimate `e` arriving at `now`: the controller listens
    /// to one estimator at a time. Another estimator's estimates are rejected
    /// and counted while the current one is fresh (two estimators publishing
    /// at once are reported, never mixed). Another takes over only when the
    /// current one has been silent for the staleness bound *and* the other
    /// has published that many estimates in a row since — so a stall that
    /// delays both, then delivers them out of turn, never flips the
    /// controller. The gap is recorded in cycles, and the recovery from the
    /// new estimator's first estimate to resumed control (bounded by
    /// `stale_estimate_cycles` + 1).
    fn accept(&mut self, e: &StateEstimate, now: u64) -> bool {
        let cc = &self.cfg.deployment.controller;
        let stale_ns = cc.stale_estimate_cycles * self.cfg.period_ns();
        match self.locked_estimator {
            Some(id) if id == e.estimator_id => {
                // Repeats were refused per publisher before (a restarted
                // estimator is a new publisher, numbering from 1 again).
                self.foreign_run = 0;
                self.first_foreign_cycle = None;
            }
            Some(_) => {
                self.foreign_run += 1;
                self.first_foreign_cycle.get_or_insert(self.counts.cycles);
                let silent = now.saturating_sub(self.last_locked_ns) > stale_ns;
                if !silent {
                    self.counts.conflicting_estimates += 1;
                    return false;
                }
                if self.foreign_run < cc.stale_estimate_cycles {
                    return false;
                }
                let gap = now.saturating_sub(self.last_locked_ns) / self.cfg.period_ns();
                self.counts.estimator_switches += 1;
                self.counts.last_gap_cycles = gap;
                self.counts.max_gap_cycles = self.counts.max_gap_cycles.max(gap);
                self.switched_at_cycle = self.first_foreign_cycle.take();
                self.foreign_run = 0;
            }
            None => {}
        }
        self.locked_estimator = Some(e.estimator_id);
        self.last_estimate_seq = e.header.sequence;
        self.last_locked_ns = now;
        true
    }

    /// One control cycle on estimate `e` (None: no estimate yet).
    fn cycle(
        &mut self,
        ports: &Ports,
        e: Option<StateEstimate>,
        now: u64,
        lockstep: bool,
    ) -> Result<()> {
        self.counts.cycles += 1;
        while let Some(s) = ports.rotors.receive().context("receiving rotor command")? {
            let r = *s;
            let check = contract::rotor(&r, -limits::THRUST_N, limits::THRUST_N, now_ns());
            if self.rotor_inbox.admit(origin(&s), r.header.sequence, check) {
                self.saturated = r.flags & rotor_flags::SATURATED != 0;
            }
        }
        let Some(e) = e else {
            self.counts.holds_no_estimate += 1;
            return self.hold(ports, None);
        };
        let valid = validate::finite(&e.contact)
            && validate::finite(&e.omega)
            && validate::finite(&[e.psi, e.sample_time_s])
            && validate::unit_quaternion(&e.orientation)
            && e.flags & estimate_flags::ALL_VALID == estimate_flags::ALL_VALID;
        if !valid {
            self.counts.holds_invalid_estimate += 1;
            return self.hold(ports, Some(&e));
        }
        let stale_ns = self.cfg.deployment.controller.stale_estimate_cycles * self.cfg.period_ns();
        if !lockstep && now.saturating_sub(e.header.origin_ns) > stale_ns {
            self.counts.holds_stale_estimate += 1;
            return self.hold(ports, Some(&e));
        }
        let c = Vector2::new(e.contact[0], e.contact[1]);
        let (jet, fallback) = match self.terrain(ports, c, lockstep)? {
            TerrainJet::Fresh(j) => (j, false),
            TerrainJet::Fallback(j) => (j, true),
            TerrainJet::None => {
                self.counts.holds_no_terrain += 1;
                return self.hold(ports, Some(&e));
            }
        };
        let Ok(geom) = ContactGeometry::new(c.x, c.y, &jet, self.body.radius, self.margin) else {
            self.counts.holds_too_concave += 1;
            return self.hold(ports, Some(&e));
        };
        let out = evaluate_on_estimate(&self.law, &self.body, &geom, &e, &self.integral);
        let omega = Vector3::from(e.omega);
        self.seq += 1;
        let flags = if fallback {
            wrench_flags::TERRAIN_FALLBACK
        } else {
            0
        };
        self.inject
            .send(
                &ports.wrench,
                wrench_request(&out, &e, self.seq, now_ns(), flags),
            )
            .context("publishing wrench")?;
        ports.wrench_notify.notify().context("notifying wrench")?;
        self.last_publish_ns = now_ns();
        if let Some(c0) = self.switched_at_cycle.take() {
            let recovery = self.counts.cycles - c0;
            self.counts.max_recovery_cycles = self.counts.max_recovery_cycles.max(recovery);
        }
        // Off the critical path from here. No wind-up: the integral is frozen
        // while the allocator reports the rotors saturated.
        if !self.saturated {
            self.integral += out.integral_rate * self.cfg.period_s();
        }
        self.publish_reference(ports, &e)?;
        if self.mode == TerrainQueryMode::Predicted && !lockstep {
            let v = geom.contact_velocity(&omega);
            self.send_query(ports, c + v * self.cfg.period_s())?;
        }
        Ok(())
    }

    fn publish_reference(&mut self, ports: &Ports, e: &StateEstimate) -> Result<()> {
        let t = e.sample_time_s;
        self.reference_seq += 1;
        let mut r = ControlReference {
            header: Header::new(self.reference_seq, now_ns(), e.header.origin_ns),
            sample_time_s: t,
            ..ControlReference::default()
        };
        match &self.law {
            Law::AngularVelocity { reference, .. } => {
                let tgt = AngularVelocityReference::at(reference, t);
                r.mode = 0;
                r.value = tgt.omega.into();
                r.rate = tgt.omega_dot.into();
            }
            Law::Trajectory { reference, .. } => {
                let tgt = TrajectoryReference::at(reference, t);
                r.mode = 1;
                r.value = tgt.theta.into();
                r.rate = tgt.theta_dot.into();
                r.acceleration = tgt.theta_ddot.into();
            }
        }
        ports
            .reference
            .send_copy(r)
            .context("publishing reference")?;
        Ok(())
    }

    fn diagnostics(&mut self, ports: &Ports) -> Result<()> {
        let s = self.cycle.summary();
        self.diagnostics_seq += 1;
        let c = &self.counts;
        ports
            .diagnostics
            .send_copy(Diagnostics {
                header: Header::new(self.diagnostics_seq, now_ns(), 0),
                process: process_name("controller"),
                handled: c.cycles,
                rejected: c.holds_invalid_estimate
                    + self.est_inbox.rejections.total()
                    + self.rotor_inbox.rejections.total()
                    + self.answer_rejections.total(),
                stale: c.holds_stale_estimate + c.holds_no_estimate,
                deadline_misses: c.deadline_misses,
                fallbacks: c.terrain_fallbacks,
                latency_us: [s.p50_us, s.p99_us, s.p999_us, s.p9999_us, s.max_us],
            })
            .context("publishing diagnostics")?;
        Ok(())
    }
}

/// The law on an estimate: orientation and ω from `e`, the terrain from `geom`.
pub fn evaluate_on_estimate(
    law: &Law,
    body: &Body,
    geom: &ContactGeometry,
    e: &StateEstimate,
    integral: &Vector3<f64>,
) -> ControlOutput {
    let q = UnitQuaternion::new_normalize(Quaternion::new(
        e.orientation[0],
        e.orientation[1],
        e.orientation[2],
        e.orientation[3],
    ));
    let omega = Vector3::from(e.omega);
    law.evaluate(
        body,
        &LawInput {
            t: e.sample_time_s,
            geom,
            q: &q,
            omega: &omega,
            psi: e.psi,
            integral,
        },
    )
}

/// The wrench request for the law's output `out` on estimate `e`.
pub fn wrench_request(
    out: &ControlOutput,
    e: &StateEstimate,
    sequence: u64,
    publish_ns: u64,
    flags: u32,
) -> WrenchRequest {
    let gt = out.g.transpose();
    WrenchRequest {
        header: Header::new(sequence, publish_ns, e.header.origin_ns),
        sample_time_s: e.sample_time_s,
        estimate_sequence: e.header.sequence,
        coordinates: match out.coords {
            Coordinates::AngularVelocity => coordinates::ANGULAR_VELOCITY,
            Coordinates::ContactPoint => coordinates::CONTACT_POINT,
        },
        flags,
        generalized_force: out.generalized_force.into(),
        g_transpose: [0, 1, 2].map(|i| [0, 1, 2, 3, 4, 5].map(|j| gt[(i, j)])),
        orientation: e.orientation,
        error: out.error.into(),
        contact_force_without_rotors: out.contact_force_without_rotors.into(),
        contact_normal: out.normal.into(),
    }
}

/// Runs the controller until termination.
pub fn run(cfg: &RunConfig) -> Result<()> {
    let started = now_ns();
    let scenario = cfg.scenario()?;
    let realtime = rollo_runtime::rt::apply(&cfg.deployment.plan("controller"));
    let node = SetNode::new(&cfg.prefix, "controller")?;
    let est_sub = node.subscriber::<StateEstimate>(topics::ESTIMATE)?;
    let est_listener = node.listener(topics::ESTIMATE)?;
    let service = node.request_response::<TerrainQuery, TerrainAnswer>(topics::TERRAIN_JET)?;
    let ports = Ports {
        wrench: node.publisher::<WrenchRequest>(topics::WRENCH)?,
        wrench_notify: node.notifier(topics::WRENCH)?,
        reference: node.publisher::<ControlReference>(topics::REFERENCE)?,
        diagnostics: node.publisher::<Diagnostics>(topics::DIAGNOSTICS)?,
        client: service
            .client_builder()
            .create()
            .map_err(|e| anyhow!("creating terrain client: {e:?}"))?,
        query_notify: node.notifier(topics::TERRAIN_REQUEST_EVENT)?,
        answers: node.listener(topics::TERRAIN_ANSWER_EVENT)?,
        rotors: node.subscriber::<RotorCommand>(topics::ROTORS)?,
    };
    let cc = &cfg.deployment.controller;
    let mut ctl = Controller {
        cfg,
        body: scenario.body,
        law: scenario.law.clone(),
        margin: scenario.concavity_margin,
        mode: cc.terrain_query,
        integral: Vector3::zeros(),
        last_good: None,
        pending: None,
        last_estimate_seq: 0,
        saturated: false,
        locked_estimator: None,
        last_locked_ns: 0,
        switched_at_cycle: None,
        foreign_run: 0,
        first_foreign_cycle: None,
        last_publish_ns: 0,
        seq: 0,
        diagnostics_seq: 0,
        reference_seq: 0,
        query_seq: 0,
        counts: Counts::default(),
        wake: Latency::new(),
        cycle: Latency::new(),
        terrain_query: Latency::new(),
        terrain_turnaround: Latency::new(),
        est_inbox: Inbox::default(),
        rotor_inbox: Inbox::default(),
        answer_rejections: Rejections::default(),
        inject: Injector::default(),
    };
    let epoch = ready_and_wait_for_start("controller")?;
    ctl.inject = Injector::new(&cfg.deployment.faults, topics::WRENCH, epoch);
    let diag_every = (0.1 / cfg.period_s()).round().max(1.0) as u64;
    let mut latest: Option<StateEstimate> = None;
    if cfg.lockstep {
        while !terminating() {
            wait_event(&est_listener, Duration::from_millis(100));
            while let Some(s) = est_sub.receive().context("receiving estimate")? {
                let e = *s;
                let woke = now_ns();
                let check = contract::estimate(&e, woke);
                if !ctl.est_inbox.admit(origin(&s), e.header.sequence, check) {
                    continue;
                }
                if !ctl.accept(&e, woke) {
                    continue;
                }
                ctl.cycle(&ports, Some(e), woke, true)?;
                ctl.cycle.record_ns(ctl.last_publish_ns - woke);
                if ctl.counts.cycles.is_multiple_of(diag_every) {
                    ctl.diagnostics(&ports)?;
                }
            }
        }
    } else {
        let period = cfg.period_ns();
        let mut clock = FixedRate::new(epoch, period, cc.phase_us * 1000, cc.spin_margin_us * 1000);
        while let Some(tick) = clock.wait() {
            ctl.wake.record_ns(tick.lateness_ns());
            ctl.counts.skipped_cycles += tick.skipped;
            ctl.counts.deadline_misses += tick.skipped;
            let mut fresh = false;
            while let Some(s) = est_sub.receive().context("receiving estimate")? {
                let e = *s;
                let check = contract::estimate(&e, now_ns());
                if !ctl.est_inbox.admit(origin(&s), e.header.sequence, check) {
                    continue;
                }
                if ctl.accept(&e, tick.woke_ns) {
                    latest = Some(e);
                    fresh = true;
                }
            }
            if !fresh && latest.is_some() {
                ctl.counts.repeated_estimates += 1;
            }
            ctl.cycle(&ports, latest, tick.woke_ns, false)?;
            let published = ctl.last_publish_ns;
            ctl.cycle.record_ns(published - tick.woke_ns);
            // The plant takes the command at its next tick: later than that is a miss.
            let plant_next_tick = tick.deadline_ns - cc.phase_us * 1000 + period;
            if published > plant_next_tick {
                ctl.counts.deadline_misses += 1;
            }
            if ctl.counts.cycles.is_multiple_of(diag_every) {
                ctl.diagnostics(&ports)?;
            }
        }
    }
    let c = ctl.counts;
    let mut r = ServiceResult::new("controller", realtime);
    for (k, v) in [
        ("cycles", c.cycles),
        ("deadline_misses", c.deadline_misses),
        ("skipped_cycles", c.skipped_cycles),
        ("holds_no_estimate", c.holds_no_estimate),
        ("holds_stale_estimate", c.holds_stale_estimate),
        ("holds_invalid_estimate", c.holds_invalid_estimate),
        ("holds_no_terrain", c.holds_no_terrain),
        ("holds_too_concave", c.holds_too_concave),
        ("terrain_fallbacks", c.terrain_fallbacks),
        ("terrain_predicted_hits", c.terrain_predicted_hits),
        ("terrain_exact_queries", c.terrain_exact_queries),
        ("repeated_estimates", c.repeated_estimates),
        ("estimator_switches", c.estimator_switches),
        ("conflicting_estimates", c.conflicting_estimates),
        ("last_gap_cycles", c.last_gap_cycles),
        ("max_gap_cycles", c.max_gap_cycles),
        ("max_recovery_cycles", c.max_recovery_cycles),
        (
            "active_estimator_id",
            u64::from(ctl.locked_estimator.unwrap_or(0)),
        ),
        ("period_ns", cfg.period_ns()),
    ] {
        r.count(k, v);
    }
    for (k, v) in ctl
        .est_inbox
        .counters("estimate")
        .chain(ctl.rotor_inbox.counters("rotors"))
    {
        r.count(&k, v);
    }
    for (reason, v) in ctl.answer_rejections.named() {
        if reason != "sequence_gaps" {
            r.count(&format!("input.terrain_answer.{reason}"), v);
        }
    }
    r.count("faults_injected", ctl.inject.injected);
    r.histogram("wake", &ctl.wake);
    r.histogram("cycle", &ctl.cycle);
    r.histogram("terrain_query", &ctl.terrain_query);
    r.histogram("terrain_turnaround", &ctl.terrain_turnaround);
    r.write(&cfg.out_dir, started)
}
