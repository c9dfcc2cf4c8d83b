//! Property tests of the bounded allocator against a general QP solver
//! (Clarabel, an interior-point method): exact where feasible, minimal
//! residual where not, the same thrusts as the reference QP, bounds held,
//! contact conditions kept where the reference says they can be.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{Matrix3x6, Matrix6x3, UnitQuaternion, Vector3, Vector6};
use proptest::prelude::*;
use rollo_model::allocation::RotorGeometry;
use rollo_model::allocation::bounded::{Allocator, AllocatorSettings, ContactModel};
use rollo_model::geometry::ContactGeometry;
use rollo_model::terrain::{AnalyticTerrain, Terrain};

fn dense(m: &[Vec<f64>]) -> CscMatrix<f64> {
    let rows = m.len();
    let cols = m.first().map_or(0, Vec::len);
    let mut colptr = vec![0];
    let mut rowval = vec![];
    let mut nzval = vec![];
    for j in 0..cols {
        for (i, row) in m.iter().enumerate() {
            if row[j] != 0.0 {
                rowval.push(i);
                nzval.push(row[j]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

/// min ½ fᵀPf + qᵀf s.t. E f = e, C f ≤ d, lo ≤ f ≤ hi, with Clarabel.
#[allow(clippy::too_many_arguments)]
fn reference_qp(
    p: &[Vec<f64>],
    q: &[f64],
    eq: &[(Vec<f64>, f64)],
    ineq: &[(Vec<f64>, f64)],
    lo: f64,
    hi: f64,
) -> Option<Vec<f64>> {
    let mut a = vec![];
    let mut b = vec![];
    for (row, v) in eq {
        a.push(row.clone());
        b.push(*v);
    }
    for i in 0..6 {
        let mut e = vec![0.0; 6];
        e[i] = 1.0;
        a.push(e.clone());
        b.push(hi);
        e[i] = -1.0;
        a.push(e);
        b.push(-lo);
    }
    for (row, v) in ineq {
        a.push(row.clone());
        b.push(*v);
    }
    let cones = [
        SupportedConeT::ZeroConeT(eq.len()),
        SupportedConeT::NonnegativeConeT(12 + ineq.len()),
    ];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .build()
        .unwrap();
    let pm = dense(p).to_triu();
    let am = dense(&a);
    let mut solver = DefaultSolver::new(&pm, q, &am, &b, &cones, settings).ok()?;
    solver.solve();
    matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    )
    .then(|| solver.solution.x.clone())
}

fn rows3x6(b: &Matrix3x6<f64>) -> Vec<Vec<f64>> {
    (0..3)
        .map(|i| (0..6).map(|j| b[(i, j)]).collect())
        .collect()
}

struct Case {
    g: Matrix6x3<f64>,
    q: UnitQuaternion<f64>,
    n: Vector3<f64>,
}

fn case(terrain: usize, x: f64, y: f64, rot: [f64; 3], trajectory: bool) -> Option<Case> {
    let t = match terrain {
        0 => AnalyticTerrain::paper_bowl(),
        1 => AnalyticTerrain::paper_crater(),
        _ => AnalyticTerrain::InclinedPlane {
            height: 0.0,
            slope_x: 0.3,
            slope_y: -0.2,
        },
    };
    let jet = t.jet(x, y).ok()?;
    let geom = ContactGeometry::new(x, y, &jet, 0.25, 0.05).ok()?;
    Some(Case {
        g: if trajectory { geom.b_t() } else { geom.b() },
        q: UnitQuaternion::from_scaled_axis(Vector3::from(rot)),
        n: geom.n,
    })
}

fn settings(contact: bool) -> AllocatorSettings {
    AllocatorSettings {
        preferred: Vector6::repeat(1.0),
        contact_constraints: contact,
        ..AllocatorSettings::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Without contact conditions: exact where feasible (residual < 1e-9),
    /// bounds held, the reference QP's thrusts; where infeasible, the
    /// residual is the reference's minimal one.
    #[test]
    fn matches_the_reference_qp(terrain in 0usize..3, x in -2.0..2.0f64, y in -2.0..2.0f64,
                                rot in prop::array::uniform3(-3.0..3.0f64), traj in any::<bool>(),
                                tau in prop::array::uniform3(-1.0..1.0f64), scale in prop::sample::select(vec![0.1, 1.0, 3.0, 10.0])) {
        let Some(c) = case(terrain, x, y, rot, traj) else { return Ok(()) };
        let rotors = RotorGeometry::hexacopter_default();
        let tau = Vector3::from(tau) * scale;
        let mut alloc = Allocator::new(rotors, settings(false));
        let out = alloc.solve(&c.g, &c.q, &tau, None);
        let f = out.thrusts;
        prop_assert!(f.iter().all(|v| (rotors.thrust_min..=rotors.thrust_max).contains(v)), "bounds {f}");
        let b: Matrix3x6<f64> = c.g.transpose() * rotors.inertial_unit_wrenches(&c.q);
        // Stage 1 reference: min |B f − τ|² s.t. bounds.
        let btb = b.transpose() * b;
        let p1: Vec<Vec<f64>> = (0..6).map(|i| (0..6).map(|j| 2.0 * btb[(i, j)]).collect()).collect();
        let q1: Vec<f64> = (-(2.0 * b.transpose() * tau)).iter().copied().collect();
        let r1 = reference_qp(&p1, &q1, &[], &[], rotors.thrust_min, rotors.thrust_max).expect("reference solves");
        let f1 = Vector6::from_column_slice(&r1);
        let best = (b * f1 - tau).norm();
        let ours = out.residual.norm();
        if best < 1e-7 * (1.0 + tau.norm()) {
            prop_assert!(ours < 1e-9, "feasible but residual {ours:e}");
            // Stage 2 reference: min |f − f_ref|² s.t. B f = τ, bounds.
            let p2: Vec<Vec<f64>> = (0..6).map(|i| (0..6).map(|j| if i == j { 2.0 } else { 0.0 }).collect()).collect();
            let q2 = vec![-2.0; 6];
            let eq: Vec<(Vec<f64>, f64)> = rows3x6(&b).into_iter().zip(tau.iter().copied()).collect();
            let r2 = reference_qp(&p2, &q2, &eq, &[], rotors.thrust_min, rotors.thrust_max).expect("reference solves");
            let f2 = Vector6::from_column_slice(&r2);
            prop_assert!((f - f2).norm() < 1e-5 * (1.0 + f2.norm()), "ours {f} vs reference {f2}");
            prop_assert!(!out.saturated(&tau));
        } else {
            prop_assert!(ours <= best * (1.0 + 1e-6) + 1e-9, "residual {ours:e} vs minimal {best:e}");
            prop_assert!(out.saturated(&tau));
        }
    }

    /// With contact conditions: wherever the reference QP finds thrusts that
    /// produce τ exactly and keep the normal-force margin and the friction
    /// pyramid (of μ, or of μ − `friction_margin`), ours do too, with the
    /// same thrust cost.
    #[test]
    fn keeps_the_contact_where_the_reference_can(terrain in 0usize..3, x in -2.0..2.0f64, y in -2.0..2.0f64,
                                                  rot in prop::array::uniform3(-3.0..3.0f64),
                                                  tau in prop::array::uniform3(-0.5..0.5f64),
                                                  l0 in prop::array::uniform3(-3.0..3.0f64), ln in 3.0..15.0f64,
                                                  margin in prop::sample::select(vec![0.0, 0.3])) {
        let Some(c) = case(terrain, x, y, rot, false) else { return Ok(()) };
        let rotors = RotorGeometry::hexacopter_default();
        let tau = Vector3::from(tau);
        let lambda0 = c.n * ln + Vector3::from(l0);
        let cm = ContactModel { force_without_rotors: lambda0, normal: c.n, force_per_generalized_force: nalgebra::Matrix3::zeros() };
        // With a margin on μ the pyramid is the cone of μ − margin's.
        let s = AllocatorSettings { friction_margin: margin, ..settings(true) };
        let mut alloc = Allocator::new(rotors, s);
        let out = alloc.solve(&c.g, &c.q, &tau, Some(&cm));
        let a = rotors.inertial_unit_wrenches(&c.q);
        let b: Matrix3x6<f64> = c.g.transpose() * a;
        let pf = a.fixed_view::<3, 6>(0, 0).into_owned();
        // The same linear contact rows as the allocator (8-face pyramid).
        let n = c.n;
        let t1 = n.cross(&Vector3::x()).try_normalize(1e-6).unwrap_or_else(|| n.cross(&Vector3::y()).normalize());
        let t2 = n.cross(&t1);
        let mu = (s.friction - s.friction_margin) * (std::f64::consts::PI / 8.0).cos();
        let mut ineq = vec![((pf.transpose() * n).iter().copied().collect::<Vec<_>>(), n.dot(&lambda0) - s.normal_force_margin)];
        for j in 0..8 {
            let ang = std::f64::consts::TAU * j as f64 / 8.0;
            let d = t1 * ang.cos() + t2 * ang.sin() - mu * n;
            ineq.push(((-(pf.transpose() * d)).iter().copied().collect(), -d.dot(&lambda0)));
        }
        let p2: Vec<Vec<f64>> = (0..6).map(|i| (0..6).map(|j| if i == j { 2.0 } else { 0.0 }).collect()).collect();
        let q2 = vec![-2.0; 6];
        let eq: Vec<(Vec<f64>, f64)> = rows3x6(&b).into_iter().zip(tau.iter().copied()).collect();
        if let Some(r) = reference_qp(&p2, &q2, &eq, &ineq, rotors.thrust_min, rotors.thrust_max) {
            let fr = Vector6::from_column_slice(&r);
            if (b * fr - tau).norm() < 1e-7 && !out.saturated(&tau) {
                prop_assert!(!out.normal_force_low, "normal force {} below margin", out.normal_force);
                for (row, bound) in &ineq {
                    let v: f64 = row.iter().zip(out.thrusts.iter()).map(|(a, f)| a * f).sum();
                    prop_assert!(v <= bound + 1e-6, "contact row violated: {v} > {bound}");
                }
                let cost = |f: &Vector6<f64>| (f - Vector6::repeat(1.0)).norm_squared();
                prop_assert!(cost(&out.thrusts) <= cost(&fr) * (1.0 + 1e-5) + 1e-7,
                    "thrust cost {} vs reference {}", cost(&out.thrusts), cost(&fr));
            }
        }
    }
}

/// Warm starts change nothing but the iteration count, and the cap gives a
/// feasible answer.
#[test]
fn warm_start_and_iteration_cap() {
    let c = case(0, 3.0, 6.0, [0.1, 0.2, 0.3], true).unwrap();
    let rotors = RotorGeometry::hexacopter_default();
    let tau = Vector3::new(2.0, -1.5, 0.2);
    let mut cold = Allocator::new(rotors, settings(false));
    let first = cold.solve(&c.g, &c.q, &tau, None);
    let again = cold.solve(&c.g, &c.q, &tau, None);
    assert!((first.thrusts - again.thrusts).norm() < 1e-9);
    assert!(again.iterations <= first.iterations);
    let mut capped = Allocator::new(
        rotors,
        AllocatorSettings {
            max_iterations: 1,
            ..settings(false)
        },
    );
    let out = capped.solve(&c.g, &c.q, &Vector3::new(20.0, -9.0, 3.0), None);
    assert!(
        out.thrusts
            .iter()
            .all(|v| (rotors.thrust_min..=rotors.thrust_max).contains(v))
    );
    assert!(out.iterations <= 2);
}

/// With rotors that lag (T = 30 ms) and a 5 ms lead, the allocator asks of
/// the command what the rotors produce 5 ms after it: from rest, f(Δ) =
/// (1 − e^{−Δ/T}) u produces τ exactly; the contact force it predicts is
/// that of f(Δ); and its model of the rotors follows its own commands.
#[test]
fn a_lead_asks_of_the_command_what_the_rotors_will_produce() {
    use rollo_model::allocation::response::RotorResponse;
    let c = case(2, 0.3, -0.4, [0.2, -0.1, 0.4], false).unwrap();
    let rotors = RotorGeometry::hexacopter_default();
    let lag = RotorResponse {
        time_constant_s: 0.03,
        rate_limit_n_per_s: f64::INFINITY,
    };
    let s = AllocatorSettings {
        rotor_lead_s: 0.005,
        ..settings(true)
    };
    let mut alloc = Allocator::new(rotors, s).with_response(lag);
    let tau = Vector3::new(0.02, -0.01, 0.005);
    let cm = ContactModel {
        force_without_rotors: c.n * 10.0,
        normal: c.n,
        force_per_generalized_force: nalgebra::Matrix3::zeros(),
    };
    let out = alloc.solve_at(0.0, &c.g, &c.q, &tau, Some(&cm));
    let a = 1.0 - (-0.005f64 / 0.03).exp();
    let b: Matrix3x6<f64> = c.g.transpose() * rotors.inertial_unit_wrenches(&c.q);
    let f_lead = out.thrusts * a;
    assert!(!out.saturated(&tau), "{out:?}");
    assert!(
        (b * f_lead - tau).norm() < 1e-9,
        "{}",
        (b * f_lead - tau).norm()
    );
    let pf = rotors
        .inertial_unit_wrenches(&c.q)
        .fixed_view::<3, 6>(0, 0)
        .into_owned();
    let lambda = cm.force_without_rotors - pf * f_lead;
    assert!((out.normal_force - lambda.dot(&c.n)).abs() < 1e-9);
    assert!((alloc.produced_at(0.005) - f_lead).norm() < 1e-12);
    // Without a lead, the same as today's allocator, to the bit.
    let mut plain = Allocator::new(rotors, settings(true)).with_response(lag);
    let mut today = Allocator::new(rotors, settings(true));
    assert_eq!(
        plain.solve_at(0.0, &c.g, &c.q, &tau, Some(&cm)),
        today.solve(&c.g, &c.q, &tau, Some(&cm))
    );
}
