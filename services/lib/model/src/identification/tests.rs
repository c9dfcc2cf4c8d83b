use nalgebra::{Matrix3x6, UnitQuaternion, Vector3, Vector6};

use super::*;
use crate::geometry::ContactGeometry;
use crate::noise::Gaussian;
use crate::simulation::Scenario;
use crate::terrain::Terrain;

/// A robot whose true parameters are `truth` (relative to the model's),
/// moving through random states of the robot scenario's terrain under
/// random thrusts: the observations of its exact dynamics.
struct World {
    scn: Scenario,
    truth: Parameters,
    rng: Gaussian,
}

impl World {
    fn new(truth: Parameters, seed: u64) -> Self {
        Self {
            scn: Scenario::robot_trajectory(),
            truth,
            rng: Gaussian::new(seed, 1.0),
        }
    }

    fn geometry(&mut self) -> ContactGeometry {
        let c = self.scn.initial_state().unwrap().contact;
        let (x, y) = (
            c.x + 2.0 * self.rng.uniform() - 1.0,
            c.y + 2.0 * self.rng.uniform() - 1.0,
        );
        let jet = self.scn.terrain.jet(x, y).unwrap();
        ContactGeometry::new(x, y, &jet, self.scn.body.radius, 0.05).unwrap()
    }

    /// A random state and thrusts, and the ω̇ the true robot answers with.
    fn sample(
        &mut self,
    ) -> (
        ContactGeometry,
        UnitQuaternion<f64>,
        Vector3<f64>,
        Vector6<f64>,
        Vector3<f64>,
    ) {
        let geom = self.geometry();
        let mut v = || 2.0 * self.rng.uniform() - 1.0;
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(v(), v(), v()) * 3.0);
        let omega = Vector3::new(v(), v(), v()) * 6.0;
        let thrusts = Vector6::from_fn(|_, _| 3.0 + 3.0 * v());
        let omega_dot = self.true_acceleration(&geom, &q, &omega, &thrusts);
        (geom, q, omega, thrusts, omega_dot)
    }

    fn true_acceleration(
        &self,
        geom: &ContactGeometry,
        q: &UnitQuaternion<f64>,
        omega: &Vector3<f64>,
        thrusts: &Vector6<f64>,
    ) -> Vector3<f64> {
        let body = self.truth.scale(&self.scn.body);
        let terms = body.terms(geom, q, omega);
        let reduced = body.reduced(geom, &terms, Coordinates::AngularVelocity, omega);
        let produced = thrusts.component_mul(&Vector6::from(self.truth.rotor_gains));
        let tau = geom.b().transpose() * self.scn.rotors.wrench(q, &produced);
        reduced.acceleration(&tau).unwrap()
    }

    /// `n` exact observations of the robot into `id`.
    fn teach(&mut self, id: &mut Identifier, n: usize) {
        for _ in 0..n {
            let (geom, q, omega, thrusts, omega_dot) = self.sample();
            id.update(&Observation {
                geometry: &geom,
                q,
                omega,
                omega_dot,
                rotor_forces: id.rotor_forces(&geom, &q, &thrusts),
            });
        }
    }

    fn identifier(&self, settings: IdentificationSettings) -> Identifier {
        Identifier::new(self.scn.body, self.scn.rotors, settings)
    }
}

/// What the identification can tell: the truth with its mean gain at 1.
fn told(truth: &Parameters) -> Parameters {
    let mean = truth.rotor_gains.iter().sum::<f64>() / 6.0;
    Parameters {
        mass_scale: truth.mass_scale / mean,
        inertia_scale: truth.inertia_scale / mean,
        drag_scale: truth.drag_scale / mean,
        rotor_gains: truth.rotor_gains.map(|k| k / mean),
    }
}

/// Within [mass, inertia, drag, gains] of each other.
fn assert_near(got: &Parameters, want: &Parameters, tol: [f64; 4]) {
    assert!(
        (got.mass_scale - want.mass_scale).abs() < tol[0],
        "mass {got:?} vs {want:?}"
    );
    assert!(
        (got.inertia_scale - want.inertia_scale).abs() < tol[1],
        "inertia {got:?} vs {want:?}"
    );
    assert!(
        (got.drag_scale - want.drag_scale).abs() < tol[2],
        "drag {got:?} vs {want:?}"
    );
    for (g, w) in got.rotor_gains.iter().zip(want.rotor_gains) {
        assert!((g - w).abs() < tol[3], "gains {got:?} vs {want:?}");
    }
}

const HEAVY: Parameters = Parameters {
    mass_scale: 1.18,
    inertia_scale: 0.85,
    drag_scale: 1.5,
    rotor_gains: [1.08, 1.0, 0.93, 1.0, 1.0, 1.02],
};

/// Exact observations of a heavier, draggier robot with unequal rotors:
/// the estimates reach what the motion can tell, mass and gains to 1e-5.
#[test]
fn it_finds_a_robot_that_differs_from_the_model() {
    let mut w = World::new(HEAVY, 7);
    let mut id = w.identifier(IdentificationSettings {
        forgetting: 1.0,
        ..IdentificationSettings::default()
    });
    w.teach(&mut id, 4000);
    let p = id.parameters();
    // The drag is the least excited (its force is a few % of the rotors'):
    // the prior's pull on it fades as 1/n.
    assert_near(&p, &told(&HEAVY), [1e-5, 1e-4, 1e-3, 1e-5]);
    assert!((p.rotor_gains.iter().sum::<f64>() - 6.0).abs() < 1e-12);
    // The scaled model moves as the robot does.
    let (geom, q, omega, thrusts, omega_dot) = w.sample();
    let mut model = World::new(p, 0);
    model.scn = w.scn.clone();
    let again = model.true_acceleration(&geom, &q, &omega, &thrusts);
    // (to 1e-4: what is left of the drag's prior)
    assert!((again - omega_dot).norm() < 1e-4 * omega_dot.norm().max(1.0));
}

/// With noise on ω̇ as an estimator leaves it (0.5 rad/s²) the estimates
/// still come within 2 % of mass and gains, from 2 000 samples (2 s at
/// 1 kHz), forgetting as it runs.
#[test]
fn it_finds_it_through_an_estimator_s_noise() {
    let mut w = World::new(HEAVY, 11);
    let mut noise = Gaussian::new(99, 0.5);
    let mut id = w.identifier(IdentificationSettings::default());
    for _ in 0..2000 {
        let (geom, q, omega, thrusts, omega_dot) = w.sample();
        let n = Vector3::new(noise.sample(), noise.sample(), noise.sample());
        id.update(&Observation {
            geometry: &geom,
            q,
            omega,
            omega_dot: omega_dot + n,
            rotor_forces: id.rotor_forces(&geom, &q, &thrusts),
        });
    }
    assert_near(&id.parameters(), &told(&HEAVY), [0.02, 0.05, 0.6, 0.02]);
}

/// A robot at rest on flat ground, rotors off, its estimate's ω̇ only noise
/// below the excitation threshold: 10 000 samples change nothing, to the
/// bit, and the covariance does not grow. Held still on a slope by the
/// thrusts that balance gravity, it is excited (gravity's torque against
/// the rotors') and the estimates stay where they are.
#[test]
fn a_robot_at_rest_teaches_nothing_and_nothing_drifts() {
    let mut w = World::new(Parameters::NOMINAL, 3);
    let mut id = w.identifier(IdentificationSettings::default());
    let (before, std_before) = (id.parameters(), id.std());
    let mut noise = Gaussian::new(5, 0.02);
    let flat =
        ContactGeometry::new(0.0, 0.0, &Default::default(), w.scn.body.radius, 0.05).unwrap();
    for _ in 0..10_000 {
        let n = Vector3::new(noise.sample(), noise.sample(), noise.sample());
        let o = Observation {
            geometry: &flat,
            q: UnitQuaternion::identity(),
            omega: Vector3::zeros(),
            omega_dot: n,
            rotor_forces: Matrix3x6::zeros(),
        };
        assert_eq!(id.update(&o), Outcome::NotExcited);
    }
    assert_eq!(id.parameters(), before);
    assert_eq!(id.std(), std_before);
    assert_eq!(id.counts().not_excited, 10_000);
    // On a slope: the thrusts that hold the robot still (minimum norm,
    // ideal rotors) against gravity's torque about the contact.
    let slope = w.geometry();
    let q = UnitQuaternion::identity();
    let body = w.scn.body;
    let terms = body.terms(&slope, &q, &Vector3::zeros());
    let reduced = body.reduced(
        &slope,
        &terms,
        Coordinates::AngularVelocity,
        &Vector3::zeros(),
    );
    let hold = w
        .scn
        .rotors
        .allocate_ideal(&slope.b(), &q, &reduced.bias)
        .unwrap();
    assert!(reduced.bias.norm() > 0.1, "a slope: {}", reduced.bias);
    for _ in 0..1000 {
        let o = Observation {
            geometry: &slope,
            q,
            omega: Vector3::zeros(),
            omega_dot: Vector3::zeros(),
            rotor_forces: id.rotor_forces(&slope, &q, &hold),
        };
        assert_eq!(id.update(&o), Outcome::Updated);
    }
    assert_near(
        &id.parameters(),
        &Parameters::NOMINAL,
        [1e-9, 1e-9, 1e-9, 1e-9],
    );
}

/// Rolling steadily on flat ground at constant thrusts excites the gains
/// but not the mass (no acceleration, no gravity torque): the mass holds
/// still while the gains move, and the covariance of the mass stays where
/// it was.
#[test]
fn a_parameter_that_is_not_excited_is_held() {
    let w = World::new(Parameters::NOMINAL, 3);
    let mut id = w.identifier(IdentificationSettings::default());
    let jet = crate::terrain::Jet::default();
    let geom = ContactGeometry::new(0.0, 0.0, &jet, w.scn.body.radius, 0.05).unwrap();
    let mass_std = id.std()[0];
    let thrusts = Vector6::new(1.0, 2.0, 1.0, 2.0, 1.0, 2.0);
    for _ in 0..1000 {
        let o = Observation {
            geometry: &geom,
            q: UnitQuaternion::identity(),
            omega: Vector3::zeros(),
            omega_dot: Vector3::zeros(),
            rotor_forces: id.rotor_forces(&geom, &UnitQuaternion::identity(), &thrusts),
        };
        assert_eq!(id.update(&o), Outcome::Updated);
    }
    assert_eq!(id.parameters().mass_scale, 1.0);
    assert_eq!(id.parameters().inertia_scale, 1.0, "no ω̇, no ω: no inertia");
    assert_eq!(id.std()[0], mass_std);
}

/// A robot far outside the bands (mass ×2) leaves its estimate at the
/// band's edge, counted; non-finite values are refused and change nothing.
#[test]
fn estimates_stay_in_their_bands_and_bad_values_are_refused() {
    let truth = Parameters {
        mass_scale: 2.0,
        ..Parameters::NOMINAL
    };
    let mut w = World::new(truth, 13);
    let mut id = w.identifier(IdentificationSettings::default());
    w.teach(&mut id, 500);
    let p = id.parameters();
    assert_eq!(p.mass_scale, 1.3);
    assert!(id.counts().clamped > 0);
    for g in p.rotor_gains {
        assert!((0.8..=1.2).contains(&g), "{p:?}");
    }
    let (geom, q, omega, thrusts, _) = w.sample();
    let o = Observation {
        geometry: &geom,
        q,
        omega,
        omega_dot: Vector3::new(f64::NAN, 0.0, 0.0),
        rotor_forces: id.rotor_forces(&geom, &q, &thrusts),
    };
    assert_eq!(id.update(&o), Outcome::Refused);
    assert_eq!(id.parameters(), p);
    assert_eq!(id.counts().refused, 1);
}

/// A payload dropped halfway (mass 1.2 → 0.9): forgetting follows it
/// within 2 000 samples (2 s at 1 kHz) to 2 %.
#[test]
fn forgetting_follows_a_change_of_mass() {
    let mut w = World::new(
        Parameters {
            mass_scale: 1.2,
            ..Parameters::NOMINAL
        },
        17,
    );
    let mut id = w.identifier(IdentificationSettings::default());
    w.teach(&mut id, 1000);
    assert!((id.parameters().mass_scale - 1.2).abs() < 0.01);
    w.truth.mass_scale = 0.9;
    w.teach(&mut id, 2000);
    let m = id.parameters().mass_scale;
    assert!((m - 0.9).abs() < 0.02, "{m}");
}
