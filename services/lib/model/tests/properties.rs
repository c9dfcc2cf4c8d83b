//! The properties of MODEL.md's last section (1–4), and the physics checks
//! that back them: each test states the property it asserts and its tolerance.

use nalgebra::{Matrix3, Matrix6x3, UnitQuaternion, Vector2, Vector3};
use proptest::prelude::*;
use rollo_model::control::{Gains, Law, TrajectoryReference};
use rollo_model::dynamics::{Body, Coordinates};
use rollo_model::geometry::{ContactGeometry, GeometryError};
use rollo_model::plant::{Plant, PlantState};
use rollo_model::simulation::{ClosedLoop, ControlMode, InitialMotion, Sample, Scenario};
use rollo_model::terrain::{AnalyticTerrain, GaussianBump, Terrain};

const R: f64 = 0.25;
const MARGIN: f64 = 0.05;

fn terrain_strategy() -> impl Strategy<Value = AnalyticTerrain> {
    prop_oneof![
        Just(AnalyticTerrain::paper_crater()),
        Just(AnalyticTerrain::paper_bowl()),
        (-0.5..0.5f64, -0.5..0.5f64).prop_map(|(sx, sy)| AnalyticTerrain::InclinedPlane {
            height: 0.2,
            slope_x: sx,
            slope_y: sy
        }),
        (0.05..0.3f64, 2.0..6.0f64, 2.0..6.0f64, -3.0..3.0f64).prop_map(|(a, lx, ly, p)| {
            AnalyticTerrain::SinusoidalHills {
                amplitude: a,
                wavelength_x: lx,
                wavelength_y: ly,
                phase_x: p,
                phase_y: -p,
            }
        }),
        (-1.0..1.0f64, 0.8..2.0f64, -1.0..1.0f64).prop_map(|(a, w, c)| {
            AnalyticTerrain::GaussianBumps {
                bumps: vec![
                    GaussianBump {
                        amplitude: a,
                        offset: 0.0,
                        width: w,
                        x0: c,
                        y0: -c,
                    },
                    GaussianBump {
                        amplitude: -0.5 * a,
                        offset: 0.1,
                        width: 1.5 * w,
                        x0: -c,
                        y0: 0.5,
                    },
                ],
            }
        }),
    ]
}

fn geometry(t: &AnalyticTerrain, x: f64, y: f64) -> Result<ContactGeometry, GeometryError> {
    ContactGeometry::new(x, y, &t.jet(x, y).unwrap(), R, MARGIN)
}

fn rel(a: &Matrix6x3<f64>, b: &Matrix6x3<f64>) -> f64 {
    (a - b).norm() / b.norm().max(1e-300)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// Property 1: D B = 0 and D B_t = 0; the two forms of B_t agree to 1e-12.
    /// Also: B and B_t map generalized velocities to motions that satisfy the
    /// rolling constraint ṙ_P = R ω × n, and the geometry never holds a NaN.
    #[test]
    fn constraint_null_spaces(t in terrain_strategy(), x in -3.0..3.0f64, y in -3.0..3.0f64,
                              w in prop::array::uniform3(-5.0..5.0f64)) {
        let g = match geometry(&t, x, y) {
            Ok(g) => g,
            Err(e) => {
                let too_concave = matches!(e, GeometryError::TooConcave { .. });
                prop_assert!(too_concave, "unexpected error {:?}", e);
                return Ok(());
            }
        };
        let scale = g.d().norm() * g.b_t().norm();
        prop_assert!((g.d() * g.b()).norm() <= 1e-12 * scale);
        prop_assert!((g.d() * g.b_t()).norm() <= 1e-12 * scale);
        prop_assert!((g.b_t() - g.b_t_paper()).norm() <= 1e-12 * g.b_t().norm());
        let omega = Vector3::from(w);
        let v = g.b() * omega;
        prop_assert!((v.fixed_rows::<3>(0) - R * omega.cross(&g.n)).norm() <= 1e-12 * (1.0 + v.norm()));
        // ω → ṙ_m → back through B_t recovers ω (with ψ̇ = n·ω).
        let rm = g.contact_velocity(&omega);
        let theta_dot = Vector3::new(rm.x, rm.y, g.n.dot(&omega));
        prop_assert!((g.omega_from_theta_dot() * theta_dot - omega).norm() <= 1e-9 * (1.0 + omega.norm()));
        prop_assert!(g.b_t().iter().all(|v| v.is_finite()));
    }

    /// Property 2 (random paths): Ḃ and Ḃ_t equal central finite differences
    /// of B and B_t along the path r_m(s) = r_m0 + v s + ½ a s² (relative
    /// 1e-6, above the difference's rounding floor).
    #[test]
    fn b_dot_matches_finite_differences(t in terrain_strategy(), x in -2.5..2.5f64, y in -2.5..2.5f64,
                                        v in prop::array::uniform2(-3.0..3.0f64),
                                        a in prop::array::uniform2(-2.0..2.0f64)) {
        let h = 1e-5;
        let at = |s: f64| geometry(&t, x + v[0] * s + 0.5 * a[0] * s * s, y + v[1] * s + 0.5 * a[1] * s * s);
        let (gm, g0, gp) = match (at(-h), at(0.0), at(h)) {
            (Ok(a), Ok(b), Ok(c)) => (a, b, c),
            _ => return Ok(()),
        };
        let vel = Vector2::new(v[0], v[1]);
        let fd_b = (gp.b() - gm.b()) / (2.0 * h);
        let fd_bt = (gp.b_t() - gm.b_t()) / (2.0 * h);
        let bd = g0.b_dot(&vel);
        let btd = g0.b_t_dot(&vel);
        prop_assume!(bd.norm() > 1e-6 && btd.norm() > 1e-6);
        // Relative 1e-6, above the central difference's own rounding floor
        // (about ε·|B|/h = 2e-11 |B| at h = 1e-5; 1e-10 |B| allowed): for a
        // slow path Ḃ is that small (|Ḃ| 1.6e-6 at |v| 0.01 gave an error of
        // 3e-12 with |B| 1.8, and 1.6e-13 at h = 1e-4), while a wrong term
        // errs by the size of Ḃ itself.
        let within = |fd: &Matrix6x3<f64>, d: &Matrix6x3<f64>, b: &Matrix6x3<f64>| {
            (fd - d).norm() <= 1e-6 * d.norm() + 1e-10 * b.norm()
        };
        prop_assert!(within(&fd_b, &bd, &g0.b()), "Ḃ rel err {}", rel(&fd_b, &bd));
        prop_assert!(within(&fd_bt, &btd, &g0.b_t()), "Ḃ_t rel err {}", rel(&fd_bt, &btd));
    }

    /// The forward dynamics in the two coordinate sets agree: θ̈_t from eq 25
    /// equals T⁻¹(ω̇ − Ṫ θ̇_t) with ω̇ from eq 14, for τ_t = Tᵀ τ (same g_p).
    #[test]
    fn forward_dynamics_agree_across_coordinates(t in terrain_strategy(), x in -2.5..2.5f64, y in -2.5..2.5f64,
                                                 w in prop::array::uniform3(-5.0..5.0f64),
                                                 tau in prop::array::uniform3(-3.0..3.0f64),
                                                 rot in prop::array::uniform3(-3.0..3.0f64)) {
        let g = match geometry(&t, x, y) { Ok(g) => g, Err(_) => return Ok(()) };
        let mut body = Body::paper_default();
        body.inertia_body = Matrix3::new(0.030, 0.002, -0.001, 0.002, 0.045, 0.003, -0.001, 0.003, 0.060);
        let q = UnitQuaternion::from_scaled_axis(Vector3::from(rot));
        let omega = Vector3::from(w);
        let tau = Vector3::from(tau);
        let terms = body.terms(&g, &q, &omega);
        let red_w = body.reduced(&g, &terms, Coordinates::AngularVelocity, &omega);
        let omega_dot = red_w.acceleration(&tau).unwrap();
        let rm = terms.contact_velocity;
        let theta_dot = Vector3::new(rm.x, rm.y, g.n.dot(&omega));
        let red_t = body.reduced(&g, &terms, Coordinates::ContactPoint, &theta_dot);
        let tmat = g.omega_from_theta_dot();
        let theta_ddot = red_t.acceleration(&(tmat.transpose() * tau)).unwrap();
        let t_dot: Matrix3<f64> = g.b_t_dot(&rm).fixed_view::<3, 3>(3, 0).into();
        let expect = tmat.lu().solve(&(omega_dot - t_dot * theta_dot)).unwrap();
        prop_assert!((theta_ddot - expect).norm() <= 1e-9 * (1.0 + expect.norm()),
            "{theta_ddot} vs {expect}");
    }
}

/// Property 2 along the trajectories of both paper scenarios: B and B_t at
/// three instants δ apart of the actual motion, against Ḃ, Ḃ_t at the middle.
#[test]
fn b_dot_matches_finite_differences_along_the_paper_trajectories() {
    for scn in [
        Scenario::paper_angular_velocity(),
        Scenario::paper_trajectory(),
    ] {
        let mut sim = ClosedLoop::new(&scn, ControlMode::Continuous).unwrap();
        let dt = 1e-5;
        sim.plant.max_step = dt / 4.0;
        for t_probe in [0.2, 0.9, 1.7] {
            sim.run(t_probe, 10.0, |_| {}).unwrap();
            let mut geoms = Vec::new();
            let mut rms = Vec::new();
            for k in 0..3 {
                if k > 0 {
                    sim.run(t_probe + k as f64 * dt, 10.0, |_| {}).unwrap();
                }
                let (g, terms) = sim.plant.evaluate(&sim.plant.state).unwrap();
                geoms.push(g);
                rms.push(terms.contact_velocity);
            }
            let fd_b = (geoms[2].b() - geoms[0].b()) / (2.0 * dt);
            let fd_bt = (geoms[2].b_t() - geoms[0].b_t()) / (2.0 * dt);
            let e_b = rel(&fd_b, &geoms[1].b_dot(&rms[1]));
            let e_bt = rel(&fd_bt, &geoms[1].b_t_dot(&rms[1]));
            assert!(
                e_b < 1e-6,
                "{}: Ḃ rel error {e_b} at t = {t_probe}",
                scn.name
            );
            assert!(
                e_bt < 1e-6,
                "{}: Ḃ_t rel error {e_bt} at t = {t_probe}",
                scn.name
            );
        }
    }
}

fn anisotropic_body() -> Body {
    let mut body = Body::paper_default();
    body.inertia_body = Matrix3::new(0.030, 0.004, 0.0, 0.004, 0.050, -0.002, 0.0, -0.002, 0.065);
    body
}

/// Property 3: open loop with no thrust and no drag conserves
/// ½m|ṙ_P|² + ½ωᵀJω + m g z_P: relative drift < 1e-8 over 2 s at the default
/// step (1e-4 s). "Relative" is to the largest kinetic energy of the run, a
/// scale independent of where z = 0 is put.
#[test]
fn energy_is_conserved_open_loop() {
    let cases = [
        (
            "bowl, thin shell",
            AnalyticTerrain::paper_bowl(),
            Body::paper_default(),
            [3.0, 6.0],
            [2.0, -3.0, 1.0],
        ),
        (
            "bowl, anisotropic",
            AnalyticTerrain::paper_bowl(),
            anisotropic_body(),
            [3.0, 6.0],
            [2.0, -3.0, 4.0],
        ),
        (
            "hills, anisotropic",
            AnalyticTerrain::SinusoidalHills {
                amplitude: 0.15,
                wavelength_x: 3.0,
                wavelength_y: 4.0,
                phase_x: 0.2,
                phase_y: 0.4,
            },
            anisotropic_body(),
            [0.3, -0.2],
            [1.5, 2.5, -3.0],
        ),
        (
            "crater rim, anisotropic",
            AnalyticTerrain::paper_crater(),
            anisotropic_body(),
            [-1.2, -1.0],
            [-3.0, 3.0, 2.0],
        ),
    ];
    for (name, terrain, mut body, c, w) in cases {
        body.drag = None;
        let state = PlantState {
            contact: Vector2::new(c[0], c[1]),
            q: UnitQuaternion::from_euler_angles(0.3, -0.2, 0.5),
            omega: Vector3::from(w),
            psi: 0.0,
        };
        let mut plant = Plant::new(body, terrain, state, 1e-4);
        let e0 = plant.energy(&plant.state).unwrap();
        let mut max_drift: f64 = 0.0;
        let mut max_ke: f64 = 0.0;
        for _ in 0..200 {
            plant.advance_held(0.01, &Vector3::zeros()).unwrap();
            let (_, terms) = plant.evaluate(&plant.state).unwrap();
            let ke = 0.5 * body.mass * terms.centre_velocity.norm_squared()
                + 0.5 * plant.state.omega.dot(&(terms.inertia * plant.state.omega));
            max_ke = max_ke.max(ke);
            max_drift = max_drift.max((plant.energy(&plant.state).unwrap() - e0).abs());
        }
        let moved = (plant.state.contact - Vector2::new(c[0], c[1])).norm();
        assert!(
            moved > 0.5,
            "{name}: the sphere should roll, moved {moved} m"
        );
        let relative = max_drift / max_ke;
        assert!(
            relative < 1e-8,
            "{name}: energy drift {relative:e} (max KE {max_ke} J)"
        );
    }
}

/// Rolling down an inclined plane with no thrust: the contact force has
/// normal part m g cos α and friction m g sin α · k/(1 + k), k = J/(mR²), and
/// the centre accelerates at g sin α/(1 + k) (the textbook result).
#[test]
fn contact_force_on_an_incline_matches_the_textbook() {
    let slope: f64 = 0.3;
    let alpha = slope.atan();
    let terrain = AnalyticTerrain::InclinedPlane {
        height: 0.0,
        slope_x: slope,
        slope_y: 0.0,
    };
    let mut body = Body::paper_default();
    body.drag = None;
    let plant = Plant::new(
        body,
        terrain,
        PlantState {
            contact: Vector2::zeros(),
            q: UnitQuaternion::identity(),
            omega: Vector3::zeros(),
            psi: 0.0,
        },
        1e-4,
    );
    let (g, terms) = plant.evaluate(&plant.state).unwrap();
    let omega_dot = plant
        .angular_acceleration(&g, &terms, &Vector3::zeros(), 0.0)
        .unwrap();
    let red = body.reduced(&g, &terms, Coordinates::AngularVelocity, &plant.state.omega);
    let a = red
        .velocity_rate(&omega_dot)
        .fixed_rows::<3>(0)
        .into_owned();
    let cf = body.contact_force(&g, &terms, &a, &Vector3::zeros());
    let k = 2.0 / 3.0;
    let mg = body.mass * body.gravity;
    assert!((cf.normal - mg * alpha.cos()).abs() < 1e-12);
    assert!((cf.tangential - mg * alpha.sin() * k / (1.0 + k)).abs() < 1e-12);
    assert!((a.norm() - body.gravity * alpha.sin() / (1.0 + k)).abs() < 1e-12);
    assert!(a.x < 0.0, "rolls downhill");
}

/// The crater's bottom is more concave than the sphere: a typed error that
/// says where and why, never a NaN. A bowl of curvature exactly 1/R too.
#[test]
fn concavity_check_refuses_the_crater_bottom() {
    let crater = AnalyticTerrain::paper_crater();
    let err = geometry(&crater, 0.0, 0.0).unwrap_err();
    match err {
        GeometryError::TooConcave {
            curvature, x, y, ..
        } => {
            assert!((curvature - 2.0 * std::f64::consts::E).abs() < 1e-12);
            assert_eq!((x, y), (0.0, 0.0));
        }
        e => panic!("unexpected {e:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("too concave") && msg.contains("(0.0000, 0.0000)"),
        "{msg}"
    );
    assert!(geometry(&crater, -0.5, -0.5).is_ok());
    // A pit −(R/2)·e^{−r²/R²} has h_xx(0) = 1/R: the first column of S₃ vanishes.
    let bowl = AnalyticTerrain::GaussianBumps {
        bumps: vec![GaussianBump {
            amplitude: -R / 2.0,
            offset: 0.0,
            width: R,
            x0: 0.0,
            y0: 0.0,
        }],
    };
    assert!((bowl.jet(0.0, 0.0).unwrap().hxx - 1.0 / R).abs() < 1e-12);
    assert!(matches!(
        geometry(&bowl, 0.0, 0.0),
        Err(GeometryError::TooConcave { .. })
    ));
    // and with no margin the check still refuses, so S₃ is never used singular
    let jet = bowl.jet(0.0, 0.0).unwrap();
    assert!(ContactGeometry::new(0.0, 0.0, &jet, R, 0.0).is_err());
}

/// The analytic closed loop of a law: for the angular-velocity law
/// e(t) = e₀ e^{−K_v t}; for the trajectory law each axis follows
/// ë + K_v ė + K_p e + K_i ∫e = 0, solved exactly by the matrix exponential.
fn analytic_error(law: &Law, first: &Sample, e_dot0: Vector3<f64>, t: f64) -> Vector3<f64> {
    match law {
        Law::AngularVelocity { kv, .. } => first.error.zip_map(kv, |e, k| e * (-k * t).exp()),
        Law::Trajectory { gains, .. } => Vector3::from_fn(|i, _| {
            let a = Matrix3::new(
                0.0,
                1.0,
                0.0,
                0.0,
                0.0,
                1.0,
                -gains.ki[i],
                -gains.kp[i],
                -gains.kv[i],
            );
            let z0 = Vector3::new(0.0, first.error[i], e_dot0[i]);
            ((a * t).exp() * z0)[1]
        }),
    }
}

/// ė(0) of the trajectory law: θ̇_d(0) − θ̇_t(0).
fn initial_error_rate(scn: &Scenario) -> Vector3<f64> {
    match &scn.law {
        Law::AngularVelocity { .. } => Vector3::zeros(),
        Law::Trajectory { reference, .. } => {
            let s = scn.initial_state().unwrap();
            let jet = scn.terrain.jet(s.contact.x, s.contact.y).unwrap();
            let g = ContactGeometry::new(
                s.contact.x,
                s.contact.y,
                &jet,
                scn.body.radius,
                scn.concavity_margin,
            )
            .unwrap();
            let rm = g.contact_velocity(&s.omega);
            reference.at(0.0).theta_dot - Vector3::new(rm.x, rm.y, g.n.dot(&s.omega))
        }
    }
}

/// The error's deviation from its analytic closed loop at every sample of
/// the run, relative to the initial error size max(|e(0)|, |ė(0)|).
fn relative_deviations(scn: &Scenario, mode: ControlMode) -> Vec<Vector3<f64>> {
    let mut sim = ClosedLoop::new(scn, mode).unwrap();
    let mut samples = Vec::new();
    sim.run(scn.duration, 0.01, |s| samples.push(*s)).unwrap();
    let first = samples[0];
    let e_dot0 = initial_error_rate(scn);
    let size = first.error.norm().max(e_dot0.norm());
    samples
        .iter()
        .map(|s| (s.error - analytic_error(&scn.law, &first, e_dot0, s.t)) / size)
        .collect()
}

/// The largest relative deviation per axis, and the number of samples.
fn closed_loop_deviation_axes(scn: &Scenario, mode: ControlMode) -> (Vector3<f64>, usize) {
    let d = relative_deviations(scn, mode);
    let worst = d
        .iter()
        .fold(Vector3::zeros(), |w: Vector3<f64>, e| w.sup(&e.abs()));
    (worst, d.len())
}

/// The largest relative deviation (norm over the axes), and the number of samples.
fn closed_loop_deviation(scn: &Scenario, mode: ControlMode) -> (f64, usize) {
    let d = relative_deviations(scn, mode);
    (d.iter().map(|e| e.norm()).fold(0.0, f64::max), d.len())
}

fn closed_loop_cases() -> Vec<Scenario> {
    let mut aniso_w = Scenario::paper_angular_velocity();
    aniso_w.name = "angular velocity, anisotropic J, tilted start".into();
    aniso_w.body = anisotropic_body();
    aniso_w.initial_orientation = UnitQuaternion::from_euler_angles(0.4, 0.1, -0.3);
    let mut aniso_t = Scenario::paper_trajectory();
    aniso_t.name = "trajectory, anisotropic J, integral gain".into();
    aniso_t.body = anisotropic_body();
    aniso_t.initial_orientation = UnitQuaternion::from_euler_angles(-0.2, 0.5, 0.1);
    aniso_t.law = Law::Trajectory {
        gains: Gains {
            kp: Vector3::new(10.0, 12.0, 4.0),
            kv: Vector3::new(5.0, 6.0, 3.0),
            ki: Vector3::new(2.0, 1.0, 0.5),
        },
        reference: TrajectoryReference::paper_circle(),
    };
    let mut eight = Scenario::paper_trajectory();
    eight.name = "figure-eight on hills".into();
    eight.terrain = AnalyticTerrain::SinusoidalHills {
        amplitude: 0.1,
        wavelength_x: 4.0,
        wavelength_y: 5.0,
        phase_x: 0.0,
        phase_y: 0.3,
    };
    eight.initial_contact = Vector2::new(0.5, -0.5);
    eight.initial_motion = InitialMotion::ContactVelocity {
        velocity: Vector2::new(1.0, 0.0),
        psi_dot: 0.2,
    };
    eight.law = Law::Trajectory {
        gains: Gains {
            kp: Vector3::new(9.0, 9.0, 4.0),
            kv: Vector3::new(6.0, 6.0, 4.0),
            ki: Vector3::zeros(),
        },
        reference: TrajectoryReference::FigureEight {
            centre: [0.0, 0.0],
            half_width: 2.0,
            height: 2.0,
            rate: 0.8,
        },
    };
    eight.duration = 6.0;
    vec![
        Scenario::paper_angular_velocity(),
        Scenario::paper_trajectory(),
        aniso_w,
        aniso_t,
        eight,
    ]
}

/// Property 4, continuous: with the law inside the integrator and model =
/// plant, the errors follow the analytic closed loop to 1e-6 of their initial size.
#[test]
fn continuous_closed_loop_follows_the_analytic_solution() {
    for scn in closed_loop_cases() {
        let (dev, n) = closed_loop_deviation(&scn, ControlMode::Continuous);
        assert!(
            n as f64 >= scn.duration / 0.01,
            "{}: ran to the end",
            scn.name
        );
        assert!(
            dev < 1e-6,
            "{}: deviation {dev:e} of the initial error",
            scn.name
        );
    }
}

/// Property 4, sampled: with a 1 kHz zero-order-hold controller the errors
/// follow the analytic closed loop to 1e-2 of their initial size on every
/// axis that has feedback. An axis with zero gains (ψ in the paper's
/// trajectory scenario, as the paper chooses) is a double integrator of the
/// hold's disturbance, so there MODEL.md's 1e-2 does not hold (1.6e-2 over
/// 10 s): there, and on every axis, the test asserts instead that the
/// deviation is the hold's own, first order in the period (halving it halves
/// the deviation, ratio 2 ± 0.2).
#[test]
fn zero_order_hold_closed_loop_follows_the_analytic_solution() {
    for scn in closed_loop_cases() {
        let fed_back = match &scn.law {
            Law::AngularVelocity { kv, .. } => kv.map(|k| k != 0.0),
            Law::Trajectory { gains, .. } => {
                gains.kp.zip_map(&gains.kv, |p, v| p != 0.0 || v != 0.0)
            }
        };
        let (dev, _) =
            closed_loop_deviation_axes(&scn, ControlMode::ZeroOrderHold { rate_hz: 1000.0 });
        let (fine, _) =
            closed_loop_deviation_axes(&scn, ControlMode::ZeroOrderHold { rate_hz: 2000.0 });
        for i in 0..3 {
            if fed_back[i] {
                assert!(
                    dev[i] < 1e-2,
                    "{} axis {i}: deviation {:e} of the initial error",
                    scn.name,
                    dev[i]
                );
            }
            let ratio = dev[i] / fine[i];
            assert!(
                (1.8..2.2).contains(&ratio),
                "{} axis {i}: 1 kHz/2 kHz deviation ratio {ratio}",
                scn.name
            );
        }
    }
}
