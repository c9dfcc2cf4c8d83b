//! One recorded instant of a run (`trajectory.csv`'s row) and how it is
//! made from a plant's state, its law and its thrusts.

use super::*;

/// One recorded instant of a closed-loop run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// Contact point r_C (m, inertial).
    pub contact: Vector3<f64>,
    /// Centre of the sphere r_P (m, inertial).
    pub centre: Vector3<f64>,
    /// ω (rad/s, inertial).
    pub omega: Vector3<f64>,
    /// ψ (rad).
    pub psi: f64,
    /// The generalized force applied, in the law's coordinates (N·m, or N, N, N·m).
    pub generalized_force: Vector3<f64>,
    /// The tracking error at this instant: ω_d − ω or θ_d − θ_t.
    pub error: Vector3<f64>,
    /// The contact force with ideal rotors realising the held command.
    pub contact_force: ContactForce,
    /// Rotor thrusts (N), ideal minimum-norm allocation.
    pub thrusts: Vector6<f64>,
    /// The larger principal curvature at the contact (1/m).
    pub max_curvature: f64,
    /// τ not produced by the rotors (law coordinates; zero with ideal actuators).
    pub unallocated: Vector3<f64>,
    /// The governor's path time s (s; NaN without a governor).
    pub path_time: f64,
    /// The governor's path rate σ (1 = the reference's timing; NaN without).
    pub path_rate: f64,
    /// [`contact_events`] bits at this instant.
    pub events: u32,
}

/// The record of a plant's current instant under thrusts `thrusts` (N),
/// whose generalized force is `tau_omega` (ω coordinates): the error and the
/// generalized force in `law`'s coordinates (τ = Gᵀ A f), and the contact
/// force those rotors imply.
pub fn sample_of<T: crate::terrain::Terrain>(
    plant: &Plant<T>,
    law: &Law,
    rotors: &RotorGeometry,
    thrusts: &Vector6<f64>,
    tau_omega: &Vector3<f64>,
    unallocated: &Vector3<f64>,
) -> Result<Sample, SimulationError> {
    let t = plant.t;
    let plant_err = |source| SimulationError::Plant { t, source };
    let s = plant.state;
    let (geom, terms) = plant.evaluate(&s).map_err(plant_err)?;
    let out = law.evaluate_with_terms(
        &plant.body,
        &LawInput {
            t,
            geom: &geom,
            q: &s.q,
            omega: &s.omega,
            psi: s.psi,
            integral: &Vector3::zeros(),
        },
        &terms,
    );
    let omega_dot = plant
        .angular_acceleration(&geom, &terms, tau_omega, t)
        .map_err(plant_err)?;
    let red = plant
        .body
        .reduced(&geom, &terms, Coordinates::AngularVelocity, &s.omega);
    let v_dot = red.velocity_rate(&omega_dot);
    let g_p = rotors.wrench(&s.q, thrusts);
    let contact_force = plant.body.contact_force(
        &geom,
        &terms,
        &v_dot.fixed_rows::<3>(0).into(),
        &g_p.fixed_rows::<3>(0).into(),
    );
    Ok(Sample {
        t,
        contact: geom.contact,
        centre: geom.centre(),
        omega: s.omega,
        psi: s.psi,
        generalized_force: out.g.transpose() * g_p,
        error: out.error,
        contact_force,
        thrusts: *thrusts,
        max_curvature: geom.max_curvature,
        unallocated: *unallocated,
        path_time: f64::NAN,
        path_rate: f64::NAN,
        events: 0,
    })
}
