//! One control step, as the controller runs it every cycle: terrain jet →
//! contact geometry → Newton–Euler terms → control law (eq 18 or eq 28).
//! Baseline in the same run: the jet alone, so the law's share is visible.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use rollo_model::control::LawInput;
use rollo_model::geometry::ContactGeometry;
use rollo_model::simulation::Scenario;
use rollo_model::terrain::Terrain;

fn control_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("control_step");
    for scn in [
        Scenario::paper_angular_velocity(),
        Scenario::paper_trajectory(),
    ] {
        let state = scn.initial_state().unwrap();
        let (x, y) = (state.contact.x, state.contact.y);
        let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let omega = state.omega;
        let integral = Vector3::zeros();
        group.bench_function(format!("{}/jet_only", scn.name), |b| {
            b.iter(|| black_box(scn.terrain.jet(black_box(x), black_box(y)).unwrap()))
        });
        group.bench_function(format!("{}/jet_geometry_law", scn.name), |b| {
            b.iter(|| {
                let (x, y) = (black_box(x), black_box(y));
                let jet = scn.terrain.jet(x, y).unwrap();
                let geom = ContactGeometry::new(x, y, &jet, scn.body.radius, scn.concavity_margin)
                    .unwrap();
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
    }
    group.finish();
}

criterion_group!(benches, control_step);
criterion_main!(benches);
