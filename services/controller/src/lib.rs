//! The controller process: the fixed-rate loop of the set.
//!
//! Each cycle (real time: woken by the estimate's event, with an absolute
//! deadline as its watchdog, or with `trigger = "timer"` on an absolute
//! deadline `phase_us` after the plant's tick; lockstep: when a new estimate
//! arrives):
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

use anyhow::{Context, Result};
use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3, Vector6};
use rollo_control::{
    Admission, EstimatorLock, Hold, HoldCounts, Integrator, NewPath, NewReference, PathSwitch,
    TerrainChoice,
};
use rollo_interfaces::validate::{self as contract, Inbox, limits};
use rollo_interfaces::{
    ControlReference, Diagnostics, Header, PathCommand, RotorCommand, StateEstimate,
    WaypointCommand, WrenchRequest, coordinates, estimate_flags, path_kind, process_name,
    rotor_flags, topics, wrench_flags,
};
use rollo_model::control::{
    AngularVelocityReference, ControlOutput, Law, LawInput, Target, TrajectoryReference,
    WaypointPath,
};
use rollo_model::dynamics::{Body, ContactForce, Coordinates};
use rollo_model::geometry::ContactGeometry;
use rollo_model::governor::{Governor, Measured};
use rollo_model::simulation::Sample;
use rollo_model::terrain::JetSource;
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::config::{ControllerTrigger, RunConfig, TerrainQueryMode};
use rollo_runtime::counts::{ControllerCounts, InputRefusals};
use rollo_runtime::faults::Injector;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::origin;
use rollo_runtime::ipc::{ChainNotify, Pub, SetNode, wait_chain_until};
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::process::Process;
use rollo_runtime::results::ServiceResult;
use rollo_runtime::terrain::{TerrainClient, TerrainClientConfig};

/// This process of the set.
pub const PROCESS: Process = Process::Controller;

/// What the loop counted (the holds and the hand-overs are counted by
/// their own types).
#[derive(Debug, Default, Clone, Copy)]
struct Counts {
    cycles: u64,
    terrain_fallbacks: u64,
    deadline_misses: u64,
    skipped_cycles: u64,
    repeated_estimates: u64,
    /// Sensor-synchronous: deadlines passed without an estimate (holds).
    estimate_deadline_holds: u64,
}

struct Ports {
    wrench: Pub<WrenchRequest>,
    wrench_notify: ChainNotify,
    reference: Pub<ControlReference>,
    diagnostics: Pub<Diagnostics>,
    rotors: rollo_runtime::ipc::Sub<RotorCommand>,
    paths: rollo_runtime::ipc::Sub<PathCommand>,
    waypoints: rollo_runtime::ipc::Sub<WaypointCommand>,
}

struct Controller<'a> {
    cfg: &'a RunConfig,
    body: Body,
    law: Law,
    /// The reference governor, if the scenario has one: it sets the target
    /// each cycle, before the law.
    governor: Option<Governor>,
    /// The governor's cost per cycle.
    governor_time: Latency,
    /// The target of the last cycle (published as the reference).
    target: Option<Target>,
    margin: f64,
    mode: TerrainQueryMode,
    terrain: TerrainClient,
    integral: Integrator,
    lock: EstimatorLock,
    admission: Admission,
    holds: HoldCounts,
    /// When the last wrench request was published (ns).
    last_publish_ns: u64,
    seq: u64,
    /// Diagnostics published (their own sequence, +1 per message).
    diagnostics_seq: u64,
    /// References published (their own sequence: holds publish none).
    reference_seq: u64,
    counts: Counts,
    wake: Latency,
    cycle: Latency,
    terrain_query: Latency,
    /// Estimates admitted by the contract's checks.
    est_inbox: Inbox,
    /// Rotor commands (read for the saturation flag) admitted.
    rotor_inbox: Inbox,
    /// Path commands admitted by the contract's checks.
    path_inbox: Inbox,
    waypoint_inbox: Inbox,
    /// Commanded paths, taken at cycle boundaries.
    paths: PathSwitch,
    /// Path commands refused because a governor sets the target.
    paths_governed: u64,
    inject: Injector,
    /// What the law saw and did every 10 ms of sample time (`control.csv`):
    /// the tracking record of a set without a plant.
    rows: Vec<Sample>,
}

impl Controller<'_> {
    /// The terrain jet at `c`, timed into the `terrain_query` histogram: the
    /// client's answer (cached and expanded, or asked and waited for), else
    /// the last good answer's expansion, else none.
    fn terrain(&mut self, c: Vector2<f64>) -> TerrainChoice {
        let t0 = now_ns();
        let query = self.terrain.jet_at(c.x, c.y);
        let choice = TerrainChoice::of(query, || self.terrain.fallback(c));
        if !matches!(choice, TerrainChoice::Fresh(_)) {
            self.counts.terrain_fallbacks += 1;
        }
        self.terrain_query.record_ns(now_ns() - t0);
        choice
    }

    /// Counts why and publishes a hold.
    fn hold_because(&mut self, ports: &Ports, why: Hold, e: Option<&StateEstimate>) -> Result<()> {
        self.holds.record(why);
        self.hold(ports, e)
    }

    fn hold(&mut self, ports: &Ports, e: Option<&StateEstimate>) -> Result<()> {
        self.seq += 1;
        let now = now_ns();
        let mut w = WrenchRequest {
            header: Header::new(self.seq, now, e.map_or(now, |e| e.header.origin_ns)),
            flags: wrench_flags::HOLD,
            ..WrenchRequest::default()
        };
        if let Some(e) = e {
            w.sample_time_s = e.sample_time_s;
            w.estimate_sequence = e.header.seq;
            w.orientation = e.orientation;
        } else {
            w.orientation = [1.0, 0.0, 0.0, 0.0];
        }
        self.inject
            .send(&ports.wrench, w)
            .context("publishing wrench")?;
        self.last_publish_ns = now_ns();
        ports.wrench_notify.notify().context("notifying wrench")?;
        Ok(())
    }

    /// Path commands: checked, offered to the switch, taken when due at
    /// this cycle's boundary (the integral of the old path is dropped).
    fn take_paths(&mut self, ports: &Ports, t: Option<f64>) -> Result<()> {
        while let Some(s) = ports.paths.receive().context("receiving path command")? {
            let m = *s;
            let check = contract::path_command(&m, self.cfg.check_now());
            if !self.path_inbox.admit(origin(&s), m.header.seq, check) {
                continue;
            }
            if self.governor.is_some() {
                self.paths_governed += 1;
                continue;
            }
            let _ = self.paths.offer(new_path(&m), &self.law);
        }
        while let Some(s) = ports
            .waypoints
            .receive()
            .context("receiving waypoint command")?
        {
            let m = *s;
            let check = rollo_interfaces::waypoints::check(&m, self.cfg.check_now());
            if !self.waypoint_inbox.admit(origin(&s), m.header.seq, check) {
                continue;
            }
            if self.governor.is_some() {
                self.paths_governed += 1;
                continue;
            }
            // Checked: 2 or more waypoints, times strictly increasing.
            if let Ok(path) = WaypointPath::new(&m.waypoints()) {
                let _ = self.paths.offer(
                    NewPath {
                        start_time_s: m.start_time_s,
                        id: m.command_id,
                        reference: NewReference::Trajectory(TrajectoryReference::Waypoints(path)),
                    },
                    &self.law,
                );
            }
        }
        if let Some(t) = t
            && self.paths.at_cycle(t, &mut self.law)
        {
            self.integral = Integrator::default();
            eprintln!(
                "controller: path {} taken at t = {t:.3} s",
                self.paths.active()
            );
        }
        Ok(())
    }

    /// One control cycle on estimate `e` (None: no estimate yet).
    fn cycle(&mut self, ports: &Ports, e: Option<StateEstimate>, now: u64) -> Result<()> {
        self.counts.cycles += 1;
        self.take_paths(ports, e.as_ref().map(|e| e.sample_time_s))?;
        while let Some(s) = ports.rotors.receive().context("receiving rotor command")? {
            let r = *s;
            let check = contract::rotor(
                &r,
                -limits::THRUST_N,
                limits::THRUST_N,
                self.cfg.check_now(),
            );
            if self.rotor_inbox.admit(origin(&s), r.header.seq, check) {
                self.integral
                    .set_saturated(r.flags & rotor_flags::SATURATED != 0);
            }
        }
        let Some(e) = e else {
            return self.hold_because(ports, Hold::NoEstimate, None);
        };
        let valid = contract::all_finite(&e.contact)
            && contract::all_finite(&e.omega)
            && contract::all_finite(&[e.psi, e.sample_time_s])
            && contract::quaternion(&e.orientation).is_ok()
            && e.flags & estimate_flags::ALL_VALID == estimate_flags::ALL_VALID;
        if let Err(why) = self.admission.check(valid, e.header.origin_ns, now) {
            return self.hold_because(ports, why, Some(&e));
        }
        let c = Vector2::new(e.contact[0], e.contact[1]);
        let (jet, fallback) = match self.terrain(c) {
            TerrainChoice::Fresh(j) => (j, false),
            TerrainChoice::Fallback(j) => (j, true),
            TerrainChoice::None => return self.hold_because(ports, Hold::NoTerrain, Some(&e)),
        };
        let Ok(geom) = ContactGeometry::new(c.x, c.y, &jet, self.body.radius, self.margin) else {
            return self.hold_because(ports, Hold::TooConcave, Some(&e));
        };
        let omega = Vector3::from(e.omega);
        let target = match self.governor.as_mut() {
            Some(g) => {
                let t0 = now_ns();
                let v = geom.contact_velocity(&omega);
                let target = g.step(
                    e.sample_time_s,
                    &Measured {
                        theta: Vector3::new(c.x, c.y, e.psi),
                        theta_dot: Vector3::new(v.x, v.y, geom.n.dot(&omega)),
                        omega,
                    },
                );
                self.governor_time.record_ns(now_ns() - t0);
                target
            }
            None => self.law.target_at(self.paths.path_time(e.sample_time_s)),
        };
        self.target = Some(target);
        let out = evaluate_on_estimate(
            &self.law,
            &self.body,
            &geom,
            &e,
            &self.integral.value(),
            &target,
        );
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
        // The cycle ends when the request is published, before the notify:
        // a higher-priority allocator on this core runs inside it.
        self.last_publish_ns = now_ns();
        ports.wrench_notify.notify().context("notifying wrench")?;
        self.lock.controlled(self.counts.cycles, sample_ns(&e));
        self.record(&e, &out, &geom);
        // Off the critical path from here.
        self.integral
            .advance(&out.integral_rate, self.cfg.period_s());
        self.publish_reference(ports, &e)?;
        if self.mode == TerrainQueryMode::Predicted {
            let v = geom.contact_velocity(&omega);
            self.terrain.prefetch(c + v * self.cfg.period_s())?;
        }
        Ok(())
    }

    /// Records the cycle on estimate `e` every 10 ms of sample time: the
    /// estimated state with the law's force and error (no contact force or
    /// thrusts: the controller does not know them).
    fn record(&mut self, e: &StateEstimate, out: &ControlOutput, geom: &ContactGeometry) {
        if !rollo_runtime::record::is_record_time(e.sample_time_s, self.cfg.period_s())
            || self.rows.len() == self.rows.capacity()
        {
            return;
        }
        let progress = self.governor.as_ref().and_then(Governor::progress);
        self.rows.push(Sample {
            t: e.sample_time_s,
            contact: Vector3::from(e.contact),
            centre: Vector3::from(e.centre),
            omega: Vector3::from(e.omega),
            psi: e.psi,
            generalized_force: out.generalized_force,
            error: out.error,
            contact_force: ContactForce {
                lambda: Vector3::repeat(f64::NAN),
                normal: f64::NAN,
                tangential: f64::NAN,
            },
            thrusts: Vector6::repeat(f64::NAN),
            max_curvature: geom.max_curvature,
            unallocated: Vector3::zeros(),
            path_time: progress.map_or(f64::NAN, |p| p.path_time),
            path_rate: progress.map_or(f64::NAN, |p| p.rate),
            events: 0,
        });
    }

    fn publish_reference(&mut self, ports: &Ports, e: &StateEstimate) -> Result<()> {
        let t = e.sample_time_s;
        self.reference_seq += 1;
        let mut r = ControlReference {
            header: Header::new(self.reference_seq, now_ns(), e.header.origin_ns),
            sample_time_s: t,
            ..ControlReference::default()
        };
        match self
            .target
            .unwrap_or_else(|| self.law.target_at(self.paths.path_time(t)))
        {
            Target::AngularVelocity(tgt) => {
                r.mode = 0;
                r.value = tgt.omega.into();
                r.rate = tgt.omega_dot.into();
            }
            Target::Trajectory(tgt) => {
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
                process: process_name(PROCESS.name()),
                handled: c.cycles,
                rejected: self.holds.invalid_estimate
                    + self.est_inbox.rejections.total()
                    + self.rotor_inbox.rejections.total()
                    + self.terrain.answer_rejections.total(),
                stale: self.holds.stale_estimate + self.holds.no_estimate,
                deadline_misses: c.deadline_misses,
                fallbacks: c.terrain_fallbacks,
                latency_us: [s.p50_us, s.p99_us, s.p999_us, s.p9999_us, s.max_us],
            })
            .context("publishing diagnostics")?;
        Ok(())
    }
}

/// The law on an estimate toward `target`: orientation and ω from `e`, the
/// terrain from `geom`.
pub fn evaluate_on_estimate(
    law: &Law,
    body: &Body,
    geom: &ContactGeometry,
    e: &StateEstimate,
    integral: &Vector3<f64>,
    target: &Target,
) -> ControlOutput {
    let q = UnitQuaternion::new_normalize(Quaternion::new(
        e.orientation[0],
        e.orientation[1],
        e.orientation[2],
        e.orientation[3],
    ));
    let omega = Vector3::from(e.omega);
    let terms = body.terms(geom, &q, &omega);
    law.evaluate_target(
        body,
        &LawInput {
            t: e.sample_time_s,
            geom,
            q: &q,
            omega: &omega,
            psi: e.psi,
            integral,
        },
        &terms,
        target,
    )
}

/// The scenario time an estimate is for (ns), as the estimator lock counts
/// samples (a checked estimate's time is finite and not negative).
fn sample_ns(e: &StateEstimate) -> u64 {
    (e.sample_time_s * 1e9).round() as u64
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
        estimate_sequence: e.header.seq,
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
        contact_force_per_generalized_force: {
            let c = out.contact_force_per_generalized_force;
            [0, 1, 2].map(|i| [c[(i, 0)], c[(i, 1)], c[(i, 2)]])
        },
    }
}

/// The path a checked [`PathCommand`] asks for ([`path_kind`]).
pub fn new_path(m: &PathCommand) -> NewPath {
    let p = m.parameters;
    let reference = match m.kind {
        path_kind::CIRCLE => NewReference::Trajectory(TrajectoryReference::Circle {
            centre: [p[0], p[1]],
            radius: p[2],
            rate: p[3],
            phase: p[4],
        }),
        path_kind::FIGURE_EIGHT => NewReference::Trajectory(TrajectoryReference::FigureEight {
            centre: [p[0], p[1]],
            half_width: p[2],
            height: p[3],
            rate: p[4],
        }),
        _ => NewReference::AngularVelocity(AngularVelocityReference::Constant {
            omega: [p[0], p[1], p[2]],
        }),
    };
    NewPath {
        start_time_s: m.start_time_s,
        id: m.command_id,
        reference,
    }
}

/// Runs the controller until termination.
pub fn run(cfg: &RunConfig) -> Result<()> {
    let started = now_ns();
    let scenario = cfg.scenario()?;
    let realtime = rollo_runtime::rt::apply(&cfg.deployment.plan(PROCESS));
    let node = SetNode::new(&cfg.prefix, PROCESS.name())?;
    let est_sub = node.subscriber::<StateEstimate>(topics::ESTIMATE)?;
    let est_listener = node.chain_listener(topics::ESTIMATE, cfg.deployment.events)?;
    let ports = Ports {
        wrench: node.publisher::<WrenchRequest>(topics::WRENCH)?,
        wrench_notify: node.chain_notifier(topics::WRENCH, cfg.deployment.events)?,
        reference: node.publisher::<ControlReference>(topics::REFERENCE)?,
        diagnostics: node.publisher::<Diagnostics>(topics::DIAGNOSTICS)?,
        rotors: node.subscriber::<RotorCommand>(topics::ROTORS)?,
        paths: node.subscriber::<PathCommand>(topics::PATH_COMMAND)?,
        waypoints: node.subscriber::<WaypointCommand>(rollo_interfaces::waypoints::TOPIC)?,
    };
    let cc = &cfg.deployment.controller;
    let terrain = TerrainClient::open(
        &node,
        TerrainClientConfig {
            radius: scenario.body.radius,
            // Exact mode asks for every point; predicted mode expands the
            // answer to the point it prefetched.
            reuse_distance: match cc.terrain_query {
                TerrainQueryMode::Predicted => cc.max_taylor_distance_m,
                TerrainQueryMode::Exact => 0.0,
            },
            fallback_distance: cc.max_taylor_distance_m,
            deadline_us: cc.terrain_deadline_us,
            lockstep: cfg.lockstep,
        },
    )?;
    let mut ctl = Controller {
        cfg,
        body: scenario.body,
        law: scenario.law.clone(),
        governor: scenario
            .governor
            .map(|settings| Governor::new(&scenario.law, scenario.body, settings)),
        governor_time: Latency::new(),
        target: None,
        margin: scenario.concavity_margin,
        mode: cc.terrain_query,
        terrain,
        integral: Integrator::default(),
        lock: EstimatorLock::new(cc.stale_estimate_cycles, cfg.period_ns()),
        admission: Admission {
            stale_ns: cc.stale_estimate_cycles * cfg.period_ns(),
            lockstep: cfg.lockstep,
        },
        holds: HoldCounts::default(),
        last_publish_ns: 0,
        seq: 0,
        diagnostics_seq: 0,
        reference_seq: 0,
        counts: Counts::default(),
        wake: Latency::new(),
        cycle: Latency::new(),
        terrain_query: Latency::new(),
        est_inbox: Inbox::default(),
        rotor_inbox: Inbox::default(),
        path_inbox: Inbox::default(),
        waypoint_inbox: Inbox::default(),
        paths: PathSwitch::default(),
        paths_governed: 0,
        inject: Injector::default(),
        rows: Vec::with_capacity(cfg.steps() as usize / 10 + 2),
    };
    let epoch = ready_and_wait_for_start(PROCESS.name())?;
    // The governor's speed envelope, from the terrain-map server's jets
    // along the path (every set member is up now), before the first cycle.
    if let Some(g) = ctl.governor.as_mut() {
        let samples = g.prepare(
            &mut ctl.terrain,
            scenario.concavity_margin,
            scenario.duration,
        );
        eprintln!("controller: governor envelope from {samples} terrain jets along the path");
    }
    ctl.inject = Injector::new(&cfg.deployment.faults, topics::WRENCH, epoch);
    let diag_every = (0.1 / cfg.period_s()).round().max(1.0) as u64;
    let mut latest: Option<StateEstimate> = None;
    if cfg.lockstep {
        while !terminating() {
            wait_chain_until(&est_listener, u64::MAX);
            while let Some(s) = est_sub.receive().context("receiving estimate")? {
                let e = *s;
                let woke = now_ns();
                let check = contract::estimate(&e, rollo_interfaces::validate::Now::lockstep(woke));
                if !ctl.est_inbox.admit(origin(&s), e.header.seq, check) {
                    continue;
                }
                if !ctl
                    .lock
                    .accept(e.estimator_id, sample_ns(&e), woke, ctl.counts.cycles)
                {
                    continue;
                }
                ctl.cycle(&ports, Some(e), woke)?;
                ctl.cycle.record_ns(ctl.last_publish_ns - woke);
                if ctl.counts.cycles.is_multiple_of(diag_every) {
                    ctl.diagnostics(&ports)?;
                }
            }
        }
    } else if cc.trigger == ControllerTrigger::Estimate {
        // Sensor-synchronous: woken by each estimate's event, once. The
        // watchdog is an absolute deadline: the next sample's expected time
        // (the last estimate's origin + one period) plus the allowance.
        let period = cfg.period_ns();
        let allowance = cc.estimate_deadline_us * 1000;
        let mut deadline = epoch + period + allowance;
        while !terminating() {
            if now_ns() < deadline {
                wait_chain_until(&est_listener, deadline);
            }
            let woke = now_ns();
            let mut fresh = None;
            while let Some(s) = est_sub.receive().context("receiving estimate")? {
                let e = *s;
                let check = contract::estimate(&e, woke);
                if !ctl.est_inbox.admit(origin(&s), e.header.seq, check) {
                    continue;
                }
                if ctl
                    .lock
                    .accept(e.estimator_id, sample_ns(&e), woke, ctl.counts.cycles)
                {
                    if fresh.is_some() {
                        // Two estimates for one wake-up: the older is skipped.
                        ctl.counts.skipped_cycles += 1;
                    }
                    fresh = Some(e);
                }
            }
            match fresh {
                Some(e) => {
                    // Publish → woken: the hop's wake latency.
                    ctl.wake.record_ns(woke.saturating_sub(e.header.publish_ns));
                    latest = Some(e);
                    ctl.cycle(&ports, latest, woke)?;
                    let published = ctl.last_publish_ns;
                    ctl.cycle.record_ns(published - woke);
                    // The plant takes the command at its next tick.
                    if published > e.header.origin_ns + period {
                        ctl.counts.deadline_misses += 1;
                    }
                    // Never earlier than half a period from now: an
                    // estimate of an old sample must not start a burst of
                    // holds (at most one hold per period, whatever the
                    // origins say).
                    deadline = (e.header.origin_ns + period + allowance).max(woke + period / 2);
                }
                None if woke >= deadline => {
                    // No estimate by the deadline: hold, as for a stale one,
                    // and keep the rate (the next deadline one period on).
                    ctl.counts.estimate_deadline_holds += 1;
                    ctl.counts.cycles += 1;
                    // Never one yet (an estimator left out and not yet
                    // replaced) is not a stale one.
                    let why = if latest.is_some() {
                        Hold::StaleEstimate
                    } else {
                        Hold::NoEstimate
                    };
                    ctl.hold_because(&ports, why, latest.as_ref())?;
                    deadline = (deadline + period).max(woke + period / 2);
                }
                // An event without an admitted estimate (refused, or from an
                // estimator not in control): wait again, same deadline.
                None => continue,
            }
            if ctl.counts.cycles.is_multiple_of(diag_every) {
                ctl.diagnostics(&ports)?;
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
                if !ctl.est_inbox.admit(origin(&s), e.header.seq, check) {
                    continue;
                }
                if ctl.lock.accept(
                    e.estimator_id,
                    sample_ns(&e),
                    tick.woke_ns,
                    ctl.counts.cycles,
                ) {
                    latest = Some(e);
                    fresh = true;
                }
            }
            if !fresh && latest.is_some() {
                ctl.counts.repeated_estimates += 1;
            }
            ctl.cycle(&ports, latest, tick.woke_ns)?;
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
    let (h, l) = (ctl.holds, ctl.lock.counts());
    let mut inputs: InputRefusals = ctl
        .est_inbox
        .counters("estimate")
        .chain(ctl.rotor_inbox.counters("rotors"))
        .chain(ctl.path_inbox.counters("path_command"))
        .chain(ctl.waypoint_inbox.counters("waypoint_command"))
        .collect();
    for (reason, v) in ctl.terrain.answer_rejections.named() {
        if reason != "sequence_gaps" {
            inputs.insert(format!("input.terrain_answer.{reason}"), v);
        }
    }
    let progress = ctl.governor.as_ref().and_then(Governor::progress);
    let mut r = ServiceResult::new(PROCESS.name(), realtime);
    r.set_counts(&ControllerCounts {
        cycles: c.cycles,
        deadline_misses: c.deadline_misses,
        skipped_cycles: c.skipped_cycles,
        holds_no_estimate: h.no_estimate,
        holds_stale_estimate: h.stale_estimate,
        holds_invalid_estimate: h.invalid_estimate,
        holds_no_terrain: h.no_terrain,
        holds_too_concave: h.too_concave,
        terrain_fallbacks: c.terrain_fallbacks,
        terrain_predicted_hits: ctl.terrain.taylor_hits,
        terrain_exact_queries: ctl.terrain.exact_queries,
        repeated_estimates: c.repeated_estimates,
        estimate_deadline_holds: c.estimate_deadline_holds,
        estimator_switches: l.switches,
        conflicting_estimates: l.conflicting,
        last_gap_cycles: l.last_gap_cycles,
        max_gap_cycles: l.max_gap_cycles,
        max_recovery_cycles: l.max_recovery_cycles,
        max_recovery_samples: l.max_recovery_samples,
        active_estimator_id: u64::from(ctl.lock.active().unwrap_or(0)),
        period_ns: cfg.period_ns(),
        paths_taken: ctl.paths.taken,
        paths_refused_wrong_law: ctl.paths.wrong_law,
        paths_refused_in_the_past: ctl.paths.in_the_past,
        paths_superseded: ctl.paths.superseded,
        paths_refused_governed: ctl.paths_governed,
        active_path_id: u64::from(ctl.paths.active()),
        faults_injected: ctl.inject.injected,
        // When the transition ended, in µs of sample time (the report's
        // path error counts from there).
        governor_transition_end_us: progress
            .map(|p| (p.transition_end * 1e6).round().max(0.0) as u64),
        inputs,
    });
    r.histogram("wake", &ctl.wake);
    r.histogram("cycle", &ctl.cycle);
    r.histogram("terrain_query", &ctl.terrain_query);
    r.histogram("terrain_turnaround", &ctl.terrain.turnaround);
    if progress.is_some() {
        r.histogram("governor", &ctl.governor_time);
    }
    rollo_runtime::record::write_csv(&cfg.out_dir.join("control.csv"), &ctl.rows)?;
    r.write(&cfg.out_dir, started)
}
