//! Newton–Euler dynamics in minimum coordinates (MODEL.md, eqs 4–5, 9, 14, 25).
//!
//! [`Body`] holds mass, radius, body inertia and drag. [`Body::terms`]
//! evaluates M, g_n and g_d at a state; [`Body::reduced`] projects them onto
//! either coordinate set, giving the reduced mass matrix GᵀMG and the bias
//! Gᵀ(g_n − g_d + MĠq̇) that both the forward dynamics and the control laws
//! use (G = B or B_t).
//!
//! ```
//! use nalgebra::{UnitQuaternion, Vector3};
//! use rollo_model::dynamics::{Body, Coordinates};
//! use rollo_model::geometry::ContactGeometry;
//! use rollo_model::terrain::{AnalyticTerrain, Terrain};
//! let body = Body::paper_default();
//! let jet = AnalyticTerrain::Plane { height: 0.0 }.jet(0.0, 0.0).unwrap();
//! let geom = ContactGeometry::new(0.0, 0.0, &jet, body.radius, 0.05).unwrap();
//! let omega = Vector3::zeros();
//! let terms = body.terms(&geom, &UnitQuaternion::identity(), &omega);
//! let red = body.reduced(&geom, &terms, Coordinates::AngularVelocity, &omega);
//! // At rest on a plane, with no generalized force, nothing accelerates.
//! assert!(red.acceleration(&Vector3::zeros()).unwrap().norm() < 1e-12);
//! ```

use nalgebra::{Matrix3, Matrix6, Matrix6x3, UnitQuaternion, Vector2, Vector3, Vector6};

use crate::geometry::ContactGeometry;

/// Standard gravity (m/s²).
pub const STANDARD_GRAVITY: f64 = 9.81;

/// Aerodynamic drag on the sphere (eq 9): f_d = −½ ρ C_d A_d |v_rel| v_rel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drag {
    /// Air density ρ (kg/m³).
    pub air_density: f64,
    /// Drag coefficient C_d (dimensionless).
    pub coefficient: f64,
    /// Cross-sectional area A_d (m²).
    pub area: f64,
    /// Wind velocity (m/s, inertial); v_rel = ṙ_P − wind.
    pub wind: Vector3<f64>,
}

impl Drag {
    /// MODEL.md's defaults for a sphere of radius `radius` (m): ρ = 1.225,
    /// C_d = 0.47, A_d = πR², still air.
    pub fn default_for_radius(radius: f64) -> Self {
        Self {
            air_density: 1.225,
            coefficient: 0.47,
            area: std::f64::consts::PI * radius * radius,
            wind: Vector3::zeros(),
        }
    }

    /// The drag force (N, inertial) on a centre moving at `velocity` (m/s).
    pub fn force(&self, velocity: &Vector3<f64>) -> Vector3<f64> {
        let v_rel = velocity - self.wind;
        -0.5 * self.air_density * self.coefficient * self.area * v_rel.norm() * v_rel
    }
}

/// The rigid sphere: mass, radius, inertia, gravity and drag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Mass m (kg).
    pub mass: f64,
    /// Shell radius R (m).
    pub radius: f64,
    /// Inertia about the centre, body frame, J_b (kg·m²).
    pub inertia_body: Matrix3<f64>,
    /// Gravity g (m/s²), acting along −z.
    pub gravity: f64,
    /// Drag, or `None` for none.
    pub drag: Option<Drag>,
}

impl Body {
    /// The paper's robot: m = 1 kg, R = 0.25 m, thin-shell J_b = (2/3) m R² I₃
    /// (a gap of the paper filled by MODEL.md), drag on with MODEL.md's defaults.
    pub fn paper_default() -> Self {
        let (m, r) = (1.0, 0.25);
        Self {
            mass: m,
            radius: r,
            inertia_body: Matrix3::identity() * (2.0 / 3.0 * m * r * r),
            gravity: STANDARD_GRAVITY,
            drag: Some(Drag::default_for_radius(r)),
        }
    }

    /// Inertia in the inertial frame, J = Rot(q) J_b Rot(q)ᵀ (kg·m²).
    pub fn inertia(&self, q: &UnitQuaternion<f64>) -> Matrix3<f64> {
        let r = q.to_rotation_matrix();
        r.matrix() * self.inertia_body * r.matrix().transpose()
    }

    /// Weight w = [0, 0, −m g] (N).
    pub fn weight(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -self.mass * self.gravity)
    }

    /// Evaluates M, g_n, g_d and the velocities at a state: orientation `q`
    /// and angular velocity `omega` (rad/s, inertial) at contact `geom`.
    pub fn terms(
        &self,
        geom: &ContactGeometry,
        q: &UnitQuaternion<f64>,
        omega: &Vector3<f64>,
    ) -> Terms {
        let j = self.inertia(q);
        let mut mass_matrix = Matrix6::zeros();
        mass_matrix
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * self.mass));
        mass_matrix.fixed_view_mut::<3, 3>(3, 3).copy_from(&j);
        let centre_velocity = self.radius * omega.cross(&geom.n);
        let contact_velocity = geom.contact_velocity(omega);
        let mut g_n = Vector6::zeros();
        g_n.fixed_rows_mut::<3>(0).copy_from(&(-self.weight()));
        g_n.fixed_rows_mut::<3>(3)
            .copy_from(&omega.cross(&(j * omega)));
        let drag_force = self
            .drag
            .map_or_else(Vector3::zeros, |d| d.force(&centre_velocity));
        let mut g_d = Vector6::zeros();
        g_d.fixed_rows_mut::<3>(0).copy_from(&drag_force);
        Terms {
            mass_matrix,
            inertia: j,
            g_n,
            g_d,
            centre_velocity,
            contact_velocity,
            omega: *omega,
        }
    }

    /// Projects the Newton–Euler terms onto a coordinate set: the reduced
    /// mass GᵀMG and bias Gᵀ(g_n − g_d + MĠq̇), with q̇ the generalized
    /// velocity of that set (ω, or θ̇_t = [ẋ_C, ẏ_C, ψ̇]).
    pub fn reduced(
        &self,
        geom: &ContactGeometry,
        terms: &Terms,
        coords: Coordinates,
        generalized_velocity: &Vector3<f64>,
    ) -> Reduced {
        let v = terms.contact_velocity;
        let (g, g_dot) = match coords {
            Coordinates::AngularVelocity => (geom.b(), geom.b_dot(&v)),
            Coordinates::ContactPoint => (geom.b_t(), geom.b_t_dot(&v)),
        };
        let mg = terms.mass_matrix * g;
        let velocity_term = g_dot * generalized_velocity;
        let bias = g.transpose() * (terms.g_n - terms.g_d + terms.mass_matrix * velocity_term);
        Reduced {
            coords,
            g,
            mass: g.transpose() * mg,
            bias,
            velocity_term,
        }
    }

    /// The contact force λ (N, inertial) that the constraint applies, from
    /// the first three rows of eq 4: λ = m r̈_P − w − f_d − f_p.
    pub fn contact_force(
        &self,
        geom: &ContactGeometry,
        terms: &Terms,
        centre_acceleration: &Vector3<f64>,
        propeller_force: &Vector3<f64>,
    ) -> ContactForce {
        let lambda = self.mass * centre_acceleration
            - self.weight()
            - terms.g_d.fixed_rows::<3>(0)
            - propeller_force;
        ContactForce::new(lambda, &geom.n)
    }
}

/// The two sets of minimum coordinates of MODEL.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coordinates {
    /// θ̇ = ω (rad/s, inertial), G = B (§III-A).
    AngularVelocity,
    /// θ̇_t = [ẋ_C, ẏ_C, ψ̇] (m/s, m/s, rad/s), G = B_t (§IV-B).
    ContactPoint,
}

/// Newton–Euler terms at one state.
#[derive(Debug, Clone, Copy)]
pub struct Terms {
    /// M = diag(m I₃, J) (kg, kg·m²).
    pub mass_matrix: Matrix6<f64>,
    /// J in the inertial frame (kg·m²).
    pub inertia: Matrix3<f64>,
    /// g_n = [−w; ω × Jω] (N, N·m).
    pub g_n: Vector6<f64>,
    /// g_d = [f_d; 0] (N, N·m).
    pub g_d: Vector6<f64>,
    /// ṙ_P (m/s, inertial).
    pub centre_velocity: Vector3<f64>,
    /// ṙ_m = [ẋ_C, ẏ_C] (m/s).
    pub contact_velocity: Vector2<f64>,
    /// ω (rad/s, inertial).
    pub omega: Vector3<f64>,
}

/// The dynamics projected onto one coordinate set: GᵀMG q̈ + bias = τ, with τ
/// = Gᵀ g_p the generalized force.
#[derive(Debug, Clone, Copy)]
pub struct Reduced {
    /// Which coordinates.
    pub coords: Coordinates,
    /// G (B or B_t), 6×3: [ṙ_P; ω] = G q̇.
    pub g: Matrix6x3<f64>,
    /// GᵀMG (SI, per coordinate).
    pub mass: Matrix3<f64>,
    /// Gᵀ(g_n − g_d + MĠq̇) (N·m for ω; N, N, N·m for θ_t).
    pub bias: Vector3<f64>,
    /// Ġ q̇ (m/s², rad/s²), the velocity part of v̇.
    pub velocity_term: Vector6<f64>,
}

impl Reduced {
    /// Forward dynamics (eq 14 or eq 25): q̈ = (GᵀMG)⁻¹ (τ − bias), or `None`
    /// if GᵀMG is not positive definite.
    pub fn acceleration(&self, generalized_force: &Vector3<f64>) -> Option<Vector3<f64>> {
        let chol = self.mass.cholesky()?;
        Some(chol.solve(&(generalized_force - self.bias)))
    }

    /// Inverse dynamics: the generalized force τ that gives q̈ =
    /// `acceleration` (the core of eqs 18 and 28).
    pub fn generalized_force(&self, acceleration: &Vector3<f64>) -> Vector3<f64> {
        self.mass * acceleration + self.bias
    }

    /// v̇ = Ġq̇ + G q̈ = [r̈_P; ω̇] for the given q̈.
    pub fn velocity_rate(&self, acceleration: &Vector3<f64>) -> Vector6<f64> {
        self.velocity_term + self.g * acceleration
    }
}

/// The contact force and its parts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactForce {
    /// λ (N, inertial).
    pub lambda: Vector3<f64>,
    /// λ · n (N): ≥ 0 while the sphere stays on the ground.
    pub normal: f64,
    /// |λ − (λ·n) n| (N): ≤ μ λ·n while it does not slip.
    pub tangential: f64,
}

impl ContactForce {
    /// Splits λ along the unit normal `n`.
    pub fn new(lambda: Vector3<f64>, n: &Vector3<f64>) -> Self {
        let normal = lambda.dot(n);
        let tangential = (lambda - normal * n).norm();
        Self {
            lambda,
            normal,
            tangential,
        }
    }

    /// The friction coefficient this contact needs not to slip:
    /// tangential / normal (∞ when the normal force is not positive).
    pub fn required_friction(&self) -> f64 {
        if self.normal > 0.0 {
            self.tangential / self.normal
        } else {
            f64::INFINITY
        }
    }
}
