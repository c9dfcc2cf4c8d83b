//! The set's scene as Foxglove messages: the terrain, the path, the sphere,
//! the contact, its force and the rotors' thrusts ([`rollo_scene`] parts to
//! `foxglove.SceneUpdate` entities).

use anyhow::Result;
use foxglove::messages::{
    ArrowPrimitive, Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, TriangleListPrimitive, Vector3 as FVector3, line_primitive,
};
use nalgebra::{UnitQuaternion, Vector3};
use rollo_interfaces::{RotorCommand, StateEstimate, TrueState};
use rollo_model::terrain::Terrain;
use rollo_runtime::config::RunConfig;
use rollo_scene::{ArrowScale, Bounds, RobotState, Scene, Trail};

fn point(p: [f64; 3]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn colour(c: rollo_scene::Rgba) -> Color {
    Color {
        r: c.0[0],
        g: c.0[1],
        b: c.0[2],
        a: c.0[3],
    }
}

fn pose(p: [f64; 3], q: [f64; 4]) -> Pose {
    Pose {
        position: Some(FVector3 {
            x: p[0],
            y: p[1],
            z: p[2],
        }),
        orientation: Some(Quaternion {
            w: q[0],
            x: q[1],
            y: q[2],
            z: q[3],
        }),
    }
}

/// A scene as Foxglove's SceneUpdate: one entity per part, in frame `world`.
pub fn scene_update(scene: &Scene) -> SceneUpdate {
    let entity = |id: &str| SceneEntity {
        frame_id: "world".into(),
        id: id.into(),
        ..SceneEntity::default()
    };
    let mut entities = Vec::new();
    if let Some(m) = &scene.terrain {
        let mut e = entity("terrain");
        e.triangles.push(TriangleListPrimitive {
            pose: Some(pose([0.0; 3], [1.0, 0.0, 0.0, 0.0])),
            points: m.vertices.iter().copied().map(point).collect(),
            color: None,
            colors: m.colors.iter().copied().map(colour).collect(),
            indices: m.triangles.iter().flatten().copied().collect(),
        });
        entities.push(e);
    }
    for l in &scene.lines {
        let mut e = entity(l.id);
        e.lines.push(LinePrimitive {
            r#type: line_primitive::Type::LineStrip as i32,
            pose: Some(pose([0.0; 3], [1.0, 0.0, 0.0, 0.0])),
            thickness: l.width,
            scale_invariant: false,
            points: l.points.iter().copied().map(point).collect(),
            color: Some(colour(l.color)),
            colors: Vec::new(),
            indices: Vec::new(),
        });
        entities.push(e);
    }
    for b in &scene.balls {
        let mut e = entity(b.id);
        e.spheres.push(SpherePrimitive {
            pose: Some(pose(b.centre, b.orientation)),
            size: Some(FVector3 {
                x: 2.0 * b.radius,
                y: 2.0 * b.radius,
                z: 2.0 * b.radius,
            }),
            color: Some(colour(b.color)),
        });
        entities.push(e);
    }
    if !scene.arrows.is_empty() {
        let mut e = entity("arrows");
        for a in &scene.arrows {
            let d = Vector3::from(a.to) - Vector3::from(a.from);
            let len = d.norm();
            // A Foxglove arrow points along its pose's +x.
            let q = UnitQuaternion::rotation_between(&Vector3::x(), &d).unwrap_or_else(|| {
                UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI)
            });
            let head = (0.25 * len).min(0.08);
            e.arrows.push(ArrowPrimitive {
                pose: Some(pose(a.from, [q.w, q.i, q.j, q.k])),
                shaft_length: len - head,
                shaft_diameter: 0.012,
                head_length: head,
                head_diameter: 0.03,
                color: Some(colour(a.color)),
            });
        }
        entities.push(e);
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// The parts of the scene that do not move: the terrain mesh and the
/// reference path.
pub struct StaticScene {
    /// The terrain mesh.
    pub terrain: rollo_scene::Mesh,
    /// The reference path on the terrain (none for an angular-velocity law).
    pub reference: Option<rollo_scene::Polyline>,
    /// Where the mesh is.
    pub bounds: Bounds,
}

/// The terrain mesh over the reference path and the start (4 m around it),
/// and the path itself, for `run`'s scenario on the terrain the set serves.
pub fn static_scene(run: &RunConfig) -> Result<StaticScene> {
    let scenario = run.scenario()?;
    let terrain = rollo_terrain_map::served(run, &scenario.terrain)?;
    let path = rollo_scene::reference_path(&scenario.law, scenario.duration, 0.02);
    let mut around = path.clone().unwrap_or_default();
    around.push(scenario.initial_contact);
    let bounds = Bounds::around(&around, 2.0).expect("at least the start");
    Ok(StaticScene {
        terrain: rollo_scene::terrain_mesh(&terrain, bounds, 61),
        reference: path.map(|p| rollo_scene::Polyline {
            id: "reference-path",
            points: rollo_scene::on_terrain(&terrain, &p, 0.01),
            color: rollo_scene::Rgba([0.1, 0.2, 0.9, 1.0]),
            width: 0.02,
        }),
        bounds,
    })
}

/// The moving parts from the latest true state (the estimate without a
/// plant) and rotor command.
pub fn moving_scene(
    run: &RunConfig,
    terrain: &dyn Terrain,
    truth: Option<&TrueState>,
    estimate: Option<&StateEstimate>,
    rotors: Option<&RotorCommand>,
    trail: &mut Trail,
) -> Result<Scene> {
    let scenario = run.scenario()?;
    let (centre, q, contact, normal_force) = match (truth, estimate) {
        (Some(t), _) => (t.centre, t.orientation, t.contact, t.normal_force),
        (None, Some(e)) => (e.centre, e.orientation, e.contact, f64::NAN),
        (None, None) => return Ok(Scene::default()),
    };
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    let c = Vector3::from(contact);
    let normal = terrain.jet(c.x, c.y).map_or(Vector3::z(), |j| {
        Vector3::new(-j.hx, -j.hy, 1.0).normalize()
    });
    trail.push([c.x, c.y, c.z + 0.01]);
    let state = RobotState {
        centre: Vector3::from(centre),
        orientation: q,
        contact: c,
        normal,
        normal_force,
        thrust: rotors.map_or([f64::NAN; 6], |r| r.thrust),
    };
    let (balls, arrows) = rollo_scene::robot(
        &state,
        scenario.body.radius,
        &scenario.rotors,
        ArrowScale {
            metres_per_newton: 0.05,
            axis_length: scenario.body.radius * 1.4,
        },
    );
    Ok(Scene {
        terrain: None,
        lines: vec![rollo_scene::Polyline {
            id: "actual-path",
            points: trail.points(),
            color: rollo_scene::Rgba([0.9, 0.15, 0.1, 1.0]),
            width: 0.02,
        }],
        balls,
        arrows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_becomes_one_entity_per_part_in_the_world_frame() {
        let s = Scene {
            terrain: Some(rollo_scene::Mesh {
                vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.5]],
                triangles: vec![[0, 1, 2]],
                colors: vec![rollo_scene::Rgba([1.0, 0.0, 0.0, 1.0]); 3],
                grid: None,
            }),
            lines: vec![],
            balls: vec![],
            arrows: vec![rollo_scene::Arrow {
                id: "a".into(),
                from: [1.0, 2.0, 3.0],
                to: [1.0, 2.0, 5.0],
                color: rollo_scene::Rgba([0.0, 0.0, 1.0, 1.0]),
            }],
        };
        let u = scene_update(&s);
        assert_eq!(u.entities.len(), 2);
        assert!(u.entities.iter().all(|e| e.frame_id == "world"));
        let t = &u.entities[0].triangles[0];
        assert_eq!(t.indices, vec![0, 1, 2]);
        assert_eq!(t.points[2].z, 0.5);
        // An arrow along +z: its pose turns +x onto +z, shaft and head add up.
        let a = &u.entities[1].arrows[0];
        let q = a.pose.unwrap().orientation.unwrap();
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
        assert!((q * Vector3::x() - Vector3::z()).norm() < 1e-12);
        assert!((a.shaft_length + a.head_length - 2.0).abs() < 1e-12);
    }
}
