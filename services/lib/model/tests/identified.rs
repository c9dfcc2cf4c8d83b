//! The online identification in the closed loop (`identification` on the
//! scenario): a robot that is not the model is found while it runs, and
//! the law, the allocator and the governor's envelope that take its
//! estimates keep the path and the contact where the model's own did not.

use rollo_model::dynamics::Body;
use rollo_model::governor::Governor;
use rollo_model::identification::IdentificationSettings;
use rollo_model::simulation::{ClosedLoop, ControlMode, PlantRotors, Sample, Scenario};

const KHZ: ControlMode = ControlMode::ZeroOrderHold { rate_hz: 1000.0 };

/// The robot preset with 30 ms of rotor lag (the corners), the
/// plant's body and rotors changed by `truth`, identifying or not.
fn scenario(truth: impl Fn(&mut Scenario), identify: bool) -> Scenario {
    let mut s = Scenario::robot_trajectory();
    s.rotor_response.time_constant_s = 0.03;
    truth(&mut s);
    s.identification = identify.then(IdentificationSettings::default);
    s
}

fn run(s: &Scenario) -> (ClosedLoop, Vec<Sample>) {
    let mut sim = ClosedLoop::new(s, KHZ).unwrap();
    let mut out = Vec::new();
    sim.run(s.duration, 0.01, |x| out.push(*x)).unwrap();
    (sim, out)
}

/// RMS distance from the contact point to the path after the governor's
/// transition (m).
fn path_rms(g: &Governor, samples: &[Sample]) -> f64 {
    let end = g.progress().unwrap().transition_end;
    let d: Vec<f64> = samples
        .iter()
        .filter(|s| s.t >= end)
        .map(|s| {
            g.distance_to_path(s.contact.xy(), s.path_time, 0.5)
                .unwrap()
        })
        .collect();
    (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt()
}

fn heavier(s: &mut Scenario) {
    s.plant_body = Some(Body {
        mass: 1.2,
        ..s.body
    });
}

/// A robot 20 % heavier than the model: identified within 3 % from the
/// first second on (measured: 0.5 % from 0.02 s), and followed much closer
/// than on the model's mass (measured: path rms 4.3 cm against 25.4 cm).
#[test]
fn a_heavier_robot_is_identified_and_its_path_kept() {
    let (blind, blind_samples) = run(&scenario(heavier, false));
    let (sim, samples) = run(&scenario(heavier, true));
    let after_1s: Vec<_> = sim.identified.iter().filter(|i| i.t >= 1.0).collect();
    assert!(after_1s.len() > 800, "{} updates after 1 s", after_1s.len());
    for i in &after_1s {
        let p = i.parameters;
        assert!(
            (p.mass_scale / 1.2 - 1.0).abs() < 0.03,
            "at {} s: {p:?}",
            i.t
        );
        assert!((p.inertia_scale - 1.0).abs() < 0.03, "at {} s: {p:?}", i.t);
    }
    let rms = path_rms(sim.governor.as_ref().unwrap(), &samples);
    let blind_rms = path_rms(blind.governor.as_ref().unwrap(), &blind_samples);
    assert!(
        rms < 0.5 * blind_rms,
        "path rms {rms} m, on the model's mass {blind_rms} m"
    );
    assert_eq!(sim.contact.lost, 0);
}

/// A robot 20 % lighter than the model slips where the friction is
/// predicted with the model's mass (measured: at 9.8 % of the instants);
/// with its mass identified, at most 0.5 % (measured: none; 2.75 % without
/// the rotor lag, where the slips are the governor's, not the mass's).
#[test]
fn a_lighter_robot_identified_does_not_slip() {
    let lighter = |s: &mut Scenario| {
        s.plant_body = Some(Body {
            mass: 0.8,
            ..s.body
        });
    };
    let (blind, _) = run(&scenario(lighter, false));
    let (sim, _) = run(&scenario(lighter, true));
    assert!(
        blind.contact.slipping * 100 > 5 * blind.contact.checks,
        "the model's mass: slip at {} of {}",
        blind.contact.slipping,
        blind.contact.checks
    );
    assert!(
        sim.contact.slipping * 200 <= sim.contact.checks,
        "identified: slip at {} of {}",
        sim.contact.slipping,
        sim.contact.checks
    );
    assert_eq!(sim.contact.lost, 0);
    let m = sim.parameters().unwrap().mass_scale;
    assert!((m / 0.8 - 1.0).abs() < 0.03, "{m}");
}

/// One rotor 10 % stronger: the motion tells it apart, its gain above
/// every other's by at least 8 % (the truth: 10 %), and the mass over the
/// mean gain within 3 % (the mean gain held at 1). Measured over the last
/// 8 s: gain 4 at 1.092 of a told 1.082, the others 0.964–0.990 of 0.984
/// (rotor 2's 2 % low in every corner: a bias of the window's
/// approximation, not noise, ±0.3 %), mass 0.988 of 0.984.
#[test]
fn an_unequal_rotor_is_told_apart() {
    let unequal = |s: &mut Scenario| {
        s.plant_rotors = Some(PlantRotors {
            response: s.rotor_response,
            gains: [1.0, 1.0, 1.0, 1.1, 1.0, 1.0],
        });
    };
    let (sim, _) = run(&scenario(unequal, true));
    let mean = 6.1 / 6.0;
    let p = sim.parameters().unwrap();
    let k = p.rotor_gains;
    for (i, other) in k.iter().enumerate().filter(|(i, _)| *i != 3) {
        assert!(
            k[3] > 1.08 * other,
            "gain 4 {} against gain {} {other} ({p:?})",
            k[3],
            i + 1
        );
    }
    assert!((p.mass_scale * mean - 1.0).abs() < 0.03, "{p:?}");
    assert_eq!(sim.contact.lost, 0);
}
