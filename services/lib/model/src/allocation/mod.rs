//! Rotors and allocation (MODEL.md, "Rotors and allocation").
//!
//! [`RotorGeometry`] describes the hexacopter inside the shell; its unit-thrust
//! wrench matrix A_b maps thrusts f (N) to the body-frame wrench about the
//! centre. [`RotorGeometry::allocate_ideal`] finds the minimum-norm thrusts with
//! Gᵀ A f = τ for ideal (unbounded) actuators.
//!
//! ```
//! use nalgebra::{UnitQuaternion, Vector3};
//! use rollo_model::allocation::RotorGeometry;
//! use rollo_model::geometry::ContactGeometry;
//! use rollo_model::terrain::{AnalyticTerrain, Terrain};
//! let rotors = RotorGeometry::hexacopter_default();
//! assert_eq!(rotors.check().unwrap(), 6);
//! let jet = AnalyticTerrain::Plane { height: 0.0 }.jet(0.0, 0.0).unwrap();
//! let g = ContactGeometry::new(0.0, 0.0, &jet, 0.25, 0.05).unwrap().b();
//! let q = UnitQuaternion::identity();
//! let tau = Vector3::new(0.3, -0.2, 0.1);
//! let f = rotors.allocate_ideal(&g, &q, &tau).unwrap();
//! assert!((g.transpose() * rotors.wrench(&q, &f) - tau).norm() < 1e-12);
//! ```

pub mod bounded;
pub mod response;

use nalgebra::{Matrix3, Matrix3x6, Matrix6, Matrix6x3, UnitQuaternion, Vector3, Vector6};

/// One rotor, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotor {
    /// Rotor hub position relative to the centre (m, body frame).
    pub position: Vector3<f64>,
    /// Unit thrust axis (body frame).
    pub axis: Vector3<f64>,
    /// Spin direction s_i = ±1 (reaction torque −s_i k u_i).
    pub spin: f64,
}

/// Why a rotor geometry is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryCheckError {
    /// A_b has rank below 6: some wrench direction cannot be produced.
    #[error(
        "rotor geometry has rank {rank} < 6 (smallest singular value {smallest_singular_value:.3e}): it cannot produce every force and moment direction"
    )]
    RankDeficient {
        /// The numerical rank of A_b.
        rank: usize,
        /// Its smallest singular value.
        smallest_singular_value: f64,
    },
    /// A rotor axis is not unit length or a value is not finite.
    #[error("rotor {index}: {reason}")]
    BadRotor {
        /// Index of the rotor (0-based).
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// Thrust bounds are not ordered or not finite.
    #[error("thrust bounds [{min}, {max}] N are not an ordered finite interval")]
    BadBounds {
        /// Lower bound (N).
        min: f64,
        /// Upper bound (N).
        max: f64,
    },
}

/// The hexacopter's six rotors, reaction-torque coefficient and thrust bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorGeometry {
    /// The rotors.
    pub rotors: [Rotor; 6],
    /// Reaction-torque coefficient k (m): torque per unit thrust.
    pub torque_coefficient: f64,
    /// Lower thrust bound f_min (N).
    pub thrust_min: f64,
    /// Upper thrust bound f_max (N).
    pub thrust_max: f64,
}

impl RotorGeometry {
    /// MODEL.md's default: arms of 0.15 m at 0°, 60°, …, 300° in the body
    /// xy-plane, thrust axes tilted ±30° (alternating) about their arms,
    /// alternating spin, k = 0.016 m, f ∈ [0, 6] N.
    pub fn hexacopter_default() -> Self {
        Self::tilted_hexacopter(0.15, 30f64.to_radians(), 0.016, 0.0, 6.0)
    }

    /// A hexacopter with arm length `arm` (m) and alternating tilt `tilt` (rad).
    pub fn tilted_hexacopter(arm: f64, tilt: f64, k: f64, f_min: f64, f_max: f64) -> Self {
        let rotors = std::array::from_fn(|i| {
            let phi = (i as f64) * std::f64::consts::FRAC_PI_3;
            let sign = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
            let arm_dir = Vector3::new(phi.cos(), phi.sin(), 0.0);
            let alpha = sign * tilt;
            // z rotated by alpha about the arm: cos α z + sin α (arm × z).
            let axis = alpha.cos() * Vector3::z() + alpha.sin() * arm_dir.cross(&Vector3::z());
            Rotor {
                position: arm * arm_dir,
                axis,
                spin: sign,
            }
        });
        Self {
            rotors,
            torque_coefficient: k,
            thrust_min: f_min,
            thrust_max: f_max,
        }
    }

    /// The unit-thrust wrench matrix A_b = [a_1 … a_6], a_i = [u_i; r_i × u_i − s_i k u_i] (body frame).
    pub fn unit_wrenches(&self) -> Matrix6<f64> {
        let mut a = Matrix6::zeros();
        for (i, r) in self.rotors.iter().enumerate() {
            let u = r.axis;
            let m = r.position.cross(&u) - r.spin * self.torque_coefficient * u;
            a.fixed_view_mut::<3, 1>(0, i).copy_from(&u);
            a.fixed_view_mut::<3, 1>(3, i).copy_from(&m);
        }
        a
    }

    /// Checks the geometry: finite unit axes, ordered bounds, rank 6. Returns the rank.
    pub fn check(&self) -> Result<usize, GeometryCheckError> {
        for (index, r) in self.rotors.iter().enumerate() {
            if !(r.position.iter().all(|v| v.is_finite()) && r.axis.iter().all(|v| v.is_finite())) {
                return Err(GeometryCheckError::BadRotor {
                    index,
                    reason: "position or axis is not finite".into(),
                });
            }
            if (r.axis.norm() - 1.0).abs() > 1e-9 {
                return Err(GeometryCheckError::BadRotor {
                    index,
                    reason: format!("thrust axis has norm {} (must be 1)", r.axis.norm()),
                });
            }
        }
        if !(self.thrust_min.is_finite() && self.thrust_max.is_finite())
            || self.thrust_min >= self.thrust_max
        {
            return Err(GeometryCheckError::BadBounds {
                min: self.thrust_min,
                max: self.thrust_max,
            });
        }
        let sv = self.unit_wrenches().singular_values();
        let smax = sv.max();
        let rank = sv.iter().filter(|&&s| s > 1e-9 * smax.max(1.0)).count();
        if rank < 6 {
            return Err(GeometryCheckError::RankDeficient {
                rank,
                smallest_singular_value: sv.min(),
            });
        }
        Ok(rank)
    }

    /// A = diag(Rot, Rot) A_b: thrusts to the inertial wrench g_p about the centre.
    pub fn inertial_unit_wrenches(&self, q: &UnitQuaternion<f64>) -> Matrix6<f64> {
        let r = *q.to_rotation_matrix().matrix();
        let ab = self.unit_wrenches();
        let mut a = Matrix6::zeros();
        a.fixed_view_mut::<3, 6>(0, 0)
            .copy_from(&(r * ab.fixed_view::<3, 6>(0, 0)));
        a.fixed_view_mut::<3, 6>(3, 0)
            .copy_from(&(r * ab.fixed_view::<3, 6>(3, 0)));
        a
    }

    /// g_p = A f (N, N·m; inertial) for thrusts `f` (N).
    pub fn wrench(&self, q: &UnitQuaternion<f64>, f: &Vector6<f64>) -> Vector6<f64> {
        self.inertial_unit_wrenches(q) * f
    }

    /// The minimum-norm thrusts f (N) with Gᵀ A f = τ, ideal actuators:
    /// f = Pᵀ (P Pᵀ)⁻¹ τ with P = Gᵀ A (3×6). `None` if P P ᵀ is singular.
    pub fn allocate_ideal(
        &self,
        g: &Matrix6x3<f64>,
        q: &UnitQuaternion<f64>,
        tau: &Vector3<f64>,
    ) -> Option<Vector6<f64>> {
        let p: Matrix3x6<f64> = g.transpose() * self.inertial_unit_wrenches(q);
        let ppt: Matrix3<f64> = p * p.transpose();
        let y = ppt.cholesky()?.solve(tau);
        Some(p.transpose() * y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_hexacopter_has_full_rank_and_a_coplanar_one_does_not() {
        assert_eq!(RotorGeometry::hexacopter_default().check(), Ok(6));
        // Untilted, all axes along z: no lateral force.
        let flat = RotorGeometry::tilted_hexacopter(0.15, 0.0, 0.016, 0.0, 6.0);
        match flat.check() {
            Err(GeometryCheckError::RankDeficient { rank, .. }) => assert!(rank < 6),
            other => panic!("expected rank deficiency, got {other:?}"),
        }
        let mut bad = RotorGeometry::hexacopter_default();
        bad.thrust_max = -1.0;
        assert!(matches!(
            bad.check(),
            Err(GeometryCheckError::BadBounds { .. })
        ));
    }
}
