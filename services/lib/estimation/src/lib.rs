//! State estimation of the rolling sphere, free of IPC: the error-state
//! Kalman filter ([`eskf`], the set's default) and the complementary
//! estimator ([`complementary`]). Both take IMU measurements and the pose
//! fixes of their instants in SI units and nalgebra types, draw terrain jets
//! from any [`JetSource`] (an analytic terrain, a fitted map, the
//! terrain-map server's client) and give an [`Estimate`] per sample. The
//! estimator process only turns messages into these calls and back.
//!
//! ```
//! use nalgebra::{UnitQuaternion, Vector3};
//! use rollo_estimation::{Complementary, ImuMeasurement, PoseFix};
//! use rollo_model::geometry::ContactGeometry;
//! use rollo_model::terrain::{AnalyticTerrain, Terrain};
//!
//! let terrain = AnalyticTerrain::paper_crater();
//! // The centre of a sphere of 0.25 m touching the crater at (-1, -1).
//! let touching = ContactGeometry::new(-1.0, -1.0, &terrain.jet(-1.0, -1.0).unwrap(), 0.25, 0.05).unwrap();
//! let mut f = Complementary::new(terrain, 0.25, 0.05, 1e-4);
//! let imu = ImuMeasurement { t: 0.0, gyro: Vector3::zeros(), specific_force: Vector3::zeros() };
//! let fix = PoseFix {
//!     position: touching.centre(),
//!     orientation: Some(UnitQuaternion::identity()),
//!     position_std: 0.0,
//!     orientation_std: 0.0,
//!     age: 0.0,
//! };
//! assert!(f.update(&imu, None).unwrap().is_none()); // waits for a fix
//! let e = f.update(&imu, Some(&fix)).unwrap().unwrap();
//! assert!((e.centre - fix.position).norm() < 1e-12);
//! assert!((e.contact.xy() - touching.contact.xy()).norm() < 1e-12);
//! ```

pub mod complementary;
pub mod eskf;
pub mod fixes;
pub mod history;

pub use complementary::Complementary;
pub use eskf::{Eskf, EskfCounts, EskfParams};
pub use fixes::{ASYNC_FIX_WINDOW_NS, FixCounts, FixQueue};
pub use history::PoseHistory;

use nalgebra::{Matrix2, Matrix3x2, SMatrix, UnitQuaternion, Vector2, Vector3};
use rollo_model::geometry::{ContactGeometry, GeometryError};
use rollo_model::terrain::{JetSource, JetUnavailable};

/// One IMU measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuMeasurement {
    /// Sample time (s, the run's clock).
    pub t: f64,
    /// Angular rate (rad/s, body frame).
    pub gyro: Vector3<f64>,
    /// Specific force (m/s², body frame).
    pub specific_force: Vector3<f64>,
}

/// A pose fix: of the same instant as the IMU measurement it goes with, or
/// `age` seconds older.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFix {
    /// Centre position (m, inertial).
    pub position: Vector3<f64>,
    /// Orientation, body → inertial, when the fix has one.
    pub orientation: Option<UnitQuaternion<f64>>,
    /// Position noise, one σ per axis (m); 0: exact.
    pub position_std: f64,
    /// Orientation noise, one σ per axis (rad); 0: exact.
    pub orientation_std: f64,
    /// How long before the sample it is fused with the fix was taken (s,
    /// ≥ 0): 0 for a sample's own fix. A late fix is compared with the
    /// filter's estimate of its own instant ([`history`]).
    pub age: f64,
}

/// One estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Contact point (m, inertial).
    pub contact: Vector3<f64>,
    /// Centre (m, inertial).
    pub centre: Vector3<f64>,
    /// Orientation, body → inertial.
    pub q: UnitQuaternion<f64>,
    /// ω (rad/s, inertial), bias corrected.
    pub omega: Vector3<f64>,
    /// Contact velocity (m/s, inertial).
    pub contact_velocity: Vector2<f64>,
    /// ψ (rad).
    pub psi: f64,
    /// Variance of ψ (rad²).
    pub psi_variance: f64,
    /// Covariance of [x_C, y_C, θ_x, θ_y, θ_z] (m², m·rad, rad²), the
    /// orientation error about the inertial axes.
    pub covariance: SMatrix<f64, 5, 5>,
    /// Variance of ω per inertial axis ((rad/s)²).
    pub omega_variance: Vector3<f64>,
    /// Gyro bias (rad/s, body).
    pub gyro_bias: Vector3<f64>,
    /// Variances of the gyro bias ((rad/s)²).
    pub gyro_bias_variance: Vector3<f64>,
    /// Accelerometer bias (m/s², body).
    pub accel_bias: Vector3<f64>,
    /// Variances of the accelerometer bias ((m/s²)²).
    pub accel_bias_variance: Vector3<f64>,
}

/// Why a sample gave no estimate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimationError {
    /// The jet source gave no jet.
    #[error(transparent)]
    Jet(#[from] JetUnavailable),
    /// The contact geometry failed (non-finite jet, too concave).
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// S₃'s top block was singular where the contact had to be found.
    #[error("contact projection {0}: singular S₃")]
    Singular(&'static str),
    /// A sample no later than the previous one.
    #[error("IMU sample time {t} s does not advance past {previous} s")]
    TimeNotAdvancing {
        /// This sample's time (s).
        t: f64,
        /// The previous sample's time (s).
        previous: f64,
    },
    /// Asked for an estimate before the filter had a state.
    #[error("no state yet")]
    NoState,
}

/// The contact geometry at contact point `c` from `source`'s jet there.
pub fn geometry<S: JetSource>(
    source: &mut S,
    c: &Vector2<f64>,
    radius: f64,
    margin: f64,
) -> Result<ContactGeometry, EstimationError> {
    let jet = source.jet_at(c.x, c.y)?;
    Ok(ContactGeometry::new(c.x, c.y, &jet, radius, margin)?)
}

/// The contact point under a sphere's centre at `p` (m) and J, the top 2×2
/// of S₃ there: Newton on c + R n_xy(c) = p_xy from `start` (a point near
/// the answer keeps a served jet's Taylor expansion in range), whose
/// Jacobian is J.
pub fn contact_under<S: JetSource>(
    source: &mut S,
    radius: f64,
    margin: f64,
    p: &Vector3<f64>,
    start: Vector2<f64>,
) -> Result<(Vector2<f64>, Matrix2<f64>), EstimationError> {
    let mut c = start;
    for _ in 0..20 {
        let g = geometry(source, &c, radius, margin)?;
        let f = Vector2::new(c.x + radius * g.n.x - p.x, c.y + radius * g.n.y - p.y);
        let step = top(&g.s3)
            .lu()
            .solve(&f)
            .ok_or(EstimationError::Singular("under a centre"))?;
        c -= step;
        if step.norm() < 1e-14 * (1.0 + c.norm()) {
            break;
        }
    }
    let g = geometry(source, &c, radius, margin)?;
    Ok((c, top(&g.s3)))
}

fn top(s3: &Matrix3x2<f64>) -> Matrix2<f64> {
    Matrix2::new(s3[(0, 0)], s3[(0, 1)], s3[(1, 0)], s3[(1, 1)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_model::terrain::{AnalyticTerrain, Terrain};

    #[test]
    fn contact_under_a_centre_inverts_the_offset_along_the_normal() {
        let mut t = AnalyticTerrain::paper_crater();
        for &(x, y) in &[(-0.5, -0.5), (1.1, 0.3), (-1.4, 0.9)] {
            let jet = t.jet(x, y).unwrap();
            let g = ContactGeometry::new(x, y, &jet, 0.25, 0.05).unwrap();
            let p = g.centre();
            let (c, j) = contact_under(&mut t, 0.25, 0.05, &p, p.xy()).unwrap();
            assert!((c - Vector2::new(x, y)).norm() < 1e-13, "{c} vs ({x}, {y})");
            // J is the map's Jacobian: a small move of the contact moves
            // the centre's (x, y) by J times it.
            let d = Vector2::new(1e-6, -2e-6);
            let g2 = ContactGeometry::new(
                x + d.x,
                y + d.y,
                &t.jet(x + d.x, y + d.y).unwrap(),
                0.25,
                0.05,
            )
            .unwrap();
            let moved = (g2.centre() - p).xy();
            assert!((moved - j * d).norm() < 1e-10, "{moved} vs {}", j * d);
        }
    }

    #[test]
    fn a_failing_jet_source_is_named() {
        struct Nothing;
        impl JetSource for Nothing {
            fn jet_at(
                &mut self,
                x: f64,
                y: f64,
            ) -> Result<rollo_model::terrain::Jet, JetUnavailable> {
                Err(JetUnavailable::NoAnswer {
                    x,
                    y,
                    deadline_us: 300,
                })
            }
        }
        let e = contact_under(
            &mut Nothing,
            0.25,
            0.05,
            &Vector3::new(1.0, 2.0, 0.25),
            Vector2::new(1.0, 2.0),
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "terrain-map server: no answer for (1, 2) within 300 µs"
        );
    }
}
