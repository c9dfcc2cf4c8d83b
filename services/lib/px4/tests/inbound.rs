//! PX4's samples into the set: frames, times, and every kind of refusal.

use nalgebra::{UnitQuaternion, Vector3};
use rollo_px4::Px4Config;
use rollo_px4::inbound::{Inbound, Refusal};
use rollo_px4::msgs::{SensorCombined, VehicleOdometry};

const MS: u64 = 1_000_000;
/// PX4 booted this long after this computer (ns).
const BOOT: u64 = 40_000 * MS;

fn cfg(extra: &str) -> Px4Config {
    let c: Px4Config = toml::from_str(&format!(
        "thrust_curves = [{{ kind = \"quadratic\", a = 4.5, b = 1.5 }}]\nlink_latency_us = 0\n{extra}"
    ))
    .unwrap();
    c.validate().unwrap();
    c
}

fn imu(stamp_us: u64) -> SensorCombined {
    SensorCombined {
        timestamp: stamp_us,
        gyro_rad: [0.1, 0.2, 0.3],
        gyro_integral_dt: 4000,
        accelerometer_m_s2: [0.5, -0.25, -9.81],
        accelerometer_integral_dt: 4000,
        ..SensorCombined::default()
    }
}

/// PX4's samples up to `last_us` over the 120 ms before it, each `late_ns`
/// late: the first only teach the clock map (refused, its time unknown),
/// the last is taken.
fn learn(inb: &mut Inbound, last_us: u64, late_ns: u64) {
    let results: Vec<_> = (0..=30u64)
        .rev()
        .map(|k| {
            let stamp = last_us - k * 4000;
            inb.imu(&imu(stamp).encode(), BOOT + stamp * 1000 + late_ns)
        })
        .collect();
    assert_eq!(results[0], Err(Refusal::ClockUnknown));
    let taken = results.iter().position(Result::is_ok).expect("known");
    assert!(
        results[..taken]
            .iter()
            .all(|r| *r == Err(Refusal::ClockUnknown))
    );
    assert!(results[taken..].iter().all(Result::is_ok));
}

#[test]
fn imu_samples_arrive_in_the_shells_frame_at_their_own_time() {
    let mut inb = Inbound::new(&cfg(""), 4 * MS, BOOT);
    learn(&mut inb, 996_000, 100_000);
    for k in 0..50u64 {
        let stamp = 1_000_000 + k * 4000;
        // 0.3 ms late, the k = 7th 2 ms late.
        let arrival = BOOT + stamp * 1000 + if k == 7 { 2 * MS } else { 300_000 };
        let s = inb.imu(&imu(stamp).encode(), arrival).unwrap();
        assert_eq!(s.gyro, [0.1f32 as f64, -(0.2f32 as f64), -(0.3f32 as f64)]);
        assert_eq!(s.accel[2], 9.81f32 as f64);
        assert_eq!(s.header.publish_ns, arrival);
        let err = s.header.origin_ns as i64 - (BOOT + stamp * 1000) as i64;
        assert!((0..=300_000).contains(&err), "origin error {err} ns");
        assert!((s.sample_time_s - (stamp as f64 * 1e-6)).abs() < 4e-4);
    }
}

#[test]
fn bad_imu_samples_are_refused_by_reason() {
    let mut inb = Inbound::new(&cfg(""), 4 * MS, BOOT);
    let at = |s: u64| BOOT + s * 1000 + 100_000;
    learn(&mut inb, 1_000_000, 100_000);
    let mut nan = imu(1_004_000);
    nan.gyro_rad[1] = f32::NAN;
    let mut fast = imu(1_004_000);
    fast.gyro_rad[0] = 40.0;
    let mut heavy = imu(1_004_000);
    heavy.accelerometer_m_s2[2] = -200.0;
    let mut no_accel = imu(1_004_000);
    no_accel.accelerometer_timestamp_relative = SensorCombined::RELATIVE_TIMESTAMP_INVALID;
    let mut late_accel = imu(1_004_000);
    late_accel.accelerometer_timestamp_relative = 3000;
    for (m, why) in [
        (nan, Refusal::NonFinite),
        (fast, Refusal::OutOfRange),
        (heavy, Refusal::OutOfRange),
        (no_accel, Refusal::OutOfRange),
        (late_accel, Refusal::OutOfRange),
        (imu(1_000_000), Refusal::OutOfOrder),
    ] {
        assert_eq!(inb.imu(&m.encode(), at(1_004_000)), Err(why), "{m:?}");
    }
    assert_eq!(inb.imu(&[0u8; 20], at(1_004_000)), Err(Refusal::Malformed));
    let mut long = imu(1_004_000).encode();
    long.extend_from_slice(&[0; 8]);
    assert_eq!(inb.imu(&long, at(1_004_000)), Err(Refusal::Malformed));
    // More than 3 periods late at arrival: stale.
    assert_eq!(
        inb.imu(&imu(1_008_000).encode(), at(1_008_000) + 13 * MS),
        Err(Refusal::Stale)
    );
    assert!(inb.imu(&imu(1_012_000).encode(), at(1_012_000)).is_ok());
}

fn odom(stamp_us: u64) -> VehicleOdometry {
    // Nose east (yaw 90° in NED), 2 m north, 1 m east, 0.5 m down.
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
    VehicleOdometry {
        timestamp: stamp_us + 1000,
        timestamp_sample: stamp_us,
        pose_frame: VehicleOdometry::POSE_FRAME_NED,
        position: [2.0, 1.0, 0.5],
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        velocity_frame: 1,
        position_variance: [1e-4, 4e-4, 1e-4],
        orientation_variance: [1e-4, 1e-4, 9e-4],
        ..VehicleOdometry::default()
    }
}

#[test]
fn odometry_becomes_a_fix_of_the_centre_in_the_inertial_frame() {
    let c = cfg("inertial_origin = [10.0, 20.0, 0.3]\nfc_offset_m = [0.0, 0.0, 0.05]\n");
    let mut inb = Inbound::new(&c, 4 * MS, BOOT);
    learn(&mut inb, 1_000_000, 0);
    // The fix of 1.004 s arrives 30 ms late: its own time travels with it.
    let f = inb
        .fix(&odom(1_004_000).encode(), BOOT + 1_034_000_000)
        .unwrap();
    let t = (f.header.origin_ns - BOOT) as f64 * 1e-9;
    assert!((t - 1.004).abs() < 1e-6, "{t}");
    assert!((f.sample_time_s - 1.004).abs() < 1e-6);
    // ENU: east 1, north 2, up −0.5, plus the origin; minus the FC's 5 cm above the centre.
    let want = [11.0, 22.0, -0.2 - 0.05];
    for (got, want) in f.position.iter().zip(want) {
        assert!((got - want).abs() < 1e-6, "{:?}", f.position);
    }
    assert_eq!(f.has_orientation, 1);
    // Nose east: the body's x is ENU +x.
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        f.orientation[0],
        f.orientation[1],
        f.orientation[2],
        f.orientation[3],
    ));
    assert!((q * Vector3::x() - Vector3::x()).norm() < 1e-6);
    assert!((f.position_std_m - 0.02).abs() < 1e-6);
    assert!((f.orientation_std_rad - 0.03).abs() < 1e-6);
}

#[test]
fn a_zero_variance_is_no_exact_fix_but_float32_rounding() {
    let c = cfg("");
    let mut inb = Inbound::new(&c, 4 * MS, BOOT);
    learn(&mut inb, 1_000_000, 0);
    let mut o = odom(1_004_000);
    o.position = [6.0, -3.0, 0.5];
    o.position_variance = [0.0; 3];
    o.orientation_variance = [0.0; 3];
    let f = inb.fix(&o.encode(), BOOT + 1_005_000_000).unwrap();
    // One float32 ulp of the largest coordinate (6 m: 7.2e-7 m), and of a
    // unit quaternion's components (1.2e-7 rad).
    assert_eq!(f.position_std_m, 6.0 * f64::from(f32::EPSILON));
    assert_eq!(f.orientation_std_rad, f64::from(f32::EPSILON));
}

#[test]
fn bad_odometry_is_refused_by_reason() {
    let c = cfg("min_odometry_quality = 1\n");
    let mut inb = Inbound::new(&c, 4 * MS, BOOT);
    // Before any IMU sample PX4's clock is unknown.
    let mut o = odom(1_000_000);
    o.quality = 50;
    assert_eq!(
        inb.fix(&o.encode(), BOOT + 1_001_000_000),
        Err(Refusal::ClockUnknown)
    );
    learn(&mut inb, 1_000_000, 0);
    let at = BOOT + 1_100_000_000;
    let good = |s| {
        let mut o = odom(s);
        o.quality = 50;
        o
    };
    let mut frd = good(1_010_000);
    frd.pose_frame = VehicleOdometry::POSE_FRAME_FRD;
    let mut nan = good(1_010_000);
    nan.position[0] = f32::NAN;
    let mut low = good(1_010_000);
    low.quality = 0;
    let mut neg = good(1_010_000);
    neg.position_variance[0] = -1.0;
    let mut skew = good(1_010_000);
    skew.q[0] = 0.5;
    for (m, why) in [
        (frd, Refusal::OutOfRange),
        (nan, Refusal::NonFinite),
        (low, Refusal::OutOfRange),
        (neg, Refusal::OutOfRange),
        (skew, Refusal::OutOfRange),
    ] {
        assert_eq!(inb.fix(&m.encode(), at), Err(why), "{m:?}");
    }
    inb.fix(&good(1_050_000).encode(), at).unwrap();
    assert_eq!(
        inb.fix(&good(1_050_000).encode(), at),
        Err(Refusal::OutOfOrder)
    );
    // Older than 200 ms at arrival.
    assert_eq!(
        inb.fix(&good(1_060_000).encode(), BOOT + 1_300_000_000),
        Err(Refusal::Stale)
    );
    // PX4's estimate jumped: the fix at the reset is refused, the next taken.
    let mut reset = good(1_070_000);
    reset.reset_counter = 1;
    assert_eq!(inb.fix(&reset.encode(), at), Err(Refusal::Reset));
    let mut after = good(1_074_000);
    after.reset_counter = 1;
    assert!(inb.fix(&after.encode(), at).is_ok());
    // Without an attitude (q[0] NaN) the fix is position only.
    let mut pos_only = good(1_078_000);
    pos_only.reset_counter = 1;
    pos_only.q = [f32::NAN, 0.0, 0.0, 0.0];
    assert_eq!(inb.fix(&pos_only.encode(), at).unwrap().has_orientation, 0);
}

/// Before the run starts the samples only teach the clock map, so that the
/// run's first sample is taken at its own time; those older than the
/// start are refused as before the run, counted apart.
#[test]
fn samples_before_the_run_teach_the_clock_and_reach_nothing() {
    let mut inb = Inbound::new(&cfg(""), 4 * MS, u64::MAX);
    let results: Vec<_> = (0..50u64)
        .map(|k| {
            let stamp = 1_000_000 + k * 4000;
            inb.imu(&imu(stamp).encode(), BOOT + stamp * 1000 + 200_000)
        })
        .collect();
    assert_eq!(results[0], Err(Refusal::ClockUnknown));
    assert_eq!(results[49], Err(Refusal::BeforeRun));
    assert!(inb.clock().is_known());
    // The run starts at PX4's 1.2 s: a sample queued from before is refused,
    // the first after it taken at its own time.
    let epoch = BOOT + 1_200_000 * MS / 1000;
    inb.start(epoch);
    let queued = 1_196_000;
    assert_eq!(
        inb.imu(&imu(queued).encode(), epoch + 300_000),
        Err(Refusal::BeforeRun)
    );
    let first = 1_200_000;
    let s = inb
        .imu(&imu(first).encode(), BOOT + first * 1000 + 300_000)
        .unwrap();
    assert_eq!(s.header.origin_ns, BOOT + first * 1000 + 200_000);
    assert!(
        (s.sample_time_s - 0.0002).abs() < 1e-9,
        "{}",
        s.sample_time_s
    );
}
