//! The set's rotor commands out to PX4, and the rule that decides when
//! PX4's motors are driven at all.
//!
//! [`OutputGate`] is the driver's safety: the motors get thrusts only from a
//! fresh, finite, in-range rotor command that is not the allocator's safe
//! output, while PX4 is heard from and the set runs. Anything else gives
//! the disarmed output (NaN on every motor) at once, and the offboard
//! heartbeat stops, so that PX4's own offboard-loss failsafe
//! (`COM_OF_LOSS_T`, then `COM_OBL_RC_ACT`) takes over. Arming and the mode
//! switch are [`operator_command`]s only: nothing here arms by itself.

use rollo_interfaces::{RotorCommand, rotor_flags};

use crate::config::Px4Config;
use crate::msgs::{ActuatorMotors, VehicleCommand};
use crate::thrust::ThrustCurve;

/// Why the motors are disarmed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Disarmed {
    /// No rotor command yet.
    NoCommand,
    /// The set is stopping (SIGTERM, the launcher's death).
    Stopped,
    /// No sample from PX4 for `silence_periods`.
    Px4Silent,
    /// No rotor command for `command_timeout_periods`.
    CommandTimeout,
    /// The allocator's safe output.
    SafeOutput,
    /// A command with a non-finite or out-of-range thrust.
    BadCommand,
}

/// What the motors get.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motors {
    /// Normalised commands for PX4's twelve motors (NaN where unused).
    Drive([f32; 12]),
    /// NaN on every motor, and why.
    Disarmed(Disarmed),
}

impl Motors {
    /// The code of `Px4Status::disarmed_reason`: 0 driven, then
    /// [`Disarmed`]'s variants in order from 1.
    pub fn code(&self) -> u32 {
        match self {
            Motors::Drive(_) => 0,
            Motors::Disarmed(d) => match d {
                Disarmed::NoCommand => 1,
                Disarmed::Stopped => 2,
                Disarmed::Px4Silent => 3,
                Disarmed::CommandTimeout => 4,
                Disarmed::SafeOutput => 5,
                Disarmed::BadCommand => 6,
            },
        }
    }

    /// The twelve controls of `ActuatorMotors`.
    pub fn controls(&self) -> [f32; 12] {
        match self {
            Motors::Drive(c) => *c,
            Motors::Disarmed(_) => [f32::NAN; 12],
        }
    }
}

/// From six thrusts (N, MODEL.md's rotor order) to PX4's twelve motors.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorTable {
    index: [usize; 6],
    curves: [ThrustCurve; 6],
    thrust_range: (f64, f64),
}

impl MotorTable {
    /// The table of `cfg`, for rotors whose thrust lies in `thrust_range` (N).
    pub fn new(cfg: &Px4Config, thrust_range: (f64, f64)) -> Self {
        Self {
            index: cfg.motors.map(|m| usize::from(m) - 1),
            curves: std::array::from_fn(|i| cfg.curve(i).clone()),
            thrust_range,
        }
    }

    /// The controls for `thrust`, or `None` when a thrust is not finite or
    /// outside the rotors' range (1 µN of slack).
    pub fn controls(&self, thrust: &[f64; 6]) -> Option<[f32; 12]> {
        let (lo, hi) = self.thrust_range;
        let mut out = [f32::NAN; 12];
        for (i, t) in thrust.iter().enumerate() {
            if !t.is_finite() || *t < lo - 1e-6 || *t > hi + 1e-6 {
                return None;
            }
            out[self.index[i]] = self.curves[i].command(*t) as f32;
        }
        Some(out)
    }
}

/// The output rule's timing, in ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GateTiming {
    /// PX4 silent this long: disarmed.
    pub silence_ns: u64,
    /// No rotor command this long: disarmed.
    pub command_timeout_ns: u64,
    /// The heartbeat's period.
    pub heartbeat_ns: u64,
}

impl GateTiming {
    /// The timing of `cfg` at the set's period.
    pub fn of(cfg: &Px4Config, period_ns: u64) -> Self {
        Self {
            silence_ns: cfg.silence_periods * period_ns,
            command_timeout_ns: cfg.command_timeout_periods * period_ns,
            heartbeat_ns: (1e9 / cfg.heartbeat_hz).round() as u64,
        }
    }
}

/// The rule deciding the motors' output and the heartbeat.
#[derive(Debug, Clone)]
pub struct OutputGate {
    timing: GateTiming,
    table: MotorTable,
    last_sample_ns: Option<u64>,
    last_command_ns: Option<u64>,
    state: Motors,
    stopped: bool,
    next_heartbeat_ns: u64,
}

impl OutputGate {
    /// A gate, disarmed until the first good command; the heartbeat is due
    /// as soon as PX4 is heard.
    pub fn new(timing: GateTiming, table: MotorTable, now_ns: u64) -> Self {
        Self {
            timing,
            table,
            last_sample_ns: None,
            last_command_ns: None,
            state: Motors::Disarmed(Disarmed::NoCommand),
            stopped: false,
            next_heartbeat_ns: now_ns,
        }
    }

    /// A sample from PX4 arrived.
    pub fn on_sample(&mut self, now_ns: u64) {
        self.last_sample_ns = Some(now_ns);
    }

    fn px4_silent(&self, now_ns: u64) -> bool {
        self.last_sample_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= self.timing.silence_ns)
    }

    /// A rotor command arrived: what the motors get now.
    pub fn on_command(&mut self, now_ns: u64, cmd: &RotorCommand) -> Motors {
        self.last_command_ns = Some(now_ns);
        self.state = if self.stopped {
            Motors::Disarmed(Disarmed::Stopped)
        } else if self.px4_silent(now_ns) {
            Motors::Disarmed(Disarmed::Px4Silent)
        } else if cmd.flags & rotor_flags::SAFE_OUTPUT != 0 {
            Motors::Disarmed(Disarmed::SafeOutput)
        } else {
            match self.table.controls(&cmd.thrust) {
                Some(c) => Motors::Drive(c),
                None => Motors::Disarmed(Disarmed::BadCommand),
            }
        };
        self.state
    }

    /// Woken at [`Self::next_deadline`] (or by anything): the disarmed
    /// output if the motors were driven and PX4 or the commands have gone
    /// silent since; `None` if nothing changed.
    pub fn on_time(&mut self, now_ns: u64) -> Option<Motors> {
        if !matches!(self.state, Motors::Drive(_)) {
            return None;
        }
        let why = if self.px4_silent(now_ns) {
            Disarmed::Px4Silent
        } else if self
            .last_command_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= self.timing.command_timeout_ns)
        {
            Disarmed::CommandTimeout
        } else {
            return None;
        };
        self.state = Motors::Disarmed(why);
        Some(self.state)
    }

    /// The set stops: the disarmed output, for good.
    pub fn stop(&mut self) -> Motors {
        self.stopped = true;
        self.state = Motors::Disarmed(Disarmed::Stopped);
        self.state
    }

    /// The output now.
    pub fn state(&self) -> Motors {
        self.state
    }

    /// True when the heartbeat streams: while PX4 is heard (from its first
    /// sample the driver took, whose clock stamps the heartbeat: before it
    /// a stamp would be on no clock PX4 knows) and the motors are driven or
    /// waiting for their first command; not once stopped, nor while PX4 is
    /// silent or the output is disarmed for a fault.
    pub fn heartbeat_on(&self, now_ns: u64) -> bool {
        if self.stopped || self.px4_silent(now_ns) {
            return false;
        }
        matches!(
            self.state,
            Motors::Drive(_) | Motors::Disarmed(Disarmed::NoCommand)
        )
    }

    /// True when a heartbeat is due now (and schedules the next one). While
    /// the heartbeat is off nothing is scheduled: it is due again the moment
    /// it is back on, so short faults that keep coming cannot starve it.
    pub fn heartbeat_due(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_heartbeat_ns || !self.heartbeat_on(now_ns) {
            return false;
        }
        self.next_heartbeat_ns = now_ns + self.timing.heartbeat_ns;
        true
    }

    /// The next time something is due without an input: the heartbeat
    /// while it streams, or the instant PX4's or the commands' silence
    /// disarms the motors; `u64::MAX` when nothing is (a disarmed, silent
    /// driver waits for an input, not a timer).
    pub fn next_deadline(&self, now_ns: u64) -> u64 {
        let mut next = if self.heartbeat_on(now_ns) {
            self.next_heartbeat_ns
        } else {
            u64::MAX
        };
        if matches!(self.state, Motors::Drive(_)) {
            if let Some(t) = self.last_sample_ns {
                next = next.min(t + self.timing.silence_ns);
            }
            if let Some(t) = self.last_command_ns {
                next = next.min(t + self.timing.command_timeout_ns);
            }
        }
        next
    }
}

/// What an operator may ask of PX4 (`rollo px4 arm|offboard|disarm`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OperatorCommand {
    /// `VEHICLE_CMD_COMPONENT_ARM_DISARM`, param1 = 1.
    Arm,
    /// `VEHICLE_CMD_DO_SET_MODE`, param1 = 1 (custom), param2 = 6 (offboard).
    Offboard,
    /// `VEHICLE_CMD_COMPONENT_ARM_DISARM`, param1 = 0.
    Disarm,
}

impl OperatorCommand {
    /// Its number on the set's wire ([`rollo_interfaces::px4::px4_request`]).
    pub fn code(self) -> u32 {
        use rollo_interfaces::px4::px4_request as r;
        match self {
            OperatorCommand::Arm => r::ARM,
            OperatorCommand::Offboard => r::OFFBOARD,
            OperatorCommand::Disarm => r::DISARM,
        }
    }

    /// The command of a wire number.
    pub fn from_code(code: u32) -> Option<Self> {
        [Self::Arm, Self::Offboard, Self::Disarm]
            .into_iter()
            .find(|c| c.code() == code)
    }
}

/// The `VehicleCommand` for an operator's request, at `timestamp_us` (PX4's clock).
pub fn operator_command(
    cmd: OperatorCommand,
    cfg: &Px4Config,
    timestamp_us: u64,
) -> VehicleCommand {
    let (command, param1, param2) = match cmd {
        OperatorCommand::Arm => (VehicleCommand::COMPONENT_ARM_DISARM, 1.0, 0.0),
        OperatorCommand::Disarm => (VehicleCommand::COMPONENT_ARM_DISARM, 0.0, 0.0),
        OperatorCommand::Offboard => (VehicleCommand::DO_SET_MODE, 1.0, 6.0),
    };
    VehicleCommand {
        timestamp: timestamp_us,
        param1,
        param2,
        command,
        target_system: cfg.target_system,
        target_component: cfg.target_component,
        source_system: cfg.source_system,
        source_component: cfg.source_component,
        confirmation: 0,
        from_external: true,
        ..VehicleCommand::default()
    }
}

/// The `ActuatorMotors` for `motors`, answering the IMU sample of PX4's
/// time `sample_us`, sent at `timestamp_us`.
pub fn actuator_motors(motors: &Motors, timestamp_us: u64, sample_us: u64) -> ActuatorMotors {
    ActuatorMotors {
        timestamp: timestamp_us,
        timestamp_sample: sample_us,
        reversible_flags: 0,
        control: motors.controls(),
    }
}
