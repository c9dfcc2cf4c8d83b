//! The set's 3D scene as plain geometry, in the inertial frame (`world`:
//! x, y horizontal, z up, metres), built from the scenario and the latest
//! true (or estimated) state:
//!
//! - the terrain as a triangle mesh over the region of the path ([`terrain_mesh`]);
//! - the reference path of the contact point ([`reference_path`]) and the
//!   actual one ([`Trail`]), lifted onto the terrain;
//! - the sphere with its body axes, the contact point, the contact force
//!   (its normal component, along the terrain normal) and the six rotor
//!   thrusts as arrows ([`robot`]).
//!
//! A plain type with no transport: the live view turns a [`Scene`] into
//! Foxglove's `SceneUpdate`, `rollo`'s plots into an SVG picture.

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rollo_model::allocation::RotorGeometry;
use rollo_model::control::{Law, Target};
use rollo_model::terrain::Terrain;

/// A colour, red, green, blue and opacity in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rgba(pub [f64; 4]);

/// A triangle mesh with a colour per vertex.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Vertices (m, world).
    pub vertices: Vec<[f64; 3]>,
    /// Triangles, as indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
    /// One colour per vertex.
    pub colors: Vec<Rgba>,
    /// When every vertex of an `n` × `n` grid is there, `n` (vertex
    /// `j * n + i` is column i of row j): a picture can draw the rows and
    /// columns as lines.
    pub grid: Option<usize>,
}

/// A line through points.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    /// Name of the entity.
    pub id: &'static str,
    /// Points (m, world).
    pub points: Vec<[f64; 3]>,
    /// Colour.
    pub color: Rgba,
    /// Line width (m).
    pub width: f64,
}

/// A sphere.
#[derive(Debug, Clone, PartialEq)]
pub struct Ball {
    /// Name of the entity.
    pub id: &'static str,
    /// Centre (m, world).
    pub centre: [f64; 3],
    /// Radius (m).
    pub radius: f64,
    /// Orientation, body to world, as [w, x, y, z].
    pub orientation: [f64; 4],
    /// Colour.
    pub color: Rgba,
}

/// An arrow from a point to a point.
#[derive(Debug, Clone, PartialEq)]
pub struct Arrow {
    /// Name of the entity.
    pub id: String,
    /// Tail (m, world).
    pub from: [f64; 3],
    /// Tip (m, world).
    pub to: [f64; 3],
    /// Colour.
    pub color: Rgba,
}

impl Arrow {
    /// Length (m).
    pub fn length(&self) -> f64 {
        (Vector3::from(self.to) - Vector3::from(self.from)).norm()
    }
}

/// The region a mesh covers: x and y ranges (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// x range (m).
    pub x: [f64; 2],
    /// y range (m).
    pub y: [f64; 2],
}

impl Bounds {
    /// The box around `points` grown by `margin` (m) on every side;
    /// `None` without points.
    pub fn around(points: &[Vector2<f64>], margin: f64) -> Option<Self> {
        let first = points.first()?;
        let mut b = Self {
            x: [first.x, first.x],
            y: [first.y, first.y],
        };
        for p in points {
            b.x = [b.x[0].min(p.x), b.x[1].max(p.x)];
            b.y = [b.y[0].min(p.y), b.y[1].max(p.y)];
        }
        b.x = [b.x[0] - margin, b.x[1] + margin];
        b.y = [b.y[0] - margin, b.y[1] + margin];
        Some(b)
    }
}

/// Everything drawn at one instant.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scene {
    /// The terrain, when sent with this scene.
    pub terrain: Option<Mesh>,
    /// Paths.
    pub lines: Vec<Polyline>,
    /// The sphere and the contact point.
    pub balls: Vec<Ball>,
    /// Body axes, contact force, rotor thrusts.
    pub arrows: Vec<Arrow>,
}

/// A height colour map: low blue-green to high sand.
fn height_colour(f: f64) -> Rgba {
    let f = f.clamp(0.0, 1.0);
    Rgba([0.25 + 0.6 * f, 0.45 + 0.35 * f, 0.35 + 0.1 * (1.0 - f), 1.0])
}

/// The terrain over `bounds` as an `n` × `n` grid of vertices on the surface
/// (two triangles per cell), coloured by height. Cells where the terrain
/// has no height are left out.
pub fn terrain_mesh(terrain: &dyn Terrain, bounds: Bounds, n: usize) -> Mesh {
    let n = n.max(2);
    let mut heights = vec![None; n * n];
    for (k, h) in heights.iter_mut().enumerate() {
        let (i, j) = (k % n, k / n);
        let x = bounds.x[0] + (bounds.x[1] - bounds.x[0]) * i as f64 / (n - 1) as f64;
        let y = bounds.y[0] + (bounds.y[1] - bounds.y[0]) * j as f64 / (n - 1) as f64;
        *h = terrain.jet(x, y).ok().map(|jet| [x, y, jet.h]);
    }
    let (lo, hi) = heights
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[2]), hi.max(p[2]))
        });
    let span = (hi - lo).max(1e-9);
    let mut mesh = Mesh::default();
    let mut index = vec![u32::MAX; n * n];
    for (k, p) in heights.iter().enumerate() {
        if let Some(p) = p {
            index[k] = mesh.vertices.len() as u32;
            mesh.vertices.push(*p);
            mesh.colors.push(height_colour((p[2] - lo) / span));
        }
    }
    if mesh.vertices.len() == n * n {
        mesh.grid = Some(n);
    }
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let [a, b, c, d] = [
                j * n + i,
                j * n + i + 1,
                (j + 1) * n + i,
                (j + 1) * n + i + 1,
            ]
            .map(|k| index[k]);
            if [a, b, c, d].contains(&u32::MAX) {
                continue;
            }
            mesh.triangles.push([a, b, d]);
            mesh.triangles.push([a, d, c]);
        }
    }
    mesh
}

/// The contact point's reference path (x, y) every `step` seconds over
/// `duration`, for a trajectory law; `None` for an angular-velocity law
/// (it has no path).
pub fn reference_path(law: &Law, duration: f64, step: f64) -> Option<Vec<Vector2<f64>>> {
    let n = (duration / step).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| match law.target_at((k as f64 * step).min(duration)) {
            Target::Trajectory(t) => Some(t.theta.xy()),
            Target::AngularVelocity(_) => None,
        })
        .collect()
}

/// `points` on the terrain, `lift` (m) above it; points where the terrain
/// has no height are left out.
pub fn on_terrain(terrain: &dyn Terrain, points: &[Vector2<f64>], lift: f64) -> Vec<[f64; 3]> {
    points
        .iter()
        .filter_map(|p| terrain.jet(p.x, p.y).ok().map(|j| [p.x, p.y, j.h + lift]))
        .collect()
}

/// The actual path: recent points, at least `spacing` (m) apart, at most
/// `capacity` of them (the oldest go first).
#[derive(Debug, Clone)]
pub struct Trail {
    points: std::collections::VecDeque<[f64; 3]>,
    capacity: usize,
    spacing: f64,
}

impl Trail {
    /// An empty trail.
    pub fn new(capacity: usize, spacing: f64) -> Self {
        Self {
            points: std::collections::VecDeque::with_capacity(capacity.max(1)),
            capacity: capacity.max(1),
            spacing,
        }
    }

    /// Adds `p` if it is `spacing` or more from the last point.
    pub fn push(&mut self, p: [f64; 3]) {
        if let Some(last) = self.points.back()
            && (Vector3::from(p) - Vector3::from(*last)).norm() < self.spacing
        {
            return;
        }
        if self.points.len() == self.capacity {
            self.points.pop_front();
        }
        self.points.push_back(p);
    }

    /// The points, oldest first.
    pub fn points(&self) -> Vec<[f64; 3]> {
        self.points.iter().copied().collect()
    }
}

/// The robot at one instant, as the live view knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// Sphere centre (m, world).
    pub centre: Vector3<f64>,
    /// Orientation, body to world.
    pub orientation: UnitQuaternion<f64>,
    /// Contact point (m, world).
    pub contact: Vector3<f64>,
    /// Unit terrain normal at the contact point (world).
    pub normal: Vector3<f64>,
    /// Normal contact force λ·n (N); NaN when unknown.
    pub normal_force: f64,
    /// Rotor thrusts (N), in the rotor geometry's order.
    pub thrust: [f64; 6],
}

/// How long the arrows are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArrowScale {
    /// Arrow length per newton (m/N).
    pub metres_per_newton: f64,
    /// Length of the body axes (m).
    pub axis_length: f64,
}

/// The sphere (translucent, oriented), the contact point, the body axes
/// (x red, y green, z blue), the contact force's normal component along the
/// terrain normal (yellow) and each rotor's thrust along its axis from its
/// hub (orange). Arrows shorter than a micrometre are left out.
pub fn robot(
    s: &RobotState,
    radius: f64,
    rotors: &RotorGeometry,
    scale: ArrowScale,
) -> (Vec<Ball>, Vec<Arrow>) {
    let q = s.orientation;
    let c = s.centre;
    let balls = vec![
        Ball {
            id: "sphere",
            centre: c.into(),
            radius,
            orientation: [q.w, q.i, q.j, q.k],
            color: Rgba([0.6, 0.75, 0.95, 0.35]),
        },
        Ball {
            id: "contact",
            centre: s.contact.into(),
            radius: radius * 0.08,
            orientation: [1.0, 0.0, 0.0, 0.0],
            color: Rgba([0.9, 0.1, 0.1, 1.0]),
        },
    ];
    let mut arrows = Vec::with_capacity(10);
    for (k, (name, colour)) in [
        ("axis-x", [0.9, 0.1, 0.1, 1.0]),
        ("axis-y", [0.1, 0.8, 0.1, 1.0]),
        ("axis-z", [0.1, 0.3, 0.95, 1.0]),
    ]
    .into_iter()
    .enumerate()
    {
        let tip = c + q * (Vector3::ith(k, 1.0) * scale.axis_length);
        arrows.push(Arrow {
            id: name.into(),
            from: c.into(),
            to: tip.into(),
            color: Rgba(colour),
        });
    }
    if s.normal_force.is_finite() {
        arrows.push(Arrow {
            id: "contact-force".into(),
            from: s.contact.into(),
            to: (s.contact + s.normal * (s.normal_force * scale.metres_per_newton)).into(),
            color: Rgba([0.95, 0.85, 0.1, 1.0]),
        });
    }
    for (k, (rotor, f)) in rotors.rotors.iter().zip(s.thrust).enumerate() {
        if !f.is_finite() {
            continue;
        }
        let hub = c + q * rotor.position;
        arrows.push(Arrow {
            id: format!("rotor-{}", k + 1),
            from: hub.into(),
            to: (hub + q * rotor.axis * (f * scale.metres_per_newton)).into(),
            color: Rgba([1.0, 0.55, 0.0, 1.0]),
        });
    }
    arrows.retain(|a| a.length() > 1e-6);
    (balls, arrows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_model::simulation::Scenario;
    use rollo_model::terrain::AnalyticTerrain;

    #[test]
    fn the_mesh_lies_on_the_terrain_and_covers_the_grid() {
        let t = AnalyticTerrain::paper_bowl();
        let b = Bounds {
            x: [-1.0, 4.0],
            y: [2.0, 7.0],
        };
        let m = terrain_mesh(&t, b, 21);
        assert_eq!(m.vertices.len(), 21 * 21);
        assert_eq!(m.triangles.len(), 2 * 20 * 20);
        assert_eq!(m.colors.len(), m.vertices.len());
        assert_eq!(m.grid, Some(21));
        for v in &m.vertices {
            assert_eq!(v[2], t.jet(v[0], v[1]).unwrap().h);
            assert!((b.x[0]..=b.x[1]).contains(&v[0]) && (b.y[0]..=b.y[1]).contains(&v[1]));
        }
        for tri in &m.triangles {
            assert!(tri.iter().all(|&i| (i as usize) < m.vertices.len()));
            // Each triangle is a half cell: two of its edges are grid edges.
            let [a, b, c] = tri.map(|i| Vector3::from(m.vertices[i as usize]));
            let area = (b - a).cross(&(c - a)).norm() / 2.0;
            assert!(area > 0.0);
        }
    }

    #[test]
    fn the_reference_path_is_the_laws_contact_path() {
        let s = Scenario::paper_trajectory();
        let p = reference_path(&s.law, s.duration, 0.5).expect("a trajectory law has a path");
        assert_eq!(p.len(), (s.duration / 0.5).ceil() as usize + 1);
        for (k, xy) in p.iter().enumerate() {
            let Target::Trajectory(t) = s.law.target_at(k as f64 * 0.5) else {
                unreachable!()
            };
            assert_eq!(*xy, t.theta.xy());
        }
        assert!(reference_path(&Scenario::paper_angular_velocity().law, 1.0, 0.1).is_none());
        let lifted = on_terrain(&s.terrain, &p, 0.01);
        for (q, xy) in lifted.iter().zip(&p) {
            assert_eq!(q[2], s.terrain.jet(xy.x, xy.y).unwrap().h + 0.01);
        }
    }

    #[test]
    fn the_trail_keeps_its_spacing_and_capacity() {
        let mut t = Trail::new(3, 0.099);
        for k in 0..10 {
            t.push([k as f64 * 0.05, 0.0, 0.0]);
        }
        let p = t.points();
        assert_eq!(p.len(), 3);
        assert_eq!(p.last().unwrap()[0], 0.4);
        for w in p.windows(2) {
            assert!(w[1][0] - w[0][0] >= 0.099);
        }
    }

    #[test]
    fn the_arrows_are_the_forces_where_they_act() {
        let rotors = RotorGeometry::hexacopter_default();
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let s = RobotState {
            centre: Vector3::new(1.0, 2.0, 3.0),
            orientation: q,
            contact: Vector3::new(1.0, 2.0, 2.75),
            normal: Vector3::z(),
            normal_force: 9.81,
            thrust: [0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
        };
        let scale = ArrowScale {
            metres_per_newton: 0.05,
            axis_length: 0.3,
        };
        let (balls, arrows) = robot(&s, 0.25, &rotors, scale);
        assert_eq!(balls[0].centre, [1.0, 2.0, 3.0]);
        assert_eq!(balls[0].orientation, [q.w, q.i, q.j, q.k]);
        let by = |id: &str| arrows.iter().find(|a| a.id == id);
        // Rotor 1 has no thrust: no arrow; the others start at their hubs
        // and point along their axes, as long as their thrust.
        assert!(by("rotor-1").is_none());
        for k in 1..6 {
            let a = by(&format!("rotor-{}", k + 1)).unwrap();
            let hub = s.centre + q * rotors.rotors[k].position;
            assert!((Vector3::from(a.from) - hub).norm() < 1e-12);
            let d = Vector3::from(a.to) - Vector3::from(a.from);
            assert!((d.norm() - 0.05 * k as f64).abs() < 1e-12);
            assert!((d.normalize() - q * rotors.rotors[k].axis).norm() < 1e-9);
        }
        let f = by("contact-force").unwrap();
        assert_eq!(f.from, [1.0, 2.0, 2.75]);
        assert!((f.to[2] - (2.75 + 9.81 * 0.05)).abs() < 1e-12);
        // The body axes are the orientation's columns.
        let z = by("axis-z").unwrap();
        let d = (Vector3::from(z.to) - s.centre) / 0.3;
        assert!((d - q * Vector3::z()).norm() < 1e-12);
        // An unknown force draws no arrow.
        let (_, arrows) = robot(
            &RobotState {
                normal_force: f64::NAN,
                ..s
            },
            0.25,
            &rotors,
            scale,
        );
        assert!(arrows.iter().all(|a| a.id != "contact-force"));
    }
}
