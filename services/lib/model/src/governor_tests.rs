//! Unit tests of the reference governor: the transition blend, the rate it waits with, its envelope.

use super::*;
use crate::simulation::Scenario;

fn measured(theta: [f64; 3], theta_dot: [f64; 3]) -> Measured {
    Measured {
        theta: Vector3::from(theta),
        theta_dot: Vector3::from(theta_dot),
        omega: Vector3::zeros(),
    }
}

#[test]
fn hermite_blend_has_its_end_conditions_and_peaks() {
    let (a, b) = hermite(0.0);
    assert_eq!(a, [1.0, 0.0, 0.0]);
    assert_eq!(b, [0.0, 1.0, 0.0]);
    let (a, b) = hermite(1.0);
    for v in a.iter().chain(b.iter()) {
        assert!(v.abs() < 1e-12);
    }
    let (p0, p1) = (0..=10_000)
        .map(|k| hermite(k as f64 / 1e4))
        .fold((0.0f64, 0.0f64), |(x, y), (a, b)| {
            (x.max(a[2].abs()), y.max(b[2].abs()))
        });
    assert!((p0 - H0_PEAK).abs() < 1e-6 && p1 <= H1_PEAK && p1 > H1_PEAK - 1e-3);
}

#[test]
fn the_transition_starts_at_the_robot_and_joins_the_path_within_its_budget() {
    let scn = Scenario::paper_trajectory();
    let set = GovernorSettings::default();
    let mut g = Governor::new(&scn.law, scn.body, set);
    let m = measured([3.0, 6.0, 0.0], [0.0, 1.0, 0.0]);
    let Target::Trajectory(t0) = g.step(0.0, &m) else {
        panic!()
    };
    assert!((t0.theta - m.theta).norm() < 1e-12);
    assert!((t0.theta_dot - m.theta_dot).norm() < 1e-12);
    let p = g.progress().unwrap();
    // The nearest point of the circle to (3, 6) is at atan2(6, 3).
    assert!((p.path_time - 6f64.atan2(3.0)).abs() < 2e-3, "{p:?}");
    // The blend's own acceleration stays inside its budget, and after it
    // the target is on the circle.
    let mut peak: f64 = 0.0;
    let dt = 1e-3;
    let mut k = 1;
    while (k as f64) * dt < p.transition_end + 0.5 {
        let t = k as f64 * dt;
        let st = g.started.unwrap();
        // The robot follows exactly: no lag.
        let Target::Trajectory(tt) = g.target(&st, t) else {
            panic!()
        };
        let Target::Trajectory(x) = g.step(t, &measured(tt.theta.into(), tt.theta_dot.into()))
        else {
            panic!()
        };
        let st = g.started.unwrap();
        let path = Governor::path(&scn.law, st.s);
        let blend =
            x.theta_ddot - path.theta_ddot * st.sigma * st.sigma - path.theta_dot * st.sigma_dot;
        peak = peak.max(blend.xy().norm());
        if t > p.transition_end {
            assert!((x.theta - path.theta).norm() < 1e-12);
        }
        k += 1;
    }
    assert!(peak <= set.transition_acceleration * (1.0 + 1e-6), "{peak}");
}

#[test]
fn the_rate_waits_for_a_robot_that_lags_and_obeys_its_envelope() {
    let scn = Scenario::paper_trajectory();
    let set = GovernorSettings::default();
    let mut g = Governor::new(&scn.law, scn.body, set);
    let n = g.prepare(&mut scn.terrain.clone(), scn.concavity_margin, scn.duration);
    assert_eq!(
        n,
        (std::f64::consts::TAU / set.profile_step).ceil() as usize + 1
    );
    // The paper's 5 m/s on its bowl is beyond a 1.5 N budget somewhere.
    let cap = (0..n).map(|k| g.envelope(k as f64 * set.profile_step));
    let (lo, hi) = cap.fold((1.0f64, 0.0f64), |(a, b), e| (a.min(e), b.max(e)));
    assert!(lo < 1.0 && hi > 0.0, "envelope in [{lo}, {hi}]");
    // A robot standing still on the path: the path rate never exceeds the
    // envelope ahead, and rises no faster than allowed.
    let start = measured([5.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
    g.step(0.0, &start);
    let mut last = 0.0;
    for k in 1..5000 {
        let t = k as f64 * 1e-3;
        let st = g.started.unwrap();
        let Target::Trajectory(tt) = g.target(&st, t) else {
            panic!()
        };
        g.step(t, &measured(tt.theta.into(), tt.theta_dot.into()));
        let p = g.progress().unwrap();
        assert!(p.rate <= g.ahead(p.path_time, p.rate) + set.rate_acceleration * 1e-3 + 1e-12);
        assert!(p.rate - last <= set.rate_acceleration * 1e-3 + 1e-12);
        last = p.rate;
    }
    // A robot held at the start: the error grows, the path rate falls to
    // zero and the reference stops: it waits instead of running away.
    let mut g = Governor::new(&scn.law, scn.body, set);
    g.step(0.0, &start);
    let lag = |g: &Governor| {
        let Target::Trajectory(tt) = g.started.unwrap().last_target else {
            panic!()
        };
        (tt.theta - start.theta).xy().norm()
    };
    let mut lag_at_10 = 0.0;
    for k in 1..=20_000 {
        g.step(k as f64 * 1e-3, &start);
        if k == 10_000 {
            lag_at_10 = lag(&g);
        }
    }
    let p = g.progress().unwrap();
    assert!(p.rate < 1e-12, "{p:?}");
    assert!(
        (lag(&g) - lag_at_10).abs() < 1e-3,
        "{} vs {lag_at_10}",
        lag(&g)
    );
    assert!(lag_at_10 > 2.0 * set.lag_tolerance, "{lag_at_10}");
}

#[test]
fn a_path_at_rest_where_no_rate_is_feasible_is_not_pinned_at_zero() {
    // Waypoints from the paper's start on its bowl's wall: holding still
    // there needs more than the budget, and at the path's resting start
    // no rate is feasible; the envelope gives the least-demand rate,
    // ties to the faster, not zero: the path goes on.
    let mut scn = Scenario::robot_trajectory();
    let path = crate::control::WaypointPath::new(&[
        (0.0, 3.0, 6.0, 0.0),
        (4.0, 0.0, 5.0, 0.0),
        (8.0, -4.0, 3.0, 0.0),
    ])
    .unwrap();
    if let Law::Trajectory { reference, .. } = &mut scn.law {
        *reference = TrajectoryReference::Waypoints(path);
    }
    let mut g = Governor::new(&scn.law, scn.body, GovernorSettings::default());
    let n = g.prepare(&mut scn.terrain.clone(), scn.concavity_margin, 10.0);
    assert_eq!(n, (8.0f64 / 0.02).ceil() as usize + 1);
    assert!(g.envelope(0.0) > 0.0, "{:?}", g.envelope_band(0.0));
}

#[test]
fn the_angular_velocity_profile_blends_from_the_robot() {
    let scn = Scenario::paper_angular_velocity();
    let mut g = Governor::new(&scn.law, scn.body, GovernorSettings::default());
    let m = Measured {
        theta: Vector3::zeros(),
        theta_dot: Vector3::zeros(),
        omega: Vector3::new(4.5, 3.0, 2.0),
    };
    let Target::AngularVelocity(w) = g.step(0.0, &m) else {
        panic!()
    };
    assert!((w.omega - m.omega).norm() < 1e-12);
    let end = g.progress().unwrap().transition_end;
    // |δ₀| = √58.25 rad/s at the peak rate a: T = 1.875 |δ₀| / a.
    let a = GovernorSettings::default().transition_acceleration;
    assert!((end - 1.875 * 58.25f64.sqrt() / a).abs() < 1e-9, "{end}");
}

impl Governor {
    fn path(law: &Law, s: f64) -> TrajectoryTarget {
        match law {
            Law::Trajectory { reference, .. } => reference.at(s),
            _ => unreachable!(),
        }
    }
}

/// A margin on μ narrows the envelope: every band of rates that is one
/// with the margin lies inside the band without it, and some are narrower
/// where the path's motion needs the friction. On the paper's bowl it needs
/// little: a margin of 0.5 (μ 0.3 left) changes no band, 0.75 (μ 0.05) does.
#[test]
fn a_friction_margin_narrows_the_envelope() {
    let scn = Scenario::robot_trajectory();
    let band = |margin: f64| {
        let set = GovernorSettings {
            friction_margin: margin,
            ..scn.governor.unwrap()
        };
        let mut g = Governor::new(&scn.law, scn.body, set);
        let n = g.prepare(&mut scn.terrain.clone(), scn.concavity_margin, scn.duration);
        (0..n)
            .map(|k| g.envelope_band(k as f64 * set.profile_step))
            .collect::<Vec<_>>()
    };
    let (wide, narrow) = (band(0.0), band(0.75));
    let mut narrower = 0;
    for (k, (w, m)) in wide.iter().zip(&narrow).enumerate() {
        if m.0 < m.1 && w.0 < w.1 {
            assert!(
                m.0 >= w.0 - 1e-12 && m.1 <= w.1 + 1e-12,
                "sample {k}: {m:?} outside {w:?}"
            );
        }
        if m != w {
            narrower += 1;
        }
    }
    assert!(narrower > 0, "μ − 0.75 changed no band");
}
