//! The controller's messages to and from the law's terms: the law on an
//! estimate, the wrench request for its output, the path a command asks for.

use super::*;

/// The law on an estimate toward `target`: orientation and ω from `e`, the
/// terrain from `geom`.
pub fn evaluate_on_estimate(
    law: &Law,
    body: &Body,
    geom: &ContactGeometry,
    e: &StateEstimate,
    integral: &Vector3<f64>,
    target: &Target,
) -> ControlOutput {
    let q = UnitQuaternion::new_normalize(Quaternion::new(
        e.orientation[0],
        e.orientation[1],
        e.orientation[2],
        e.orientation[3],
    ));
    let omega = Vector3::from(e.omega);
    let terms = body.terms(geom, &q, &omega);
    law.evaluate_target(
        body,
        &LawInput {
            t: e.sample_time_s,
            geom,
            q: &q,
            omega: &omega,
            psi: e.psi,
            integral,
        },
        &terms,
        target,
    )
}

/// The wrench request for the law's output `out` on estimate `e`.
pub fn wrench_request(
    out: &ControlOutput,
    e: &StateEstimate,
    sequence: u64,
    publish_ns: u64,
    flags: u32,
) -> WrenchRequest {
    let gt = out.g.transpose();
    WrenchRequest {
        header: Header::new(sequence, publish_ns, e.header.origin_ns),
        sample_time_s: e.sample_time_s,
        estimate_sequence: e.header.seq,
        coordinates: match out.coords {
            Coordinates::AngularVelocity => coordinates::ANGULAR_VELOCITY,
            Coordinates::ContactPoint => coordinates::CONTACT_POINT,
        },
        flags,
        generalized_force: out.generalized_force.into(),
        g_transpose: [0, 1, 2].map(|i| [0, 1, 2, 3, 4, 5].map(|j| gt[(i, j)])),
        orientation: e.orientation,
        error: out.error.into(),
        contact_force_without_rotors: out.contact_force_without_rotors.into(),
        contact_normal: out.normal.into(),
        contact_force_per_generalized_force: {
            let c = out.contact_force_per_generalized_force;
            [0, 1, 2].map(|i| [c[(i, 0)], c[(i, 1)], c[(i, 2)]])
        },
    }
}

/// The path a checked [`PathCommand`] asks for ([`path_kind`]).
pub fn new_path(m: &PathCommand) -> NewPath {
    let p = m.parameters;
    let reference = match m.kind {
        path_kind::CIRCLE => NewReference::Trajectory(TrajectoryReference::Circle {
            centre: [p[0], p[1]],
            radius: p[2],
            rate: p[3],
            phase: p[4],
        }),
        path_kind::FIGURE_EIGHT => NewReference::Trajectory(TrajectoryReference::FigureEight {
            centre: [p[0], p[1]],
            half_width: p[2],
            height: p[3],
            rate: p[4],
        }),
        _ => NewReference::AngularVelocity(AngularVelocityReference::Constant {
            omega: [p[0], p[1], p[2]],
        }),
    };
    NewPath {
        start_time_s: m.start_time_s,
        id: m.command_id,
        reference,
    }
}
