//! Unit tests of the references and paths the laws follow: their derivatives agree, waypoints are passed.

use super::*;

#[test]
fn references_differentiate_consistently() {
    let refs = [
        TrajectoryReference::paper_circle(),
        TrajectoryReference::FigureEight {
            centre: [1.0, -2.0],
            half_width: 3.0,
            height: 2.0,
            rate: 0.7,
        },
        TrajectoryReference::Waypoints(
            WaypointPath::new(&[
                (0.0, 0.0, 0.0, 0.0),
                (2.0, 1.0, 0.5, 0.1),
                (3.5, 2.0, -0.5, 0.0),
                (6.0, 0.0, 0.0, -0.2),
            ])
            .unwrap(),
        ),
    ];
    let h = 1e-5;
    for r in &refs {
        for &t in &[0.3, 1.7, 2.9, 5.1] {
            let (a, b, c) = (r.at(t - h), r.at(t), r.at(t + h));
            let vel = (c.theta - a.theta) / (2.0 * h);
            let acc = (c.theta_dot - a.theta_dot) / (2.0 * h);
            assert!((vel - b.theta_dot).norm() < 1e-7, "{r:?} velocity at {t}");
            assert!(
                (acc - b.theta_ddot).norm() < 1e-6,
                "{r:?} acceleration at {t}"
            );
        }
    }
    let w = AngularVelocityReference::Paper;
    let (a, b, c) = (w.at(1.0 - h), w.at(1.0), w.at(1.0 + h));
    assert!(((c.omega - a.omega) / (2.0 * h) - b.omega_dot).norm() < 1e-8);
}

#[test]
fn waypoint_path_passes_through_its_waypoints_and_rests_at_the_ends() {
    let wps = [
        (0.0, 0.0, 0.0, 0.0),
        (1.0, 2.0, 1.0, 0.0),
        (3.0, 0.0, 3.0, 1.0),
    ];
    let p = WaypointPath::new(&wps).unwrap();
    for w in &wps {
        let tgt = p.at(w.0);
        assert!((tgt.theta - Vector3::new(w.1, w.2, w.3)).norm() < 1e-12);
    }
    assert!(p.at(1e-9).theta_dot.norm() < 1e-6);
    assert!(p.at(3.0 - 1e-9).theta_dot.norm() < 1e-6);
    assert!(matches!(
        WaypointPath::new(&wps[..1]),
        Err(ReferenceError::TooFewWaypoints(1))
    ));
    assert!(matches!(
        WaypointPath::new(&[(0.0, 0.0, 0.0, 0.0), (0.0, 1.0, 1.0, 0.0)]),
        Err(ReferenceError::BadTime { index: 1, .. })
    ));
}
