//! Golden bytes: every message as PyPI `cyclonedds` serializes it
//! (`tests/px4/make_golden.py`, an encoder that is not ours) decodes to the
//! values it was given, and ours encodes the same bytes.

use rollo_px4::cdr::CDR_LE_HEADER;
use rollo_px4::msgs::*;
use rollo_px4::release::Release;

fn golden(name: &str) -> Vec<u8> {
    let text = include_str!("golden.txt");
    let hex = text
        .lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' '))
        .unwrap_or_else(|| panic!("no golden sample {name}"));
    let bytes: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    assert_eq!(bytes[..4], CDR_LE_HEADER, "{name}: XCDR1 little-endian");
    bytes[4..].to_vec()
}

/// Ours writes no trailing padding; cyclonedds pads to 4 bytes.
fn same_body(ours: &[u8], theirs: &[u8]) {
    assert_eq!(ours, &theirs[..ours.len()]);
    assert!(theirs.len() - ours.len() < 4);
}

#[test]
fn sensor_combined() {
    let b = golden("sensor_combined");
    let m = SensorCombined::decode(&b).unwrap();
    let want = SensorCombined {
        timestamp: 123_456_789_012,
        gyro_rad: [0.125, -0.25, 1.5],
        gyro_integral_dt: 4000,
        accelerometer_timestamp_relative: -120,
        accelerometer_m_s2: [0.5, -0.75, -9.8125],
        accelerometer_integral_dt: 4000,
        accelerometer_clipping: 1,
        gyro_clipping: 4,
        accel_calibration_count: 7,
        gyro_calibration_count: 9,
    };
    assert_eq!(m, want);
    same_body(&want.encode(), &b);
}

#[test]
fn vehicle_odometry() {
    let b = golden("vehicle_odometry");
    let m = VehicleOdometry::decode(&b).unwrap();
    let want = VehicleOdometry {
        timestamp: 2_000_000_123,
        timestamp_sample: 2_000_000_001,
        pose_frame: 1,
        position: [1.5, -2.25, -0.375],
        q: [0.5, 0.5, -0.5, 0.5],
        velocity_frame: 1,
        velocity: [0.25, 0.5, -0.125],
        angular_velocity: [0.0625, -0.5, 2.0],
        position_variance: [0.0001, 0.0004, 0.0009],
        orientation_variance: [0.01, 0.02, 0.03],
        velocity_variance: [0.5, 0.25, 0.125],
        reset_counter: 3,
        quality: -5,
    };
    assert_eq!(m, want);
    same_body(&want.encode(), &b);
}

#[test]
fn actuator_motors() {
    let b = golden("actuator_motors");
    let m = ActuatorMotors::decode(&b).unwrap();
    assert_eq!(m.timestamp, 77_000_001);
    assert_eq!(m.timestamp_sample, 77_000_000);
    assert_eq!(m.reversible_flags, 0x0102);
    assert_eq!(m.control[..6], [0.0, 0.125, 0.25, 0.5, 0.75, 1.0]);
    assert!(m.control[6..].iter().all(|c| c.is_nan()));
    same_body(&m.encode(), &b);
}

#[test]
fn offboard_control_mode() {
    let b = golden("offboard_control_mode");
    let m = OffboardControlMode::decode(&b).unwrap();
    let want = OffboardControlMode {
        timestamp: 99_999_999_999,
        velocity: true,
        body_rate: true,
        direct_actuator: true,
        ..OffboardControlMode::default()
    };
    assert_eq!(m, want);
    same_body(&want.encode(), &b);
}

#[test]
fn vehicle_command() {
    let b = golden("vehicle_command");
    let m = VehicleCommand::decode(&b).unwrap();
    let want = VehicleCommand {
        timestamp: 5_000_000_000,
        param1: 1.0,
        param2: 6.0,
        param3: -0.5,
        param4: 0.25,
        param5: 47.397742,
        param6: 8.545594,
        param7: 488.5,
        command: 176,
        target_system: 1,
        target_component: 1,
        source_system: 255,
        source_component: 190,
        confirmation: 2,
        from_external: true,
    };
    assert_eq!(m, want);
    same_body(&want.encode(), &b);
}

#[test]
fn vehicle_status_in_each_release_layout() {
    for (name, release) in [
        ("vehicle_status_1.15", Release::V1_15),
        ("vehicle_status_1.16", Release::V1_16),
        ("vehicle_status_1.18", Release::V1_18),
    ] {
        let b = golden(name);
        let m = VehicleStatus::decode(release, &b).unwrap();
        assert_eq!(m.timestamp, 31_415_926_535, "{name}");
        assert!(
            m.armed() && m.failsafe && m.pre_flight_checks_pass,
            "{name}"
        );
        assert_eq!(
            m.nav_state,
            VehicleStatus::NAVIGATION_STATE_OFFBOARD,
            "{name}"
        );
        let back = VehicleStatus::decode(release, &m.encode(release)).unwrap();
        assert_eq!(back, m);
    }
    // Another release's layout is refused, not misread.
    let b = golden("vehicle_status_1.18");
    assert!(VehicleStatus::decode(Release::V1_15, &b).is_err());
}
