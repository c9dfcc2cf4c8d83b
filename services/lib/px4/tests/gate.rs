//! The output gate: thrusts only from fresh, good commands while PX4 is
//! heard; the disarmed output (NaN) on every fault; the heartbeat.

use rollo_interfaces::{RotorCommand, rotor_flags};
use rollo_px4::Px4Config;
use rollo_px4::outbound::{Disarmed, GateTiming, MotorTable, Motors, OutputGate};

const MS: u64 = 1_000_000;

fn cfg() -> Px4Config {
    toml::from_str(
        "motors = [3, 1, 2, 6, 4, 5]\nthrust_curves = [{ kind = \"quadratic\", a = 4.5, b = 1.5 }]\n",
    )
    .unwrap()
}

fn gate() -> OutputGate {
    let c = cfg();
    c.validate().unwrap();
    let timing = GateTiming::of(&c, 4 * MS);
    OutputGate::new(timing, MotorTable::new(&c, (0.0, 6.0)), 0)
}

fn cmd(thrust: [f64; 6]) -> RotorCommand {
    RotorCommand {
        thrust,
        ..RotorCommand::default()
    }
}

#[test]
fn thrusts_come_out_normalised_and_in_motor_order() {
    let mut g = gate();
    g.on_sample(MS);
    let Motors::Drive(c) = g.on_command(MS, &cmd([6.0, 0.0, 1.5, 3.0, 0.5, 6.0])) else {
        panic!("driven")
    };
    // Rotor 0 is motor 3 (control[2]), rotor 1 motor 1 (control[0]) …
    assert_eq!(c[2], 1.0);
    assert_eq!(c[0], 0.0);
    // Rotor 2 is motor 2 (control[1]): 1.5 N = 4.5 u² + 1.5 u at u = (√13 − 1)/6.
    let u = f64::from(c[1]);
    assert!((u - (13f64.sqrt() - 1.0) / 6.0).abs() < 1e-6, "{u}");
    assert!((4.5 * u * u + 1.5 * u - 1.5).abs() < 1e-5);
    assert!(c[6..].iter().all(|v| v.is_nan()));
}

#[test]
fn safe_output_bad_thrust_and_silence_disarm_at_once() {
    let mut g = gate();
    g.on_sample(MS);
    let mut safe = cmd([1.0; 6]);
    safe.flags = rotor_flags::SAFE_OUTPUT;
    assert_eq!(
        g.on_command(MS, &safe),
        Motors::Disarmed(Disarmed::SafeOutput)
    );
    assert!(
        g.on_command(MS, &safe)
            .controls()
            .iter()
            .all(|v| v.is_nan())
    );
    assert_eq!(
        g.on_command(MS, &cmd([1.0, 1.0, f64::NAN, 1.0, 1.0, 1.0])),
        Motors::Disarmed(Disarmed::BadCommand)
    );
    assert_eq!(
        g.on_command(MS, &cmd([1.0, 1.0, 7.0, 1.0, 1.0, 1.0])),
        Motors::Disarmed(Disarmed::BadCommand)
    );
    // Driven again, then PX4 goes silent: 3 periods (12 ms) after its last sample.
    assert!(matches!(
        g.on_command(2 * MS, &cmd([1.0; 6])),
        Motors::Drive(_)
    ));
    assert_eq!(g.on_time(12 * MS), None);
    assert_eq!(
        g.on_time(13 * MS),
        Some(Motors::Disarmed(Disarmed::Px4Silent))
    );
    assert!(!g.heartbeat_on(13 * MS));
    // A command while PX4 is silent does not drive the motors.
    assert_eq!(
        g.on_command(14 * MS, &cmd([1.0; 6])),
        Motors::Disarmed(Disarmed::Px4Silent)
    );
}

#[test]
fn commands_that_stop_coming_disarm_after_the_timeout() {
    let mut g = gate();
    for k in 0..10 {
        g.on_sample(k * MS);
    }
    assert!(matches!(
        g.on_command(9 * MS, &cmd([2.0; 6])),
        Motors::Drive(_)
    ));
    g.on_sample(20 * MS);
    // 5 periods of 4 ms after the last command.
    assert_eq!(g.on_time(28 * MS), None);
    assert_eq!(
        g.on_time(29 * MS),
        Some(Motors::Disarmed(Disarmed::CommandTimeout))
    );
}

#[test]
fn the_heartbeat_streams_once_px4_is_heard_and_stops_with_the_set() {
    let mut g = gate();
    // Before PX4's first sample there is no clock to stamp it with: nothing
    // is due, and the driver waits for an input, not a timer.
    assert!(!g.heartbeat_due(0));
    assert_eq!(g.next_deadline(0), u64::MAX);
    g.on_sample(0);
    assert!(g.heartbeat_due(0));
    assert!(!g.heartbeat_due(10 * MS));
    g.on_sample(48 * MS);
    assert!(g.heartbeat_due(50 * MS));
    assert_eq!(g.next_deadline(50 * MS), 100 * MS);
    // PX4 silent for 3 periods while waiting for the first command: off.
    assert!(!g.heartbeat_on(60 * MS));
    g.on_sample(99 * MS);
    assert!(g.heartbeat_due(100 * MS));
    assert_eq!(g.stop(), Motors::Disarmed(Disarmed::Stopped));
    assert!(!g.heartbeat_due(200 * MS));
    // Stopped, nothing is due: the driver waits for an input, not a timer.
    assert_eq!(g.next_deadline(200 * MS), u64::MAX);
    g.on_sample(201 * MS);
    assert_eq!(
        g.on_command(201 * MS, &cmd([1.0; 6])),
        Motors::Disarmed(Disarmed::Stopped)
    );
}

/// A heartbeat falling due during a short fault is sent the moment the
/// fault ends, not a heartbeat period later: short faults that keep coming
/// (a late sample's one-period safe output) cannot starve it, and PX4,
/// which leaves offboard after `COM_OF_LOSS_T` without it, still hears it.
#[test]
fn a_heartbeat_due_during_a_short_fault_goes_when_it_ends() {
    let mut g = gate();
    let mut safe = cmd([1.0; 6]);
    safe.flags = rotor_flags::SAFE_OUTPUT;
    g.on_sample(0);
    assert!(g.heartbeat_due(0));
    g.on_sample(48 * MS);
    g.on_command(48 * MS, &cmd([1.0; 6]));
    // Due at 50 ms, in a one-period safe output.
    g.on_sample(50 * MS);
    g.on_command(50 * MS, &safe);
    assert!(!g.heartbeat_due(50 * MS));
    assert!(!g.heartbeat_due(52 * MS));
    // Driven again at 54 ms: due at once, then every 50 ms from there.
    g.on_sample(54 * MS);
    g.on_command(54 * MS, &cmd([1.0; 6]));
    assert_eq!(g.next_deadline(54 * MS), 50 * MS);
    assert!(g.heartbeat_due(54 * MS));
    assert!(!g.heartbeat_due(60 * MS));
    g.on_sample(100 * MS);
    g.on_command(100 * MS, &cmd([1.0; 6]));
    assert!(g.heartbeat_due(104 * MS));
}
