//! The complementary estimator, per IMU sample k (the scalar-gain filter
//! the set ran before the Kalman filter; the system tests use it with ideal
//! sensors to compare the set with `rollo sim` to 1e-9 m):
//! - orientation: q̂ ← q̂ ⊗ Exp(½(g_{k−1} + g_k) Δt) from the gyro (body frame);
//! - contact point: Heun's method on the rolling constraint ṙ_m = S₃⁺ R ω × n
//!   with ω = R(q̂) g at both ends, on the terrain's jets;
//! - ψ: trapezoidal ∫ n·ω;
//! - at a pose fix of the same sample: the contact point that puts the
//!   centre at the fixed position (Newton on r_C + R n(r_C) = r_P) and the
//!   fixed orientation are blended in with gain K = Q/(Q + σ²), Q the
//!   propagation variance since the last fix; a noiseless fix (σ = 0) is
//!   taken as it is, so with noiseless sensors the estimate is the true state
//!   at every fix, to rounding. A fix taken `age` seconds before its sample
//!   is moved forward by the estimated motion since its instant
//!   ([`PoseHistory`]), and the estimates since are corrected with the
//!   present.

use nalgebra::{SMatrix, UnitQuaternion, Vector2, Vector3};
use rollo_model::geometry::ContactGeometry;
use rollo_model::terrain::JetSource;

use crate::{Estimate, EstimationError as Error, ImuMeasurement, PoseFix, PoseHistory, geometry};

/// The state kept between samples.
#[derive(Debug, Clone, Copy)]
struct Between {
    t: f64,
    contact: Vector2<f64>,
    q: UnitQuaternion<f64>,
    gyro: Vector3<f64>,
    psi: f64,
    /// Propagation variance since the last fix (position m², orientation rad²).
    var_pos: f64,
    var_rot: f64,
}

/// The complementary estimator, free of IPC, on the jets of `S`.
#[derive(Debug, Clone)]
pub struct Complementary<S> {
    terrain: S,
    radius: f64,
    margin: f64,
    gyro_noise: f64,
    state: Option<Between>,
    /// The recent estimates, for late fixes.
    history: PoseHistory,
}

impl<S: JetSource> Complementary<S> {
    /// An estimator on the jets of `terrain` for a sphere of `radius` (m).
    pub fn new(terrain: S, radius: f64, margin: f64, gyro_noise: f64) -> Self {
        Self {
            terrain,
            radius,
            margin,
            gyro_noise,
            state: None,
            history: PoseHistory::new(),
        }
    }

    fn geometry(&mut self, c: &Vector2<f64>) -> Result<ContactGeometry, Error> {
        geometry(&mut self.terrain, c, self.radius, self.margin)
    }

    /// The contact point under a centre at `p` (m), Newton from p's (x, y).
    pub fn contact_under(&mut self, p: &Vector3<f64>) -> Result<Vector2<f64>, Error> {
        Ok(crate::contact_under(&mut self.terrain, self.radius, self.margin, p, p.xy())?.0)
    }

    /// The jet source (to prefetch from it).
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.terrain
    }

    fn contact_rate(
        &mut self,
        c: &Vector2<f64>,
        omega: &Vector3<f64>,
    ) -> Result<Vector2<f64>, Error> {
        Ok(self.geometry(c)?.contact_velocity(omega))
    }

    /// Processes one IMU sample with the fix of the same instant, if any.
    /// `None` until the first fix arrives.
    /// The estimate is given in the filter's terms: the scalar variances on
    /// the covariance's diagonal, no biases.
    pub fn update(
        &mut self,
        imu: &ImuMeasurement,
        fix: Option<&PoseFix>,
    ) -> Result<Option<Estimate>, Error> {
        let gyro = imu.gyro;
        let t = imu.t;
        let mut est = match self.state {
            None => {
                let Some(fix) = fix else { return Ok(None) };
                // The first estimate needs an orientation: a position-only
                // fix waits for the next.
                let Some(q) = fix.orientation else {
                    return Ok(None);
                };
                let contact = self.contact_under(&fix.position)?;
                Between {
                    t,
                    contact,
                    q,
                    gyro,
                    psi: 0.0,
                    var_pos: 0.0,
                    var_rot: 0.0,
                }
            }
            Some(prev) => {
                let dt = t - prev.t;
                let w_prev = prev.q * prev.gyro;
                let q = prev.q * UnitQuaternion::from_scaled_axis(0.5 * (prev.gyro + gyro) * dt);
                let w_now = q * gyro;
                let v0 = self.contact_rate(&prev.contact, &w_prev)?;
                let pred = prev.contact + v0 * dt;
                let v1 = self.contact_rate(&pred, &w_now)?;
                let contact = prev.contact + 0.5 * (v0 + v1) * dt;
                let n0 = self.geometry(&prev.contact)?.n;
                let n1 = self.geometry(&contact)?.n;
                let psi = prev.psi + 0.5 * (n0.dot(&w_prev) + n1.dot(&w_now)) * dt;
                let q_var = (self.gyro_noise * dt).powi(2);
                Between {
                    t,
                    contact,
                    q,
                    gyro,
                    psi,
                    var_pos: prev.var_pos + q_var * self.radius * self.radius,
                    var_rot: prev.var_rot + q_var,
                }
            }
        };
        if self.state.is_none() {
            self.history.clear();
        }
        self.history.push(t, est.contact, est.q);
        if let Some(fix) = fix
            && self.state.is_some()
        {
            // A late fix is compared with the estimate of its own instant;
            // the correction moves the present and the estimates since.
            let t_fix = t - fix.age.max(0.0);
            let prior = est;
            // The motion since the fix's instant, added to the fixed pose.
            let (since_c, since_q) = match self.history.at(t_fix) {
                Some((c, q)) if fix.age > 0.0 => (prior.contact - c, q.inverse() * prior.q),
                _ => (Vector2::zeros(), UnitQuaternion::identity()),
            };
            let fixed = self.contact_under(&fix.position)? + since_c;
            let rp = fix.position_std.powi(2);
            let k = gain(est.var_pos, rp);
            est.contact = if k >= 1.0 {
                fixed
            } else {
                est.contact + k * (fixed - est.contact)
            };
            est.var_pos *= 1.0 - k;
            if let Some(qf) = fix.orientation {
                let k = gain(est.var_rot, fix.orientation_std.powi(2));
                est.q = blend(&est.q, &(qf * since_q), k);
                est.var_rot *= 1.0 - k;
            }
            self.history.correct_since(
                t_fix,
                est.contact - prior.contact,
                (prior.q.inverse() * est.q).scaled_axis(),
            );
        }
        self.state = Some(est);
        let g = self.geometry(&est.contact)?;
        let omega = est.q * gyro;
        let mut covariance = SMatrix::<f64, 5, 5>::zeros();
        for i in 0..5 {
            covariance[(i, i)] = if i < 2 { est.var_pos } else { est.var_rot };
        }
        Ok(Some(Estimate {
            contact: g.contact,
            centre: g.centre(),
            q: est.q,
            omega,
            contact_velocity: g.contact_velocity(&omega),
            psi: est.psi,
            psi_variance: est.var_rot,
            covariance,
            omega_variance: Vector3::repeat(self.gyro_noise * self.gyro_noise),
            gyro_bias: Vector3::zeros(),
            gyro_bias_variance: Vector3::zeros(),
            accel_bias: Vector3::zeros(),
            accel_bias_variance: Vector3::zeros(),
        }))
    }
}

/// The blend gain Q/(Q + R); a noiseless measurement (R = 0) gets gain 1.
fn gain(q: f64, r: f64) -> f64 {
    if r <= 0.0 { 1.0 } else { q / (q + r) }
}

/// q ⊗ Exp(k · Log(q⁻¹ ⊗ target)): the fraction k of the rotation from q to
/// target (k = 1 gives target exactly). Not nalgebra's slerp, which returns
/// q unchanged for nearby quaternions and panics when they are nearly equal.
fn blend(q: &UnitQuaternion<f64>, target: &UnitQuaternion<f64>, k: f64) -> UnitQuaternion<f64> {
    if k >= 1.0 {
        return *target;
    }
    let delta = (q.inverse() * target).scaled_axis();
    q * UnitQuaternion::from_scaled_axis(k * delta)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_model::geometry::ContactGeometry;
    use rollo_model::plant::{Plant, PlantState};
    use rollo_model::terrain::{AnalyticTerrain, Terrain};

    #[test]
    fn contact_under_a_centre_inverts_the_offset_along_the_normal() {
        let mut f = Complementary::new(AnalyticTerrain::paper_crater(), 0.25, 0.05, 1e-4);
        for &(x, y) in &[(-0.5, -0.5), (1.1, 0.3), (-1.4, 0.9)] {
            let jet = f.terrain.jet(x, y).unwrap();
            let g = ContactGeometry::new(x, y, &jet, 0.25, 0.05).unwrap();
            let c = f.contact_under(&g.centre()).unwrap();
            assert!((c - Vector2::new(x, y)).norm() < 1e-13, "{c} vs ({x}, {y})");
        }
    }

    /// With noiseless sensors and a fix every sample the estimate is the
    /// plant's state to rounding; between sparse fixes it dead-reckons closely.
    #[test]
    fn noiseless_sensors_reproduce_the_true_state() {
        let scn = rollo_model::simulation::Scenario::paper_angular_velocity();
        let s0 = scn.initial_state().unwrap();
        let mut body = scn.body;
        body.drag = None;
        let mut plant = Plant::new(body, scn.terrain.clone(), s0, 1e-4);
        let mut every = Complementary::new(scn.terrain.clone(), 0.25, 0.05, 1e-4);
        let mut sparse = Complementary::new(scn.terrain.clone(), 0.25, 0.05, 1e-4);
        let (mut worst_every, mut worst_sparse): (f64, f64) = (0.0, 0.0);
        for k in 0..400u64 {
            let s: PlantState = plant.state;
            let (geom, _) = plant.evaluate(&s).unwrap();
            let imu = ImuMeasurement {
                t: plant.t,
                gyro: s.q.inverse() * s.omega,
                specific_force: Vector3::zeros(),
            };
            let fix = PoseFix {
                position: geom.centre(),
                orientation: Some(s.q),
                position_std: 0.0,
                orientation_std: 0.0,
                age: 0.0,
            };
            let o = every.update(&imu, Some(&fix)).unwrap().unwrap();
            worst_every = worst_every
                .max((o.contact - geom.contact).norm())
                .max((o.omega - s.omega).norm())
                .max(o.q.angle_to(&s.q));
            let f = (k % 20 == 0).then_some(&fix);
            let o = sparse.update(&imu, f).unwrap().unwrap();
            worst_sparse = worst_sparse.max((o.contact - geom.contact).norm());
            plant
                .advance_held(1e-3, &Vector3::new(0.2, -0.1, 0.05))
                .unwrap();
        }
        assert!(worst_every < 1e-12, "fix every sample: {worst_every:e}");
        assert!(
            worst_sparse < 1e-6 && worst_sparse > 0.0,
            "fix every 20: {worst_sparse:e}"
        );
    }

    #[test]
    fn a_partial_gain_moves_part_of_the_way() {
        let a = UnitQuaternion::identity();
        let b = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4);
        assert!((blend(&a, &b, 0.25).angle() - 0.1).abs() < 1e-12);
        assert_eq!(blend(&a, &b, 1.0), b);
        // nearby quaternions do not get stuck (nalgebra's slerp would return `a`)
        let c = UnitQuaternion::from_euler_angles(1e-9, 0.0, 0.0);
        assert!((blend(&a, &c, 0.5).angle() - 5e-10).abs() < 1e-15);
        assert_eq!(gain(0.0, 0.0), 1.0);
        assert!((gain(1.0, 3.0) - 0.25).abs() < 1e-15);
    }
}
