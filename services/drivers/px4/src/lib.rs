//! The PX4 driver process: wires PX4's DDS topics ([`rollo_dds`]) to the
//! set's driver contract ([`rollo_interfaces`]) through the rules of
//! [`rollo_px4`]. It blocks in one `poll(2)` on the DDS readers' descriptor,
//! the rotor commands' and operator requests' events and the termination
//! descriptor, with the output gate's next deadline (the heartbeat while it
//! streams, or the instant a silence disarms the motors) as its timeout.

use anyhow::{Context, Result, anyhow, bail};
use rollo_dds::{Body, Participant, Reader, Writer};
use rollo_interfaces::px4::{Px4Request, Px4Status, topics as px4_topics};
use rollo_interfaces::{Header, ImuSample, PositionFix, RotorCommand, topics};
use rollo_px4::inbound::{Inbound, Refusal, Refusals};
use rollo_px4::msgs::OffboardControlMode;
use rollo_px4::outbound::{
    GateTiming, MotorTable, Motors, OperatorCommand, OutputGate, actuator_motors, operator_command,
};
use rollo_px4::release::{self, Topic};
use rollo_runtime::clock::now_ns;
use rollo_runtime::counts::Px4Counts;
use rollo_runtime::ipc::{listener_fd, take_pending, wait_fds_until};
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::process::Process;
use rollo_runtime::service::ProcessContext;

/// This process of the set.
pub const PROCESS: Process = Process::Px4;

/// The driver's DDS endpoints.
struct Px4Dds {
    participant: Participant,
    sensor: Reader,
    odometry: Reader,
    status: Reader,
    motors: Writer,
    heartbeat: Writer,
    command: Writer,
}

impl Px4Dds {
    fn open(cfg: &rollo_px4::Px4Config) -> Result<Self> {
        let mut participant = Participant::new(cfg.domain_id, &cfg.interface_addresses)?;
        let ns = cfg.namespace.as_deref();
        let name = |t: Topic| cfg.release.topic_name(ns, t);
        let mut reader = |t: Topic| participant.reader(&name(t), t.type_name(), release::READ_PX4);
        let sensor = reader(Topic::SensorCombined)?;
        let odometry = reader(Topic::VehicleOdometry)?;
        let status = reader(Topic::VehicleStatus)?;
        let mut writer = |t: Topic| participant.writer(&name(t), t.type_name(), release::WRITE_PX4);
        Ok(Self {
            motors: writer(Topic::ActuatorMotors)?,
            heartbeat: writer(Topic::OffboardControlMode)?,
            command: writer(Topic::VehicleCommand)?,
            sensor,
            odometry,
            status,
            participant,
        })
    }

    /// Blocks until PX4's side is discovered (a writer matched to the
    /// `sensor_combined` reader and a reader to the `actuator_motors`
    /// writer) and its clock known from its samples (`inbound` learns from
    /// them; none reaches the set), termination, or `within_s`; says what
    /// is missing then.
    fn discover(
        &mut self,
        within_s: f64,
        cfg: &rollo_px4::Px4Config,
        inbound: &mut Inbound,
    ) -> Result<()> {
        let until = now_ns() + (within_s * 1e9) as u64;
        let mut samples = 0u64;
        loop {
            self.participant.clear()?;
            while let Some(b) = self.sensor.take() {
                let _ = le_body(&b).and_then(|body| inbound.imu(body, now_ns()));
                samples += 1;
            }
            let (sensor, motors) = (self.sensor.matched(), self.motors.matched());
            if sensor > 0 && motors > 0 && inbound.clock().is_known() {
                eprintln!(
                    "rollo-px4: PX4 found on domain {} ({} writer(s) of {}, {} reader(s) of {})",
                    cfg.domain_id,
                    sensor,
                    self.sensor.topic(),
                    motors,
                    self.motors.topic()
                );
                return Ok(());
            }
            if terminating() {
                bail!("stopped while looking for PX4");
            }
            if now_ns() >= until {
                bail!(
                    "PX4 not found on domain {} within {within_s} s: {} writer(s) of {}, {} reader(s) of {}, \
                     {samples} sample(s) (is MicroXRCEAgent running and PX4's uxrce_dds_client connected \
                     to it, with this domain (UXRCE_DDS_DOM_ID), namespace and release (px4.release)?)",
                    cfg.domain_id,
                    sensor,
                    self.sensor.topic(),
                    motors,
                    self.motors.topic()
                );
            }
            wait_fds_until(&[self.participant.wait_fd()], until);
        }
    }
}

/// A sample's body, or its refusal when it is not little-endian XCDR1.
fn le_body(b: &Body) -> Result<&[u8], Refusal> {
    if b.little_endian {
        Ok(&b.bytes)
    } else {
        Err(Refusal::Malformed)
    }
}

/// How many times the disarmed output is sent at the stop, a period apart.
const STOP_REPEATS: u64 = 5;

rollo_runtime::service!(
    /// The PX4 driver as a process of the set.
    Px4Service,
    PROCESS,
    run
);

/// Runs the driver until SIGTERM, then disarms the motors and stops the heartbeat.
pub fn run(ctx: &ProcessContext) -> Result<()> {
    let cfg = &ctx.cfg;
    let node = &ctx.node;
    let Some(px4) = cfg.deployment.px4.clone() else {
        bail!("the deployment has no [px4] section");
    };
    let scenario = cfg.scenario()?;
    let bounds = (scenario.rotors.thrust_min, scenario.rotors.thrust_max);
    px4.check_thrust_range(bounds.1)?;
    let period_ns = cfg.period_ns();

    // One driver of the hardware per set: a second would feed the chain a
    // second IMU stream and command the same motors.
    let imu_pub = node.publisher::<ImuSample>(topics::IMU)?;
    let imu_event = node.chain_notifier(topics::IMU, cfg.deployment.events)?;
    let fix_pub = node.publisher::<PositionFix>(topics::POSITION)?;
    let rotors = node.subscriber::<RotorCommand>(topics::ROTORS)?;
    let rotors_event = node.listener(topics::ROTORS)?;
    let requests = node.subscriber::<Px4Request>(px4_topics::REQUEST)?;
    let requests_event = node.listener(px4_topics::REQUEST)?;
    let status_pub = node.publisher::<Px4Status>(px4_topics::STATUS)?;
    let status_event = node.notifier(px4_topics::STATUS)?;
    let mut dds = Px4Dds::open(&px4)?;
    // Ready only with PX4 there and its clock known: a set does not start
    // its run against no flight controller, nor lose its first samples.
    let mut inbound = Inbound::new(&px4, period_ns, u64::MAX);
    dds.discover(px4.discover_within_s, &px4, &mut inbound)?;

    let epoch = ctx.wait_for_start()?;
    inbound.start(epoch);
    let mut gate = OutputGate::new(
        GateTiming::of(&px4, period_ns),
        MotorTable::new(&px4, bounds),
        now_ns(),
    );
    let mut refused = Refusals::default();
    let mut status = Px4Status::default();
    let (mut imu_n, mut fix_n, mut cmd_n, mut beats, mut disarms) = (0u64, 0u64, 0u64, 0u64, 0u64);
    let mut requests_n = 0u64;
    let mut rate_window: (u64, u64) = (now_ns(), 0);
    let mut last_sample_us = 0u64;
    let mut seq = 0u64;
    let mut publish_status = |status: &mut Px4Status, now: u64| -> Result<()> {
        seq += 1;
        status.header = Header::new(seq, now, now);
        status_pub
            .send_copy(*status)
            .map_err(|e| anyhow!("publishing status: {e:?}"))?;
        status_event
            .notify()
            .map_err(|e| anyhow!("notifying status: {e:?}"))?;
        Ok(())
    };
    let mut last_code = gate.state().code();

    'run: loop {
        // The stop first: nothing that came with it is sent before the NaN.
        if terminating() {
            break;
        }
        // Everything that is there already, before blocking.
        dds.participant.clear()?;
        let mut status_changed = false;
        // Pose fixes first: one that has come goes out before the IMU
        // sample whose event wakes the chain (as the plant publishes a
        // step's fix before its sample), and is fused in that cycle, not
        // from the estimator's history one sample later.
        while let Some(b) = dds.odometry.take() {
            match le_body(&b).and_then(|body| inbound.fix(body, now_ns())) {
                Ok(f) => {
                    fix_pub
                        .send_copy(f)
                        .map_err(|e| anyhow!("publishing fix: {e:?}"))?;
                    fix_n += 1;
                }
                Err(r) => refused.count(r),
            }
        }
        while let Some(b) = dds.sensor.take() {
            let at = now_ns();
            match le_body(&b).and_then(|body| inbound.imu(body, at)) {
                Ok(s) => {
                    gate.on_sample(at);
                    last_sample_us = inbound.clock().to_px4_us(s.header.origin_ns);
                    imu_pub
                        .send_copy(s)
                        .map_err(|e| anyhow!("publishing IMU sample: {e:?}"))?;
                    imu_event.notify()?;
                    imu_n += 1;
                    // The rate over the last second, measured as samples come.
                    rate_window.1 += 1;
                    if at >= rate_window.0 + 1_000_000_000 {
                        status.imu_rate_hz =
                            rate_window.1 as f64 * 1e9 / (at - rate_window.0) as f64;
                        rate_window = (at, 0);
                        status_changed = true;
                    }
                }
                Err(r) => refused.count(r),
            }
        }
        while let Some(b) = dds.status.take() {
            match le_body(&b).and_then(|body| inbound.status(body)) {
                Ok(s) => {
                    status.arming_state = u32::from(s.arming_state);
                    status.nav_state = u32::from(s.nav_state);
                    status.failsafe = u32::from(s.failsafe);
                    status_changed = true;
                }
                Err(r) => refused.count(r),
            }
        }
        let _ = rotors_event.try_wait(|_| {});
        while let Some(c) = rotors.receive().context("receiving rotor command")? {
            // A stop that comes while the commands are drained: none of
            // the rest is sent (at most the one being written as the
            // signal came went out after it).
            if terminating() {
                break 'run;
            }
            let at = now_ns();
            let m = gate.on_command(at, &c);
            let sample_us = inbound.clock().to_px4_us(c.header.origin_ns);
            let stamp = inbound.clock().to_px4_us(at);
            dds.motors
                .write(actuator_motors(&m, stamp, sample_us).encode())?;
            cmd_n += 1;
        }
        let _ = requests_event.try_wait(|_| {});
        while let Some(r) = requests.receive().context("receiving request")? {
            let Some(op) = OperatorCommand::from_code(r.request) else {
                eprintln!("rollo-px4: request {} refused: unknown", r.request);
                continue;
            };
            let stamp = inbound.clock().to_px4_us(now_ns());
            dds.command
                .write(operator_command(op, &px4, stamp).encode())?;
            eprintln!(
                "rollo-px4: operator request {op:?} (id {}) sent to PX4",
                r.request_id
            );
            status.last_request = r.request;
            status.last_request_id = r.request_id;
            status_changed = true;
            requests_n += 1;
        }
        let now = now_ns();
        if let Some(m) = gate.on_time(now) {
            let stamp = inbound.clock().to_px4_us(now);
            dds.motors
                .write(actuator_motors(&m, stamp, last_sample_us).encode())?;
        }
        if gate.heartbeat_due(now) {
            let stamp = inbound.clock().to_px4_us(now);
            dds.heartbeat
                .write(OffboardControlMode::direct_actuator(stamp).encode())?;
            beats += 1;
        }
        let state = gate.state();
        if state.code() != last_code {
            if matches!(state, Motors::Disarmed(_)) {
                disarms += 1;
            }
            last_code = state.code();
            status_changed = true;
        }
        if status_changed {
            status.heartbeat = u32::from(gate.heartbeat_on(now));
            status.driving = u32::from(matches!(state, Motors::Drive(_)));
            status.disarmed_reason = state.code();
            status.imu_samples = imu_n;
            status.refused = refused.total();
            publish_status(&mut status, now)?;
        }
        // Notifications already there (both taken): round again at once,
        // never a poll past one ([`take_pending`]).
        if take_pending(&rotors_event) | take_pending(&requests_event) {
            continue;
        }
        wait_fds_until(
            &[
                dds.participant.wait_fd(),
                listener_fd(&rotors_event),
                listener_fd(&requests_event),
            ],
            gate.next_deadline(now),
        );
    }

    // The set stops: disarmed outputs at once, the heartbeat ends with the
    // process. The link is best-effort, and a burst can be lost whole to a
    // reader's full socket: sent once at once, then once a period on
    // absolute deadlines, STOP_REPEATS times in all.
    let m = gate.stop();
    let first = now_ns();
    for k in 0..STOP_REPEATS {
        rollo_runtime::clock::pause_until(first + k * period_ns);
        let stamp = inbound.clock().to_px4_us(now_ns());
        dds.motors
            .write(actuator_motors(&m, stamp, last_sample_us).encode())?;
    }
    status.heartbeat = 0;
    status.driving = 0;
    status.disarmed_reason = m.code();
    publish_status(&mut status, now_ns())?;

    let mut result = ctx.result();
    result.set_counts(&Px4Counts {
        imu_samples: imu_n,
        fixes: fix_n,
        rotor_commands: cmd_n,
        heartbeats: beats,
        disarms,
        operator_requests: requests_n,
        clock_resets: inbound.clock().resets(),
        refused_malformed: refused.malformed,
        refused_non_finite: refused.non_finite,
        refused_out_of_range: refused.out_of_range,
        refused_stale: refused.stale,
        refused_out_of_order: refused.out_of_order,
        refused_resets: refused.resets,
        refused_clock_unknown: refused.clock_unknown,
        refused_before_run: refused.before_run,
    });
    let expected_hz = 1e9 / period_ns as f64;
    result.notes.push(format!(
        "PX4 {:?} on domain {}: arming_state {}, nav_state {}, IMU at {:.1} Hz (the set's period is {:.1} Hz)",
        px4.release, px4.domain_id, status.arming_state, status.nav_state, status.imu_rate_hz, expected_hz
    ));
    if imu_n > 0 && (status.imu_rate_hz - expected_hz).abs() > 0.1 * expected_hz {
        result.notes.push(format!(
            "the IMU arrived at {:.1} Hz but period_us says {:.1} Hz: set period_us to PX4's IMU_INTEG_RATE",
            status.imu_rate_hz, expected_hz
        ));
    }
    Ok(ctx.write(result)?)
}
