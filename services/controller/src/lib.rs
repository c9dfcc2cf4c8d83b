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
    Admission, Decision, EstimateGate, EstimatorLock, Hold, HoldCounts, Integrator, NewPath,
    NewReference, PathSwitch, TerrainChoice, Trigger,
};
use rollo_interfaces::validate::{self as contract, Inbox, limits};
use rollo_interfaces::{
    ControlReference, Diagnostics, Header, PathCommand, RotorCommand, StateEstimate,
    WaypointCommand, WrenchRequest, coordinates, path_kind, process_name, rotor_flags, topics,
    wrench_flags,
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
use rollo_runtime::ipc::{ChainNotify, Pub, wait_chain_until};
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::process::Process;
use rollo_runtime::service::ProcessContext;
use rollo_runtime::terrain::{TerrainClient, TerrainClientConfig};

/// This process of the set.
pub const PROCESS: Process = Process::Controller;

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
    /// Estimate admission, the lock, the cycle decisions and their counts.
    gate: EstimateGate,
    holds: HoldCounts,
    /// When the last wrench request was published (ns).
    last_publish_ns: u64,
    seq: u64,
    /// Diagnostics published (their own sequence, +1 per message).
    diagnostics_seq: u64,
    /// References published (their own sequence: holds publish none).
    reference_seq: u64,
    /// Cycles without a fresh terrain jet.
    terrain_fallbacks: u64,
    wake: Latency,
    cycle: Latency,
    terrain_query: Latency,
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
            self.terrain_fallbacks += 1;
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

    /// One control cycle as the gate decided it: the law on an admitted
    /// estimate, or a hold.
    fn cycle(&mut self, ports: &Ports, d: Decision) -> Result<()> {
        let t = match &d {
            Decision::Control(e) | Decision::Hold(_, Some(e)) => Some(e.sample_time_s),
            Decision::Hold(_, None) => None,
        };
        self.take_paths(ports, t)?;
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
        let e = match d {
            Decision::Control(e) => e,
            Decision::Hold(why, e) => return self.hold_because(ports, why, e.as_ref()),
        };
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
        self.gate.controlled(&e);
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
        let c = self.gate.counts();
        ports
            .diagnostics
            .send_copy(Diagnostics {
                header: Header::new(self.diagnostics_seq, now_ns(), 0),
                process: process_name(PROCESS.name()),
                handled: c.cycles,
                rejected: self.holds.invalid_estimate
                    + self.gate.inbox().rejections.total()
                    + self.rotor_inbox.rejections.total()
                    + self.terrain.answer_rejections.total(),
                stale: self.holds.stale_estimate + self.holds.no_estimate,
                deadline_misses: c.deadline_misses,
                fallbacks: self.terrain_fallbacks,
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

/// The deployment's estimate gate, its first deadline one period after `epoch_ns`.
fn gate(cfg: &RunConfig, epoch_ns: u64) -> EstimateGate {
    let cc = &cfg.deployment.controller;
    let period_ns = cfg.period_ns();
    let trigger = if cfg.lockstep {
        Trigger::Lockstep
    } else if cc.trigger == ControllerTrigger::Estimate {
        Trigger::Estimate {
            period_ns,
            allowance_ns: cc.estimate_deadline_us * 1000,
        }
    } else {
        Trigger::FixedRate { period_ns }
    };
    EstimateGate::new(
        trigger,
        EstimatorLock::new(cc.stale_estimate_cycles, period_ns),
        Admission {
            stale_ns: cc.stale_estimate_cycles * period_ns,
            lockstep: cfg.lockstep,
        },
        epoch_ns,
    )
}

rollo_runtime::service!(
    /// The controller as a process of the set.
    ControllerService,
    PROCESS,
    run
);

/// Runs the controller until termination.
pub fn run(ctx: &ProcessContext) -> Result<()> {
    let cfg = &ctx.cfg;
    let node = &ctx.node;
    let scenario = cfg.scenario()?;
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
        node,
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
        gate: gate(cfg, 0),
        holds: HoldCounts::default(),
        last_publish_ns: 0,
        seq: 0,
        diagnostics_seq: 0,
        reference_seq: 0,
        terrain_fallbacks: 0,
        wake: Latency::new(),
        cycle: Latency::new(),
        terrain_query: Latency::new(),
        rotor_inbox: Inbox::default(),
        path_inbox: Inbox::default(),
        waypoint_inbox: Inbox::default(),
        paths: PathSwitch::default(),
        paths_governed: 0,
        inject: Injector::default(),
        rows: Vec::with_capacity(cfg.steps() as usize / 10 + 2),
    };
    let epoch = ctx.wait_for_start()?;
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
    ctl.gate = gate(cfg, epoch);
    let diag_every = (0.1 / cfg.period_s()).round().max(1.0) as u64;
    let period = cfg.period_ns();
    // Runs the decided cycle, times it from the wake-up, counts a miss.
    let run_cycle = |ctl: &mut Controller, d: Decision, woke: u64| -> Result<()> {
        ctl.cycle(&ports, d)?;
        let published = ctl.last_publish_ns;
        ctl.cycle.record_ns(published - woke);
        ctl.gate.published(published);
        if ctl.gate.counts().cycles.is_multiple_of(diag_every) {
            ctl.diagnostics(&ports)?;
        }
        Ok(())
    };
    if cfg.lockstep || cc.trigger == ControllerTrigger::Estimate {
        // Woken by each estimate's event (lockstep: a cycle for each; else
        // the newest of a wake-up), with the gate's watchdog deadline as an
        // absolute one.
        while !terminating() {
            let by = ctl.gate.wake_by_ns();
            if now_ns() < by {
                wait_chain_until(&est_listener, by);
            }
            let woke = now_ns();
            let mut taken_publish_ns = None;
            while let Some(s) = est_sub.receive().context("receiving estimate")? {
                let now = now_ns();
                if !ctl.gate.offer(origin(&s), &s, now) {
                    continue;
                }
                if ctl.gate.per_estimate() {
                    if let Some(d) = ctl.gate.decide(now, None) {
                        run_cycle(&mut ctl, d, now)?;
                    }
                } else {
                    taken_publish_ns = Some(s.header.publish_ns);
                }
            }
            if ctl.gate.per_estimate() {
                continue;
            }
            if let Some(p) = taken_publish_ns {
                // Publish → woken: the hop's wake latency.
                ctl.wake.record_ns(woke.saturating_sub(p));
            }
            // None: an event without a taken estimate (refused, or from an
            // estimator not in control) before the deadline; wait again.
            if let Some(d) = ctl.gate.decide(woke, None) {
                run_cycle(&mut ctl, d, woke)?;
            }
        }
    } else {
        let mut clock = FixedRate::new(epoch, period, cc.phase_us * 1000, cc.spin_margin_us * 1000);
        while let Some(tick) = clock.wait() {
            ctl.wake.record_ns(tick.lateness_ns());
            ctl.gate.ticks_skipped(tick.skipped);
            while let Some(s) = est_sub.receive().context("receiving estimate")? {
                ctl.gate.offer(origin(&s), &s, now_ns());
            }
            // The plant's tick this cycle answers: the clock's, less the phase.
            let plant_tick = tick.deadline_ns - cc.phase_us * 1000;
            if let Some(d) = ctl.gate.decide(tick.woke_ns, Some(plant_tick)) {
                run_cycle(&mut ctl, d, tick.woke_ns)?;
            }
        }
    }
    let c = ctl.gate.counts();
    let (h, l) = (ctl.holds, ctl.gate.lock().counts());
    let mut inputs: InputRefusals = ctl
        .gate
        .inbox()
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
    let mut r = ctx.result();
    r.set_counts(&ControllerCounts {
        cycles: c.cycles,
        deadline_misses: c.deadline_misses,
        skipped_cycles: c.skipped_cycles,
        holds_no_estimate: h.no_estimate,
        holds_stale_estimate: h.stale_estimate,
        holds_invalid_estimate: h.invalid_estimate,
        holds_no_terrain: h.no_terrain,
        holds_too_concave: h.too_concave,
        terrain_fallbacks: ctl.terrain_fallbacks,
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
        active_estimator_id: u64::from(ctl.gate.lock().active().unwrap_or(0)),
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
    Ok(ctx.write(r)?)
}
