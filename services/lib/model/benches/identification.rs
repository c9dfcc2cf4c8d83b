//! The online identification's cost: one identifier update (an
//! observation, once a 10-cycle window) and the follower's cycle as a
//! control loop pays it (nine cycles that only store, the tenth that
//! updates). Baseline in the same run: one law evaluation at the same
//! state, so the identification's share of a cycle is visible.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3, Vector6};
use rollo_model::control::LawInput;
use rollo_model::geometry::ContactGeometry;
use rollo_model::identification::{Follower, IdentificationSettings, Identifier, Observation};
use rollo_model::simulation::Scenario;
use rollo_model::terrain::Terrain;

fn identification(c: &mut Criterion) {
    let mut group = c.benchmark_group("identification");
    let scn = Scenario::robot_trajectory();
    let state = scn.initial_state().unwrap();
    let (x, y) = (state.contact.x, state.contact.y);
    let jet = scn.terrain.jet(x, y).unwrap();
    let geom = ContactGeometry::new(x, y, &jet, scn.body.radius, scn.concavity_margin).unwrap();
    let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
    let omega = state.omega;
    let thrusts = Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0);
    let identifier = Identifier::new(scn.body, scn.rotors, IdentificationSettings::default());
    let forces = identifier.rotor_forces(&geom, &q, &thrusts);
    group.bench_function("law_baseline", |b| {
        let integral = Vector3::zeros();
        b.iter(|| {
            let out = scn.law.evaluate(
                &scn.body,
                &LawInput {
                    t: black_box(0.7),
                    geom: &geom,
                    q: &q,
                    omega: black_box(&omega),
                    psi: 0.0,
                    integral: &integral,
                },
            );
            black_box(out.generalized_force)
        })
    });
    group.bench_function("identifier_update", |b| {
        let mut id = identifier.clone();
        let mut k = 0.0f64;
        b.iter(|| {
            k += 1e-3;
            black_box(id.update(&Observation {
                geometry: &geom,
                q,
                omega,
                omega_dot: Vector3::new(1.0 + k.sin(), 2.0, -1.0),
                rotor_forces: forces,
            }))
        })
    });
    group.bench_function("follower_cycle_mean_of_window", |b| {
        let mut f = Follower::new(identifier.clone(), 1e-3);
        let mut t = 0.0f64;
        b.iter(|| {
            // A window's cycles: one update in ten iterations.
            t += 1e-3;
            let w = omega + Vector3::new(t.sin(), 0.0, 0.0);
            black_box(f.cycle(t, &geom, &q, &w, &thrusts))
        })
    });
    group.finish();
}

criterion_group!(benches, identification);
criterion_main!(benches);
