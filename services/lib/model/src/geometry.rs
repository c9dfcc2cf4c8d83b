//! Rolling without slip: the contact geometry of MODEL.md ("Rolling without
//! slip", "Angular-velocity coordinates", "Contact-point coordinates").
//!
//! [`ContactGeometry`] is built from the terrain jet at the contact point and
//! the sphere's radius; every matrix of the model (n, N, S₂, S₃, B, Ḃ, B_t in
//! both forms, Ḃ_t, D) is a method on it. Building it runs the concavity
//! check, so a geometry that exists is one where the sphere touches at a
//! single point.
//!
//! ```
//! use rollo_model::geometry::ContactGeometry;
//! use rollo_model::terrain::{AnalyticTerrain, Terrain};
//! let jet = AnalyticTerrain::paper_bowl().jet(3.0, 6.0).unwrap();
//! let g = ContactGeometry::new(3.0, 6.0, &jet, 0.25, 0.05).unwrap();
//! assert!((g.d() * g.b()).norm() < 1e-14);
//! ```

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Matrix3x6, Matrix6x3, Vector2, Vector3};

use crate::terrain::Jet;

/// skew(a) b = a × b.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Why the sphere cannot roll at a point.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// The terrain is concave with a radius of curvature at or below R (plus
    /// a margin): the sphere would touch at more than one point, and S₃ loses
    /// rank.
    #[error(
        "terrain too concave at ({x:.4}, {y:.4}) m: principal curvature {curvature:.4} 1/m \
         (radius {radius_of_curvature:.4} m) against a sphere of radius {sphere_radius} m; \
         1 − Rκ = {one_minus_r_kappa:.4} ≤ margin {margin}: the sphere cannot touch at one point \
         and the contact velocity is undefined"
    )]
    TooConcave {
        /// Contact x (m).
        x: f64,
        /// Contact y (m).
        y: f64,
        /// The largest (most concave) principal curvature κ (1/m, positive = concave up).
        curvature: f64,
        /// 1/κ (m).
        radius_of_curvature: f64,
        /// The sphere's radius R (m).
        sphere_radius: f64,
        /// 1 − Rκ (dimensionless).
        one_minus_r_kappa: f64,
        /// The margin the check used (dimensionless).
        margin: f64,
    },
    /// The jet held a NaN or infinity.
    #[error("terrain jet at ({x:.4}, {y:.4}) m is not finite")]
    NonFiniteJet {
        /// Contact x (m).
        x: f64,
        /// Contact y (m).
        y: f64,
    },
}

/// The contact geometry at one contact point: everything of MODEL.md that
/// depends on the terrain only through the jet.
#[derive(Debug, Clone, Copy)]
pub struct ContactGeometry {
    /// Contact point r_C = [x_C, y_C, h] (m, inertial).
    pub contact: Vector3<f64>,
    /// Sphere radius R (m).
    pub radius: f64,
    /// The jet at the contact point.
    pub jet: Jet,
    /// Upward unit normal n (inertial).
    pub n: Vector3<f64>,
    /// |γ|, γ = [−h_x, −h_y, 1].
    pub gamma_norm: f64,
    /// N = ∂n/∂(x, y) (1/m), 3×2.
    pub n_jac: Matrix3x2<f64>,
    /// S₂ = ∂r_C/∂(x, y), 3×2.
    pub s2: Matrix3x2<f64>,
    /// S₃ = S₂ + R N = ∂r_P/∂(x, y), 3×2.
    pub s3: Matrix3x2<f64>,
    /// The larger principal curvature κ (1/m, positive = concave up).
    pub max_curvature: f64,
}

impl ContactGeometry {
    /// The geometry at contact point (x, y) with the jet there, for a sphere
    /// of radius `radius` (m). Fails with [`GeometryError::TooConcave`] where
    /// 1 − Rκ ≤ `margin` for the larger principal curvature κ.
    pub fn new(x: f64, y: f64, jet: &Jet, radius: f64, margin: f64) -> Result<Self, GeometryError> {
        if !jet.is_finite() {
            return Err(GeometryError::NonFiniteJet { x, y });
        }
        let gamma = Vector3::new(-jet.hx, -jet.hy, 1.0);
        let gamma_norm = gamma.norm();
        let n = gamma / gamma_norm;
        let p = Matrix3::identity() - n * n.transpose();
        let gx = Vector3::new(-jet.hxx, -jet.hxy, 0.0);
        let gy = Vector3::new(-jet.hxy, -jet.hyy, 0.0);
        let n_jac = Matrix3x2::from_columns(&[p * gx / gamma_norm, p * gy / gamma_norm]);
        let s2 = Matrix3x2::new(1.0, 0.0, 0.0, 1.0, jet.hx, jet.hy);
        let s3 = s2 + radius * n_jac;

        // Principal curvatures: eigenvalues of the Weingarten map W = I⁻¹ II,
        // first form I = S₂ᵀS₂, second form II = Hess(h)/|γ|. S₃ = S₂(I₂ − R W),
        // so S₃ loses rank exactly where R κ = 1.
        let first = s2.transpose() * s2;
        let second = Matrix2::new(jet.hxx, jet.hxy, jet.hxy, jet.hyy) / gamma_norm;
        let det_i = first.determinant();
        let mean = 0.5
            * (first[(0, 0)] * second[(1, 1)] + first[(1, 1)] * second[(0, 0)]
                - 2.0 * first[(0, 1)] * second[(0, 1)])
            / det_i;
        let gauss = second.determinant() / det_i;
        let max_curvature = mean + (mean * mean - gauss).max(0.0).sqrt();
        let one_minus = 1.0 - radius * max_curvature;
        if one_minus <= margin {
            return Err(GeometryError::TooConcave {
                x,
                y,
                curvature: max_curvature,
                radius_of_curvature: 1.0 / max_curvature,
                sphere_radius: radius,
                one_minus_r_kappa: one_minus,
                margin,
            });
        }
        Ok(Self {
            contact: Vector3::new(x, y, jet.h),
            radius,
            jet: *jet,
            n,
            gamma_norm,
            n_jac,
            s2,
            s3,
            max_curvature,
        })
    }

    /// Centre of the sphere r_P = r_C + R n (m, inertial).
    pub fn centre(&self) -> Vector3<f64> {
        self.contact + self.radius * self.n
    }

    /// Contact-point velocity ṙ_m (m/s) from ω (rad/s, inertial): the solution
    /// of S₃ ṙ_m = R ω × n, which is exactly consistent (both sides tangent).
    pub fn contact_velocity(&self, omega: &Vector3<f64>) -> Vector2<f64> {
        let rhs = self.radius * omega.cross(&self.n);
        let normal = self.s3.transpose() * self.s3;
        // S₃ has full column rank by construction (the concavity check).
        let inv = normal.try_inverse().unwrap_or_else(Matrix2::zeros);
        inv * (self.s3.transpose() * rhs)
    }

    /// ṅ = N ṙ_m (1/s).
    pub fn n_dot(&self, contact_velocity: &Vector2<f64>) -> Vector3<f64> {
        self.n_jac * contact_velocity
    }

    /// Constraint Jacobian D = [I₃, R skew(n)] (eq 7), 3×6.
    pub fn d(&self) -> Matrix3x6<f64> {
        let mut d = Matrix3x6::zeros();
        d.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        d.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(self.radius * skew(&self.n)));
        d
    }

    /// B = [−R skew(n); I₃] (eq 11): [ṙ_P; ω] = B ω, 6×3.
    pub fn b(&self) -> Matrix6x3<f64> {
        let mut b = Matrix6x3::zeros();
        b.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(-self.radius * skew(&self.n)));
        b.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&Matrix3::identity());
        b
    }

    /// Ḃ = [−R skew(ṅ); 0] for the contact velocity ṙ_m (m/s), 6×3.
    pub fn b_dot(&self, contact_velocity: &Vector2<f64>) -> Matrix6x3<f64> {
        let mut b = Matrix6x3::zeros();
        b.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(-self.radius * skew(&self.n_dot(contact_velocity))));
        b
    }

    /// T = [(1/R) skew(n) S₃, n], the map θ̇_t = [ẋ_C, ẏ_C, ψ̇] ↦ ω (rad/s).
    /// B_t = B T.
    pub fn omega_from_theta_dot(&self) -> Matrix3<f64> {
        let top = skew(&self.n) * self.s3 / self.radius;
        Matrix3::from_columns(&[top.column(0).into(), top.column(1).into(), self.n])
    }

    /// B_t = [[S₃, 0], [(1/R) skew(n) S₃, n]] (eq 23, closed form), 6×3.
    pub fn b_t(&self) -> Matrix6x3<f64> {
        let mut b = Matrix6x3::zeros();
        b.fixed_view_mut::<3, 2>(0, 0).copy_from(&self.s3);
        b.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&self.omega_from_theta_dot());
        b
    }

    /// B_t in the paper's form: ω = S₄⁻¹ [[−S₃,top, 0], [0, 1]] θ̇_t with
    /// S₄ = [[R·(rows 1–2 of skew(n))], [nᵀ]]. Equal to [`Self::b_t`].
    pub fn b_t_paper(&self) -> Matrix6x3<f64> {
        let sk = skew(&self.n);
        let s4 = Matrix3::new(
            self.radius * sk[(0, 0)],
            self.radius * sk[(0, 1)],
            self.radius * sk[(0, 2)],
            self.radius * sk[(1, 0)],
            self.radius * sk[(1, 1)],
            self.radius * sk[(1, 2)],
            self.n.x,
            self.n.y,
            self.n.z,
        );
        let rhs = Matrix3::new(
            -self.s3[(0, 0)],
            -self.s3[(0, 1)],
            0.0,
            -self.s3[(1, 0)],
            -self.s3[(1, 1)],
            0.0,
            0.0,
            0.0,
            1.0,
        );
        // det S₄ = R² n_z > 0 on a height field.
        let lower = s4.try_inverse().unwrap_or_else(Matrix3::zeros) * rhs;
        let mut b = Matrix6x3::zeros();
        b.fixed_view_mut::<3, 2>(0, 0).copy_from(&self.s3);
        b.fixed_view_mut::<3, 3>(3, 0).copy_from(&lower);
        b
    }

    /// Ṅ = ∂N/∂x ẋ_C + ∂N/∂y ẏ_C (1/(m·s)), from the third derivatives.
    pub fn n_jac_dot(&self, v: &Vector2<f64>) -> Matrix3x2<f64> {
        let j = &self.jet;
        let (vx, vy) = (v.x, v.y);
        let n = self.n;
        let g = self.gamma_norm;
        let p = Matrix3::identity() - n * n.transpose();
        let n_dot = self.n_dot(v);
        let p_dot = -(n_dot * n.transpose() + n * n_dot.transpose());
        // γ̇ = −[ḣ_x, ḣ_y, 0]; d|γ|/dt = n · γ̇.
        let hx_dot = j.hxx * vx + j.hxy * vy;
        let hy_dot = j.hxy * vx + j.hyy * vy;
        let g_dot = n.dot(&Vector3::new(-hx_dot, -hy_dot, 0.0));
        let gx = Vector3::new(-j.hxx, -j.hxy, 0.0);
        let gy = Vector3::new(-j.hxy, -j.hyy, 0.0);
        let gx_dot = -Vector3::new(j.hxxx * vx + j.hxxy * vy, j.hxxy * vx + j.hxyy * vy, 0.0);
        let gy_dot = -Vector3::new(j.hxxy * vx + j.hxyy * vy, j.hxyy * vx + j.hyyy * vy, 0.0);
        let col = |gc: Vector3<f64>, gc_dot: Vector3<f64>| {
            (p_dot * gc + p * gc_dot) / g - p * gc * (g_dot / (g * g))
        };
        Matrix3x2::from_columns(&[col(gx, gx_dot), col(gy, gy_dot)])
    }

    /// Ṡ₃ = Ṡ₂ + R Ṅ for the contact velocity ṙ_m (m/s).
    pub fn s3_dot(&self, v: &Vector2<f64>) -> Matrix3x2<f64> {
        let j = &self.jet;
        let s2_dot = Matrix3x2::new(
            0.0,
            0.0,
            0.0,
            0.0,
            j.hxx * v.x + j.hxy * v.y,
            j.hxy * v.x + j.hyy * v.y,
        );
        s2_dot + self.radius * self.n_jac_dot(v)
    }

    /// Ḃ_t = [[Ṡ₃, 0], [(1/R)(skew(ṅ) S₃ + skew(n) Ṡ₃), ṅ]] for the contact
    /// velocity ṙ_m (m/s), 6×3.
    pub fn b_t_dot(&self, v: &Vector2<f64>) -> Matrix6x3<f64> {
        let n_dot = self.n_dot(v);
        let s3_dot = self.s3_dot(v);
        let lower2 = (skew(&n_dot) * self.s3 + skew(&self.n) * s3_dot) / self.radius;
        let mut b = Matrix6x3::zeros();
        b.fixed_view_mut::<3, 2>(0, 0).copy_from(&s3_dot);
        b.fixed_view_mut::<3, 2>(3, 0).copy_from(&lower2);
        b.fixed_view_mut::<3, 1>(3, 2).copy_from(&n_dot);
        b
    }
}
