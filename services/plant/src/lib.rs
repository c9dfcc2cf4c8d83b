//! The plant process: the model's rolling sphere standing in for the robot.
//!
//! Publishes, every period, an [`ImuSample`] (gyro and accelerometer in the
//! body frame, with the configured bias and noise) and the [`TrueState`];
//! every `fix_rate_hz` a [`PositionFix`] (centre and orientation, with the
//! configured noise). Consumes [`RotorCommand`]s: the thrusts f of step k
//! give the generalized force τ = B(x_k)ᵀ A(q_k) f, held over the step (the
//! zero-order hold of `rollo sim --control-rate`).
//!
//! Two modes:
//! - **real time**: its own fixed-rate clock. At tick k+1 it takes the newest
//!   rotor command; if it answers sample k (same origin stamp) the step from
//!   k to k+1 uses it, else the previous command is held and the late
//!   command counted. With `plant.command_wait_us` it first waits that long
//!   past the tick for it (paced: runs over links of different latency then
//!   step the same commands).
//! - **lockstep**: it advances one step when the rotor command for its
//!   current sample arrives: deterministic, and as fast as the chain.
//!
//! It writes `trajectory.csv` (the columns of `rollo sim`, from the true
//! state) and `truth.csv` while it runs, and `plant.json` at the stop,
//! into the run folder.

use std::time::Duration;

use anyhow::{Context, Result, bail};
use nalgebra::{UnitQuaternion, Vector3};
use rollo_interfaces::validate::{self as contract, Inbox, limits};
use rollo_interfaces::{Header, ImuSample, PositionFix, RotorCommand, TrueState, topics};
use rollo_model::plant::Plant;
use rollo_model::robot::{CommandWatchdog, SensorModel, SimulatedRobot};
use rollo_model::simulation::Sample;
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::config::RunConfig;
use rollo_runtime::counts::PlantCounts;
use rollo_runtime::faults::Injector;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::origin;
use rollo_runtime::ipc::{ChainNotify, Pub, wait_event_until};
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::process::Process;
use rollo_runtime::record::{Overflow, PoseRow, RecordStream};
use rollo_runtime::service::ProcessContext;

/// This process of the set.
pub const PROCESS: Process = Process::Plant;

/// How long lockstep waits for a rotor command before declaring the chain dead.
const LOCKSTEP_TIMEOUT: Duration = Duration::from_secs(10);

struct PlantProcess<'a> {
    cfg: &'a RunConfig,
    robot: SimulatedRobot,
    seq: u64,
    fix_seq: u64,
    last_origin_ns: u64,
    late: u64,
    /// Ticks that waited for their command (`plant.command_wait_us`).
    waited_ticks: u64,
    /// How long they waited.
    command_wait: Latency,
    stalled: u64,
    step_time: Latency,
    /// Rotor commands admitted by the contract's checks.
    rotor_inbox: Inbox,
    /// Thrust range a command must stay inside (N): the rotors' bounds, or
    /// the contract's limit with ideal actuators.
    thrust_range: (f64, f64),
    /// The rotors' staleness rule.
    watchdog: CommandWatchdog,
    /// Ticks stepped under the rotors' failsafe (lower bound) because the
    /// commands went stale.
    failsafe_ticks: u64,
    /// Ticks stepped, on a resume, for the time the plant was down.
    resumed_ticks: u64,
    imu_inject: Injector,
    fix_inject: Injector,
    /// `trajectory.csv`, written while the run goes.
    trajectory: RecordStream<Sample>,
    /// `truth.csv`, likewise.
    truth: RecordStream<PoseRow>,
}

/// The state a restarted plant continues from: the launcher writes it as
/// `plant.resume.json` in the run folder from the last true state it heard,
/// and the plant takes (and removes) it at start.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct Resume {
    /// Plant step of the state (count).
    pub step: u64,
    /// Contact point [x_C, y_C] (m, inertial).
    pub contact: [f64; 2],
    /// Orientation [w, x, y, z], body to inertial.
    pub orientation: [f64; 4],
    /// Angular velocity ω (rad/s, inertial).
    pub omega: [f64; 3],
    /// Spin about the normal ψ (rad).
    pub psi: f64,
}

impl Resume {
    /// The file in run folder `dir`.
    pub fn path(dir: &std::path::Path) -> std::path::PathBuf {
        dir.join("plant.resume.json")
    }

    /// The resume state of a true-state message.
    pub fn of(t: &TrueState) -> Self {
        Self {
            step: t.step,
            contact: [t.contact[0], t.contact[1]],
            orientation: t.orientation,
            omega: t.omega,
            psi: t.psi,
        }
    }
}

impl PlantProcess<'_> {
    /// The newest rotor command on `sub` that passes the contract's checks
    /// (every one received is checked and counted).
    fn receive_commands(
        &mut self,
        sub: &rollo_runtime::ipc::Sub<RotorCommand>,
    ) -> Result<Option<RotorCommand>> {
        let (lo, hi) = self.thrust_range;
        let mut newest = None;
        while let Some(s) = sub.receive().context("receiving rotor command")? {
            let c = *s;
            let check = contract::rotor(&c, lo, hi, self.cfg.check_now());
            if self.rotor_inbox.admit(origin(&s), c.header.seq, check) {
                self.watchdog.fed(now_ns());
                newest = Some(c);
            }
        }
        Ok(newest)
    }

    /// Counts for the `diagnostics` service (10 Hz).
    fn diagnostics(&self, p: &Pub<rollo_interfaces::Diagnostics>) -> Result<()> {
        let s = self.step_time.summary();
        p.send_copy(rollo_interfaces::Diagnostics {
            header: Header::new(self.robot.step / 100, now_ns(), 0),
            process: rollo_interfaces::process_name(PROCESS.name()),
            handled: self.robot.step,
            rejected: self.rotor_inbox.rejections.total(),
            stale: self.late,
            deadline_misses: self.stalled,
            fallbacks: self.failsafe_ticks,
            latency_us: [s.p50_us, s.p99_us, s.p999_us, s.p9999_us, s.max_us],
        })
        .context("publishing diagnostics")?;
        Ok(())
    }

    /// The run is over but its last row (the command answering the last
    /// sample) is not recorded yet.
    fn last_row_pending(&self) -> bool {
        self.robot.done() && self.robot.record_pending()
    }

    /// Without a fresh command for `stale_command_cycles`, the rotors fall
    /// to their lower bound (the ESCs' failsafe).
    fn failsafe_if_stale(&mut self, now: u64) {
        if self.watchdog.stale(now) {
            self.robot.failsafe();
            self.failsafe_ticks += 1;
        }
    }
}

impl PlantProcess<'_> {
    /// Publishes the sensors and the truth of the current state.
    fn publish(
        &mut self,
        imu: &Pub<ImuSample>,
        fix: &Pub<PositionFix>,
        truth: &Pub<TrueState>,
        notify: &ChainNotify,
        done: bool,
    ) -> Result<()> {
        let x = self.robot.sense()?;
        let origin = now_ns();
        self.last_origin_ns = origin;
        self.seq += 1;
        let header = Header::new(self.seq, origin, origin);
        let qv = |q: &UnitQuaternion<f64>| [q.w, q.i, q.j, q.k];
        let pc = &self.cfg.deployment.plant;
        if let Some(f) = x.fix {
            self.fix_seq += 1;
            self.fix_inject
                .send(
                    fix,
                    PositionFix {
                        // Its own sequence, +1 per fix (as every publisher's); the
                        // time of the sample it belongs to is the shared origin.
                        header: Header::new(self.fix_seq, origin, origin),
                        sample_time_s: x.t,
                        position: f.position.into(),
                        orientation: qv(&f.orientation),
                        position_std_m: pc.fix_position_std,
                        orientation_std_rad: pc.fix_orientation_std,
                        has_orientation: 1,
                        reserved: 0,
                    },
                )
                .context("publishing position fix")?;
        }
        let t = &x.truth;
        truth
            .send_copy(TrueState {
                header,
                sample_time_s: x.t,
                step: x.step,
                contact: t.contact.into(),
                centre: t.centre.into(),
                orientation: qv(&t.q),
                omega: t.omega.into(),
                contact_velocity: t.contact_velocity.into(),
                psi: t.psi,
                normal_force: t.normal_force,
                tangential_force: t.tangential_force,
                done: u32::from(done),
                reserved: 0,
            })
            .context("publishing true state")?;
        self.imu_inject
            .send(
                imu,
                ImuSample {
                    header,
                    sample_time_s: x.t,
                    gyro: x.gyro.into(),
                    accel: x.specific_force.into(),
                },
            )
            .context("publishing IMU sample")?;
        notify.notify().context("notifying the IMU event")?;
        Ok(())
    }

    /// Takes rotor command `cmd` (if any) as the input of the step from the
    /// current sample and steps.
    fn apply_and_step(&mut self, cmd: Option<RotorCommand>) -> Result<()> {
        if let Some(c) = cmd {
            self.robot.command(&c.thrust, &c.unallocated);
        }
        let t0 = now_ns();
        let stepping = !self.robot.done();
        let record = self.robot.step()?;
        if stepping {
            self.step_time.record_ns(now_ns() - t0);
        }
        if let Some(r) = record {
            let (t, x) = (r.sample.t, r.truth);
            self.trajectory.push(r.sample);
            self.truth.push(PoseRow {
                t,
                centre: x.centre.into(),
                q: [x.q.w, x.q.i, x.q.j, x.q.k],
                omega: x.omega.into(),
                contact_velocity: x.contact_velocity.into(),
            });
        }
        Ok(())
    }
}

rollo_runtime::service!(
    /// The simulated robot as a process of the set.
    PlantService,
    PROCESS,
    run
);

/// Runs the plant process until the run ends or termination.
pub fn run(ctx: &ProcessContext) -> Result<()> {
    let cfg = &ctx.cfg;
    let node = &ctx.node;
    let scenario = cfg.scenario()?;
    let imu_pub = node.publisher::<ImuSample>(topics::IMU)?;
    let fix_pub = node.publisher::<PositionFix>(topics::POSITION)?;
    let truth_pub = node.publisher::<TrueState>(topics::TRUTH)?;
    let imu_notify = node.chain_notifier(topics::IMU, cfg.deployment.events)?;
    let rotor_sub = node.subscriber::<RotorCommand>(topics::ROTORS)?;
    let rotor_listener = node.listener(topics::ROTORS)?;
    let diag_pub = node.publisher::<rollo_interfaces::Diagnostics>(topics::DIAGNOSTICS)?;

    let pc = &cfg.deployment.plant;
    let rate = 1.0 / cfg.period_s();
    let state = scenario.initial_state()?;
    let mut plant = Plant::new(
        // The true body: the scenario's `[plant]` where it differs from the
        // controller's model.
        scenario.true_body(),
        scenario.terrain.clone(),
        state,
        cfg.period_s() / f64::from(pc.substeps),
    );
    plant.concavity_margin = scenario.concavity_margin;
    let sensors = SensorModel {
        gyro_noise_std: pc.gyro_noise_std,
        gyro_bias: pc.gyro_bias,
        accel_noise_std: pc.accel_noise_std,
        accel_bias: pc.accel_bias,
        fix_position_std: pc.fix_position_std,
        fix_orientation_std: pc.fix_orientation_std,
        fix_every: (rate / pc.fix_rate_hz).round().max(1.0) as u64,
        seed: pc.seed,
    };
    // Real time drops record rows rather than wait for a disk; lockstep
    // keeps every row.
    let overflow = Overflow::for_run(cfg.lockstep);
    let mut p = PlantProcess {
        cfg,
        robot: SimulatedRobot::new(
            plant,
            scenario.law.clone(),
            scenario.rotors,
            sensors,
            cfg.period_s(),
            cfg.steps(),
        )
        .with_friction(scenario.friction)
        .with_rotors(
            scenario.true_rotors().response,
            scenario.true_rotors().gains,
        ),
        seq: 0,
        fix_seq: 0,
        last_origin_ns: 0,
        late: 0,
        waited_ticks: 0,
        command_wait: Latency::new(),
        stalled: 0,
        step_time: Latency::new(),
        rotor_inbox: Inbox::default(),
        thrust_range: match scenario.actuation {
            rollo_model::simulation::Actuation::Bounded(_) => {
                (scenario.rotors.thrust_min, scenario.rotors.thrust_max)
            }
            rollo_model::simulation::Actuation::Ideal => (-limits::THRUST_N, limits::THRUST_N),
        },
        watchdog: CommandWatchdog::new(pc.stale_command_cycles * cfg.period_ns()),
        failsafe_ticks: 0,
        resumed_ticks: 0,
        imu_inject: Injector::default(),
        fix_inject: Injector::default(),
        trajectory: RecordStream::create(&cfg.out_dir.join("trajectory.csv"), overflow)?,
        truth: RecordStream::create(&cfg.out_dir.join("truth.csv"), overflow)?,
    };
    let resume_file = Resume::path(&cfg.out_dir);
    let resume = if !cfg.lockstep && resume_file.exists() {
        let text = std::fs::read_to_string(&resume_file)
            .with_context(|| format!("reading {}", resume_file.display()))?;
        let r: Resume = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a plant state", resume_file.display()))?;
        std::fs::remove_file(&resume_file)
            .with_context(|| format!("removing {}", resume_file.display()))?;
        p.robot.plant.state = rollo_model::plant::PlantState {
            contact: nalgebra::Vector2::from(r.contact),
            q: UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                r.orientation[0],
                r.orientation[1],
                r.orientation[2],
                r.orientation[3],
            )),
            omega: Vector3::from(r.omega),
            psi: r.psi,
        };
        p.robot.plant.t = r.step as f64 * cfg.period_s();
        p.robot.step = r.step;
        Some(r)
    } else {
        None
    };
    let epoch = ctx.wait_for_start()?;
    p.imu_inject = Injector::new(&cfg.deployment.faults, topics::IMU, epoch);
    p.fix_inject = Injector::new(&cfg.deployment.faults, topics::POSITION, epoch);
    let steps = cfg.steps();
    let mut failure = None;
    if cfg.lockstep {
        rollo_runtime::clock::sleep_until(epoch);
        p.publish(&imu_pub, &fix_pub, &truth_pub, &imu_notify, false)?;
        'outer: loop {
            // Wait for the command that answers the current sample.
            let waited = now_ns();
            let cmd = loop {
                if terminating() {
                    break 'outer;
                }
                let found = p
                    .receive_commands(&rotor_sub)?
                    .filter(|c| c.header.origin_ns == p.last_origin_ns);
                if found.is_some() {
                    break found;
                }
                if now_ns() - waited > LOCKSTEP_TIMEOUT.as_nanos() as u64 {
                    failure = Some(format!(
                        "lockstep: no rotor command for step {} within {:?}: is the chain alive?",
                        p.robot.step, LOCKSTEP_TIMEOUT
                    ));
                    break 'outer;
                }
                if !wait_event_until(&rotor_listener, now_ns() + 100_000_000) {
                    // Nothing yet: a consumer may have joined late; give it
                    // the current sample and wake it.
                    rollo_runtime::ipc::deliver_history(&fix_pub);
                    rollo_runtime::ipc::deliver_history(&imu_pub);
                    imu_notify.notify().context("notifying the IMU event")?;
                }
            };
            let last = p.robot.done();
            p.apply_and_step(cmd)?;
            if last {
                break;
            }
            let done = p.robot.done();
            p.publish(&imu_pub, &fix_pub, &truth_pub, &imu_notify, done)?;
        }
    } else {
        let mut clock = FixedRate::new(epoch, cfg.period_ns(), 0, 0);
        let wait_ns = cfg.deployment.plant.command_wait_us * 1000;
        if let Some(first) = clock.wait() {
            if resume.is_some() {
                // The world went on while the plant was down: step that
                // time under the rotors' failsafe, publishing nothing.
                p.robot.failsafe();
                while p.robot.step < first.index.min(steps) {
                    p.resumed_ticks += 1;
                    p.apply_and_step(None)?;
                }
            }
            p.publish(&imu_pub, &fix_pub, &truth_pub, &imu_notify, false)?;
            while let Some(tick) = clock.wait() {
                // The world does not stop when the computer stalls: ticks the
                // plant slept through are stepped now, under the command in force.
                for _ in 0..tick.skipped {
                    if p.robot.done() {
                        break;
                    }
                    p.stalled += 1;
                    p.apply_and_step(None)?;
                    p.publish(&imu_pub, &fix_pub, &truth_pub, &imu_notify, false)?;
                }
                let mut newest = p.receive_commands(&rotor_sub)?;
                if wait_ns > 0 && (!p.robot.done() || p.last_row_pending()) {
                    // Paced: wait (blocking, to an absolute deadline before
                    // the next tick) for the command answering the sample.
                    let until = clock.deadline_of(tick.index) + wait_ns;
                    let since = now_ns();
                    let mut waited = false;
                    while newest.is_none_or(|c| c.header.origin_ns != p.last_origin_ns)
                        && now_ns() < until
                        && !terminating()
                    {
                        waited = true;
                        wait_event_until(&rotor_listener, until);
                        if let Some(c) = p.receive_commands(&rotor_sub)? {
                            newest = Some(c);
                        }
                    }
                    if waited {
                        p.waited_ticks += 1;
                        p.command_wait.record_ns(now_ns() - since);
                    }
                }
                // After the last step nothing is late: the set is stopping.
                let running = !p.robot.done();
                if newest.is_none() && running {
                    p.failsafe_if_stale(now_ns());
                }
                let cmd = match newest {
                    Some(c) if c.header.origin_ns == p.last_origin_ns => Some(c),
                    other => {
                        p.late += u64::from(running);
                        other
                    }
                };
                if p.robot.done() {
                    // The run is over: record the last row, then wait for termination.
                    if p.last_row_pending() {
                        p.apply_and_step(cmd)?;
                    }
                    continue;
                }
                p.apply_and_step(cmd)?;
                let done = p.robot.done();
                p.publish(&imu_pub, &fix_pub, &truth_pub, &imu_notify, done)?;
                if p.robot.step.is_multiple_of(100) {
                    p.diagnostics(&diag_pub)?;
                }
            }
        }
    }
    let trajectory = p.trajectory.finish()?;
    let truth = p.truth.finish()?;
    let mut r = ctx.result();
    let c = p.robot.contact;
    r.set_counts(&PlantCounts {
        steps: p.robot.step,
        fixes_published: p.fix_seq,
        rejected_rotor_commands: p.robot.rejected,
        contact_checks: c.checks,
        contact_lost_samples: c.lost,
        contact_lost_episodes: c.lost_episodes,
        slip_samples: c.slipping,
        slip_episodes: c.slip_episodes,
        late_rotor_commands: p.late,
        ticks_waited_for_command: p.waited_ticks,
        stalled_ticks_caught_up: p.stalled,
        failsafe_ticks: p.failsafe_ticks,
        resumed_ticks: p.resumed_ticks,
        resumed_at_step: resume.map_or(0, |r| r.step),
        faults_injected: p.imu_inject.injected + p.fix_inject.injected,
        record_rows_dropped: trajectory.dropped + truth.dropped,
        inputs: p.rotor_inbox.counters("rotors").collect(),
    });
    r.histogram("step_compute", &p.step_time);
    r.histogram("command_wait", &p.command_wait);
    if let Some(f) = &failure {
        r.notes.push(f.clone());
    }
    ctx.write(r)?;
    if let Some(f) = failure {
        bail!(f);
    }
    Ok(())
}
