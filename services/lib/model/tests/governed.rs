//! The paper's references with MODEL.md's real rotors (0–6 N): the governed
//! runs keep the path, the contact and the spin, under model error too; the
//! ungoverned ones are seen leaving the ground.

use rollo_model::allocation::bounded::AllocatorSettings;
use rollo_model::governor::Governor;
use rollo_model::simulation::{
    Actuation, ClosedLoop, ContactLossPolicy, ControlMode, Sample, Scenario, SimulationError,
};

const KHZ: ControlMode = ControlMode::ZeroOrderHold { rate_hz: 1000.0 };

fn run(s: &Scenario) -> (ClosedLoop, Vec<Sample>, Result<(), SimulationError>) {
    let mut sim = ClosedLoop::new(s, KHZ).unwrap();
    let mut out = Vec::new();
    let r = sim.run(s.duration, 0.01, |x| out.push(*x));
    (sim, out, r)
}

/// (RMS, max) distance from the contact point to the path after the
/// governor's transition (m), and the mean path rate there.
fn path_error(g: &Governor, samples: &[Sample]) -> (f64, f64, f64) {
    let end = g.progress().unwrap().transition_end;
    let after: Vec<&Sample> = samples.iter().filter(|s| s.t >= end).collect();
    assert!(after.len() > 300, "the transition took the run: {end} s");
    let d: Vec<f64> = after
        .iter()
        .map(|s| {
            g.distance_to_path(s.contact.xy(), s.path_time, 0.5)
                .unwrap()
        })
        .collect();
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    let rate = after.iter().map(|s| s.path_rate).sum::<f64>() / after.len() as f64;
    (rms, d.iter().copied().fold(0.0, f64::max), rate)
}

#[test]
fn the_paper_circle_is_followed_with_real_rotors_on_its_path_not_its_clock() {
    let s = Scenario::robot_trajectory();
    let (sim, samples, r) = run(&s);
    r.unwrap();
    let g = sim.governor.as_ref().unwrap();
    let (rms, max, rate) = path_error(g, &samples);
    // Within a third of the sphere's radius (0.25 m) of the path all the
    // time after the transition (measured: rms 0.025, max 0.062 m), at most
    // of the paper's speed.
    assert!(rms < 0.03 && max < 0.08, "path error rms {rms} max {max} m");
    assert!(rate > 0.75 && rate <= 1.0, "mean path rate {rate}");
    // The contact is kept: the plant checked it at every control instant.
    assert_eq!(sim.contact.checks, 10_001);
    assert_eq!(sim.contact.lost, 0);
    let min_normal = samples
        .iter()
        .map(|x| x.contact_force.normal)
        .fold(f64::INFINITY, f64::min);
    assert!(min_normal > 0.0, "{min_normal}");
    // Every thrust inside its bounds.
    assert!(
        samples
            .iter()
            .all(|x| x.thrusts.iter().all(|f| (0.0..=6.0).contains(f)))
    );
    // ψ has feedback now, with what the rotors leave: it swings while x and
    // y take them all (the transition), then comes back and stays (the
    // paper's, without feedback, drifts away).
    let psi = samples
        .iter()
        .filter(|x| x.t >= s.duration - 3.0)
        .map(|x| x.psi.abs())
        .fold(0.0, f64::max);
    assert!(psi < 0.2, "max |psi| over the last 3 s: {psi} rad");
}

#[test]
fn model_error_of_twenty_percent_in_mass_and_inertia_keeps_the_path_and_contact() {
    for (mass, inertia) in [(1.2, 1.2), (0.8, 0.8), (1.2, 0.8), (0.8, 1.2)] {
        let mut s = Scenario::robot_trajectory();
        let mut truth = s.body;
        truth.mass *= mass;
        truth.inertia_body *= inertia;
        s.plant_body = Some(truth);
        let (sim, samples, r) = run(&s);
        r.unwrap_or_else(|e| panic!("mass x{mass}, inertia x{inertia}: {e}"));
        assert_eq!(sim.contact.lost, 0, "mass x{mass}, inertia x{inertia}");
        let (rms, max, rate) = path_error(sim.governor.as_ref().unwrap(), &samples);
        assert!(
            rms < 0.1 && max < 0.3 && rate > 0.7,
            "mass x{mass}, inertia x{inertia}: path error rms {rms} max {max} m, rate {rate}"
        );
    }
}

#[test]
fn the_angular_velocity_profile_is_followed_with_real_rotors() {
    let s = Scenario::robot_angular_velocity();
    let (sim, samples, r) = run(&s);
    r.unwrap();
    let g = sim.governor.as_ref().unwrap();
    let end = g.progress().unwrap().transition_end;
    let d: Vec<f64> = samples
        .iter()
        .filter(|x| x.t >= end)
        .map(|x| g.distance_to_profile(&x.omega, x.path_time, 0.5).unwrap())
        .collect();
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    assert!(
        d.len() > 100 && rms < 0.05,
        "profile error rms {rms} rad/s over {} samples",
        d.len()
    );
    assert_eq!(sim.contact.lost, 0);
}

#[test]
fn without_the_governor_the_sphere_would_leave_the_ground_and_the_plant_says_so() {
    // The paper's law on real rotors, the motion served before the contact
    // (the allocator as the paper would have it): lift-off is recorded...
    let mut s = Scenario::paper_trajectory();
    s.actuation = Actuation::Bounded(AllocatorSettings {
        contact_first: false,
        ..AllocatorSettings::default()
    });
    let (sim, samples, r) = run(&s);
    r.unwrap();
    assert!(sim.contact.lost > 0 && sim.contact.lost_episodes > 0);
    let flagged = samples
        .iter()
        .filter(|x| x.events & rollo_model::simulation::contact_events::CONTACT_LOST != 0)
        .count();
    let negative = samples
        .iter()
        .filter(|x| x.contact_force.normal < 0.0)
        .count();
    assert_eq!(flagged, negative);
    assert!(flagged > 0);
    // ...and with the policy `Stop`, the run ends at the first one.
    s.on_contact_loss = ContactLossPolicy::Stop;
    let first = sim.contact.first_lost.unwrap();
    let (_, _, r) = run(&s);
    match r {
        Err(SimulationError::ContactLost { t, normal, .. }) => {
            assert_eq!(t, first);
            assert!(normal < 0.0);
        }
        other => panic!("{other:?}"),
    }
    // The contact-first allocator keeps it without a governor, giving way
    // on τ instead.
    let mut s = Scenario::paper_trajectory();
    s.actuation = Actuation::Bounded(AllocatorSettings::default());
    let (sim, _, r) = run(&s);
    r.unwrap();
    assert_eq!(sim.contact.lost, 0);
}
