//! Unit tests of the error-state Kalman filter: exact with ideal sensors, consistent with MEMS noise, late fixes.

use super::*;
use crate::Complementary;
use rollo_model::dynamics::Body;
use rollo_model::noise::Gaussian;
use rollo_model::plant::{Plant, PlantState};
use rollo_model::terrain::AnalyticTerrain;

/// Reproducible Gaussian noise, one draw of a given std at a time.
struct Noise(Gaussian);
impl Noise {
    fn vec(&mut self, std: f64) -> Vector3<f64> {
        let g = &mut self.0;
        Vector3::new(g.sample(), g.sample(), g.sample()) * std
    }
}

/// Sensor figures of one run.
#[derive(Clone, Copy)]
struct Sensors {
    gyro_std: f64,
    gyro_bias: Vector3<f64>,
    accel_std: f64,
    accel_bias: Vector3<f64>,
    fix_every: u64,
    fix_pos_std: f64,
    fix_rot_std: f64,
    /// Samples between a fix's instant and the sample it comes with.
    fix_delay: u64,
    /// Whether the filter is told the fix's age (or takes it as new).
    fix_age_told: bool,
}

const MEMS: Sensors = Sensors {
    gyro_std: 5.5e-3,
    gyro_bias: Vector3::new(0.004, -0.003, 0.005),
    accel_std: 0.038,
    accel_bias: Vector3::new(0.05, -0.04, 0.06),
    fix_every: 20,
    fix_pos_std: 0.01,
    fix_rot_std: 0.01,
    fix_delay: 0,
    fix_age_told: true,
};

fn hills() -> AnalyticTerrain {
    AnalyticTerrain::SinusoidalHills {
        amplitude: 0.08,
        wavelength_x: 2.0,
        wavelength_y: 2.5,
        phase_x: 0.3,
        phase_y: -0.2,
    }
}

/// The filter assumes the MEMS figures whatever the sensors are.
fn params() -> EskfParams {
    EskfParams {
        radius: 0.25,
        margin: 0.05,
        sample_period: 1e-3,
        gravity: Body::paper_default().gravity,
        gyro_noise_std: MEMS.gyro_std,
        gyro_bias_walk: 2e-5,
        accel_noise_std: MEMS.accel_std,
        accel_bias_walk: 1e-4,
        initial_gyro_bias_std: 0.01,
        initial_accel_bias_std: 0.1,
        use_accelerometer: true,
    }
}

/// Per-sample errors of the filter against the truth.
#[derive(Default)]
struct Errors {
    pos: Vec<f64>,
    rot: Vec<f64>,
    vel: Vec<f64>,
    nees: Vec<f64>,
    complementary_pos: Vec<f64>,
    complementary_rot: Vec<f64>,
    last: Option<Estimate>,
    counts: EskfCounts,
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// Rolls the sphere on the hills under a varying torque for `seconds`,
/// feeding the filter (and the complementary baseline) the sensors.
fn run(s: Sensors, seconds: f64) -> Errors {
    let terrain = hills();
    let state = PlantState {
        contact: Vector2::new(0.1, -0.2),
        q: UnitQuaternion::from_euler_angles(0.2, -0.1, 0.4),
        omega: Vector3::new(0.5, 1.5, 0.2),
        psi: 0.0,
    };
    let mut plant = Plant::new(Body::paper_default(), terrain.clone(), state, 1e-4);
    let mut filter = Eskf::new(terrain.clone(), params());
    let mut baseline = Complementary::new(terrain, 0.25, 0.05, s.gyro_std.max(1e-4));
    let mut noise = Noise(Gaussian::new(7, 1.0));
    let mut e = Errors::default();
    let dt = 1e-3;
    let steps = (seconds / dt).round() as u64;
    // The true centre and orientation of every sample, for late fixes.
    let mut past: Vec<(Vector3<f64>, UnitQuaternion<f64>)> = Vec::new();
    for k in 0..steps {
        let t = k as f64 * dt;
        let tau = Vector3::new(
            0.4 * (0.9 * t).sin(),
            0.4 * (0.6 * t).cos(),
            0.05 * (0.3 * t).sin(),
        );
        let truth = plant.ideal_imu(&tau).unwrap();
        let imu = ImuMeasurement {
            t,
            gyro: truth.gyro + s.gyro_bias + noise.vec(s.gyro_std),
            specific_force: truth.specific_force + s.accel_bias + noise.vec(s.accel_std),
        };
        let q_true = plant.state.q;
        past.push((truth.geometry.centre(), q_true));
        // The first fix is the sample's own: the filters start from it.
        let delay = if k == 0 { 0 } else { s.fix_delay };
        let fix = (k.is_multiple_of(s.fix_every) && k >= delay).then(|| {
            let (centre, q_then) = past[(k - delay) as usize];
            let q = UnitQuaternion::from_scaled_axis(noise.vec(s.fix_rot_std)) * q_then;
            PoseFix {
                position: centre + noise.vec(s.fix_pos_std),
                orientation: Some(q),
                position_std: s.fix_pos_std,
                orientation_std: s.fix_rot_std,
                age: if s.fix_age_told {
                    delay as f64 * dt
                } else {
                    0.0
                },
            }
        });
        let o = filter.update(&imu, fix.as_ref()).unwrap().unwrap();
        let b = baseline.update(&imu, fix.as_ref()).unwrap().unwrap();
        let c_true = truth.geometry.contact;
        // The error state's convention, truth ⊖ estimate: c = ĉ + δc and,
        // about the inertial axes, q = Exp(δθ_i) q̂.
        let dc = (c_true - o.contact).xy();
        let dth = (q_true * o.q.inverse()).scaled_axis();
        let err = SVector::<f64, 5>::new(dc.x, dc.y, dth.x, dth.y, dth.z);
        if let Some(inv) = o.covariance.try_inverse() {
            e.nees.push((err.transpose() * inv * err)[(0, 0)]);
        }
        e.pos.push((o.centre - truth.geometry.centre()).norm());
        e.rot.push(dth.norm());
        let v_true = truth.geometry.contact_velocity(&plant.state.omega);
        e.vel.push((o.contact_velocity - v_true).norm());
        e.complementary_pos
            .push((b.centre - truth.geometry.centre()).norm());
        e.complementary_rot
            .push((q_true * b.q.inverse()).scaled_axis().norm());
        e.last = Some(o);
        e.counts = filter.counts();
        plant.advance_held(dt, &tau).unwrap();
    }
    e
}

#[test]
fn ideal_sensors_and_exact_fixes_give_the_true_state() {
    let ideal = Sensors {
        gyro_std: 0.0,
        gyro_bias: Vector3::zeros(),
        accel_std: 0.0,
        accel_bias: Vector3::zeros(),
        fix_every: 1,
        fix_pos_std: 0.0,
        fix_rot_std: 0.0,
        fix_delay: 0,
        fix_age_told: true,
    };
    let e = run(ideal, 1.0);
    assert_eq!(e.counts.fixes_rejected, 0, "{:?}", e.counts);
    let max = |v: &[f64]| v.iter().fold(0.0f64, |a, &b| a.max(b));
    let (pos, rot, vel) = (max(&e.pos), max(&e.rot), max(&e.vel));
    assert!(
        pos < 1e-12 && rot < 1e-12,
        "fix every sample: centre {pos:e} m, orientation {rot:e} rad"
    );
    // The bias state takes up the O(Δt⁴) mismatch of the gyro
    // integration against the plant's RK4 and nothing more: a
    // thousandth of its prior σ (0.01 rad/s), and ω follows.
    let bias = e.last.unwrap().gyro_bias.norm();
    assert!(
        bias < 1e-5,
        "learnt a bias of {bias:e} rad/s from ideal sensors"
    );
    assert!(vel < 1e-4 * 0.25 * 2.0, "contact velocity {vel:e} m/s");
    let sparse = run(
        Sensors {
            fix_every: 20,
            ..ideal
        },
        1.0,
    );
    let worst = sparse.pos.iter().fold(0.0f64, |a, &b| a.max(b));
    assert!(worst < 1e-4 && worst > 0.0, "fix every 20: {worst:e}");
}

/// With the default MEMS sensors the filter's errors are those its
/// covariance claims (mean NEES of the 5 pose errors near 5), it learns
/// both biases, and it beats the complementary baseline and the fixes.
#[test]
fn with_mems_noise_the_filter_is_consistent_and_learns_the_biases() {
    let e = run(MEMS, 20.0);
    let skip = 2000;
    let nees = &e.nees[skip..];
    let mean_nees = nees.iter().sum::<f64>() / nees.len() as f64;
    let (pos, rot, vel) = (
        rms(&e.pos[skip..]),
        rms(&e.rot[skip..]),
        rms(&e.vel[skip..]),
    );
    let (cpos, crot) = (
        rms(&e.complementary_pos[skip..]),
        rms(&e.complementary_rot[skip..]),
    );
    eprintln!(
        "ESKF rms: centre {pos:.4e} m, orientation {rot:.4e} rad, contact velocity {vel:.4e} m/s, mean NEES {mean_nees:.2}; complementary: {cpos:.4e} m, {crot:.4e} rad"
    );
    assert!(
        (2.5..=10.0).contains(&mean_nees),
        "mean NEES {mean_nees} of 5 dof"
    );
    let o = e.last.unwrap();
    for i in 0..3 {
        let err = (o.gyro_bias[i] - MEMS.gyro_bias[i]).abs();
        let sd = o.gyro_bias_variance[i].sqrt();
        assert!(
            err < 4.0 * sd,
            "gyro bias axis {i}: error {err:e}, σ {sd:e}"
        );
        assert!(sd < 0.3 * 0.01, "gyro bias axis {i} not learnt: σ {sd:e}");
        // The accelerometer bias turns with the rolling body while
        // gravity stays put: that is what makes it observable.
        let err = (o.accel_bias[i] - MEMS.accel_bias[i]).abs();
        let sd = o.accel_bias_variance[i].sqrt();
        assert!(
            err < 4.0 * sd,
            "accel bias axis {i}: error {err:e}, σ {sd:e}"
        );
        assert!(sd < 0.3 * 0.1, "accel bias axis {i} not learnt: σ {sd:e}");
    }
    assert!(pos < cpos && rot < crot, "ESKF no better than the baseline");
    assert!(
        pos < MEMS.fix_pos_std,
        "centre rms {pos} above the fix noise"
    );
    assert!(
        rot < MEMS.fix_rot_std,
        "orientation rms {rot} above the fix noise"
    );
}

/// Fixes that come 80 ms late (a remote source through the gateway):
/// compared with the filter's estimate of their own instant they keep
/// it as consistent and as close as fixes on time; taken as new, they
/// are off by the motion in between and the filter follows them off.
#[test]
fn late_fixes_are_compared_with_the_estimate_of_their_instant() {
    let late = Sensors {
        fix_every: 50,
        fix_delay: 80,
        ..MEMS
    };
    let on_time = run(
        Sensors {
            fix_delay: 0,
            ..late
        },
        20.0,
    );
    let told = run(late, 20.0);
    let untold = run(
        Sensors {
            fix_age_told: false,
            ..late
        },
        20.0,
    );
    let skip = 2000;
    let summary = |e: &Errors| {
        let nees = &e.nees[skip..];
        (
            rms(&e.pos[skip..]),
            rms(&e.rot[skip..]),
            nees.iter().sum::<f64>() / nees.len() as f64,
            rms(&e.complementary_pos[skip..]),
        )
    };
    let (p0, r0, n0, c0) = summary(&on_time);
    let (p1, r1, n1, c1) = summary(&told);
    let (p2, r2, n2, c2) = summary(&untold);
    eprintln!(
        "on time: {p0:.4e} m {r0:.4e} rad NEES {n0:.2} (complementary {c0:.4e} m) {:?}\n\
             80 ms late, age told: {p1:.4e} m {r1:.4e} rad NEES {n1:.2} (complementary {c1:.4e} m) {:?}\n\
             80 ms late, taken as new: {p2:.4e} m {r2:.4e} rad NEES {n2:.2} (complementary {c2:.4e} m) {:?}",
        on_time.counts, told.counts, untold.counts
    );
    // The 99.9 % gate rejects one consistent fix in a thousand; taken
    // as new, most are rejected.
    let rejected = |e: &Errors| e.counts.fixes_rejected as f64 / e.counts.fixes_fused as f64;
    assert!(rejected(&told) < 0.01, "{:?}", told.counts);
    assert!(rejected(&untold) > 1.0, "{:?}", untold.counts);
    assert!((2.5..=10.0).contains(&n1), "mean NEES {n1} of 5 dof");
    assert!(p1 < 1.5 * p0 && r1 < 1.5 * r0, "late fixes cost accuracy");
    assert!(c1 < 1.5 * c0, "the complementary filter ignores the age");
    assert!(p2 > 2.0 * p1, "taking late fixes as new cost nothing?");
    assert!(c2 > 2.0 * c1, "taking late fixes as new cost nothing?");
}
