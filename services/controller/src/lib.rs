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
use rollo_runtime::record::{Overflow, RecordStream};
use rollo_runtime::service::ProcessContext;
use rollo_runtime::terrain::{TerrainClient, TerrainClientConfig};

/// This process of the set.
pub const PROCESS: Process = Process::Controller;

mod convert;
mod run;
pub use convert::{evaluate_on_estimate, new_path, wrench_request};
pub use run::run;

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
    rows: RecordStream<Sample>,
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
        if !rollo_runtime::record::is_record_time(e.sample_time_s, self.cfg.period_s()) {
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

rollo_runtime::service!(
    /// The controller as a process of the set.
    ControllerService,
    PROCESS,
    run
);
