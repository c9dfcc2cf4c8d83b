//! The error-state Kalman filter of the rolling sphere.
//!
//! **Nominal state**: contact point c = (x_C, y_C) on the terrain, orientation
//! q (body → inertial), gyro bias b_g and accelerometer bias b_a (body), and
//! the spin ψ. The centre, ω and the contact velocity follow from these and
//! the bias-corrected gyro through the rolling constraint: there is no free
//! velocity state, because a sphere that rolls has none.
//!
//! **Error state** (11): δc (2, m), δθ (3, rad, body: q = q̂ ⊗ Exp(δθ)),
//! δb_g (3, rad/s), δb_a (3, m/s²).
//!
//! **Propagation**, per IMU sample k, with ω_b = g − b̂_g:
//! - q̂ ← q̂ ⊗ Exp(½(ω_b,k−1 + ω_b,k) Δt);
//! - ĉ by Heun's method on the rolling constraint ċ = G(c) ω, G(c) =
//!   −R S₃⁺ \[n\]×, with the terrain's jets (from the terrain-map server or the
//!   scenario's terrain);
//! - P ← F P Fᵀ + L Σ Lᵀ with F_θθ = Exp(−ω_b Δt), F_θb = −Δt I,
//!   F_cθ = −Δt G R̂ \[ω_b\]×, F_cb = −Δt G R̂, and the gyro noise entering
//!   both δθ and δc (L), the biases as random walks. The dependence of G on c
//!   (a curvature term of order Δt·|ω|·R·κ) is left out of F only.
//!
//! **Accelerometer** (samples without a pose fix): the specific force is
//! f = Rᵀ(a_P − g⃗) + b_a with the centre's acceleration from the rolling
//! constraint, a_P = ω̇ × R n + ω × R ṅ, ṅ = N ċ, and ω̇ = R̂ (ω_b,k − ω_b,k−1)/Δt.
//! H_θ = \[R̂ᵀ(a_P − g⃗)\]×, H_ba = I; the measurement noise adds the gyro noise
//! that the difference carries into ω̇ × R n. As the sphere rolls, b_a turns
//! with the body while gravity stays put, which makes b_a and the tilt
//! separable.
//!
//! **Pose fix**: the centre is mapped to the contact point under it (Newton
//! on c + R n_xy(c) = p_xy), with covariance σ² (J⁻¹J⁻ᵀ), J the top of S₃;
//! the orientation as δθ = Log(q̂⁻¹ ⊗ q_fix), covariance σ² I. A fix with σ = 0
//! is taken as exact. A fix taken `age` seconds before its sample is
//! compared with the filter's own estimate of that instant (ĉ, q̂ from
//! [`PoseHistory`]) and the correction applied to the present and to the
//! estimates since (the delayed-measurement update without state
//! augmentation: P is the present one, larger than the past's, which only
//! makes the gate more lenient).
//!
//! Every update is gated on the normalized innovation squared (χ² at
//! 99.9 %): an outlier is rejected and counted; after
//! [`REINIT_AFTER_REJECTED_FIXES`] fixes rejected in a row the filter
//! restarts from the fix (it was the filter that was wrong). Updates use the
//! Joseph form and the ESKF reset Jacobian.

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, UnitQuaternion, Vector2, Vector3};
use rollo_model::geometry::ContactGeometry;
use rollo_model::terrain::JetSource;

use crate::{Estimate, EstimationError as Error, ImuMeasurement, PoseFix, PoseHistory, geometry};

/// Dimension of the error state.
pub const N: usize = 11;
type Mat = SMatrix<f64, N, N>;
type Vec11 = SVector<f64, N>;

const IC: usize = 0;
const ITH: usize = 2;
const IBG: usize = 5;
const IBA: usize = 8;

/// χ²(3) at 99.9 %.
const GATE_3: f64 = 16.27;
/// χ²(2) at 99.9 %.
const GATE_2: f64 = 13.82;
/// χ²(5) at 99.9 %.
const GATE_5: f64 = 20.52;

/// The smallest fix noise the covariance update assumes (m, rad): an exact
/// fix (σ = 0) is taken as it is, but with R = 0 the innovation covariance
/// would be singular, since the gyro noise drives the contact and the
/// orientation errors through one 3-dimensional input.
const FIX_STD_FLOOR: f64 = 1e-6;

/// Fixes rejected in a row after which the filter restarts from the fix.
pub const REINIT_AFTER_REJECTED_FIXES: u32 = 5;

/// The filter's noise model and body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EskfParams {
    /// Sphere radius (m).
    pub radius: f64,
    /// Concavity margin of the geometry (dimensionless).
    pub margin: f64,
    /// Gravity (m/s², along −z).
    pub gravity: f64,
    /// The IMU's sample period (s): the per-sample noise figures refer to it.
    pub sample_period: f64,
    /// Gyro white noise per sample (rad/s).
    pub gyro_noise_std: f64,
    /// Gyro bias random walk (rad/s/√s).
    pub gyro_bias_walk: f64,
    /// Accelerometer white noise per sample (m/s²).
    pub accel_noise_std: f64,
    /// Accelerometer bias random walk (m/s²/√s).
    pub accel_bias_walk: f64,
    /// Prior std of the gyro bias (rad/s).
    pub initial_gyro_bias_std: f64,
    /// Prior std of the accelerometer bias (m/s²).
    pub initial_accel_bias_std: f64,
    /// Fuse the accelerometer.
    pub use_accelerometer: bool,
}

/// Counters of what the filter did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EskfCounts {
    /// Pose fixes fused.
    pub fixes_fused: u64,
    /// Pose fixes rejected by the gate.
    pub fixes_rejected: u64,
    /// Accelerometer samples fused.
    pub accel_fused: u64,
    /// Accelerometer samples rejected by the gate.
    pub accel_rejected: u64,
    /// Restarts from a fix after repeated rejections.
    pub reinitialisations: u64,
}

#[derive(Debug, Clone, Copy)]
struct Nominal {
    t: f64,
    c: Vector2<f64>,
    q: UnitQuaternion<f64>,
    bg: Vector3<f64>,
    ba: Vector3<f64>,
    psi: f64,
    psi_var: f64,
    /// The raw gyro of the last sample (rad/s, body).
    gyro: Vector3<f64>,
}

/// The filter, free of IPC: feed it IMU samples and the fixes of their instants.
#[derive(Debug, Clone)]
pub struct Eskf<S> {
    source: S,
    params: EskfParams,
    state: Option<Nominal>,
    p: Mat,
    rejected_in_a_row: u32,
    counts: EskfCounts,
    /// The recent estimates, for late fixes.
    history: PoseHistory,
}

impl<S: JetSource> Eskf<S> {
    /// A filter taking its jets from `source`.
    pub fn new(source: S, params: EskfParams) -> Self {
        Self {
            source,
            params,
            state: None,
            p: Mat::zeros(),
            rejected_in_a_row: 0,
            counts: EskfCounts::default(),
            history: PoseHistory::new(),
        }
    }

    /// What the filter did so far.
    pub fn counts(&self) -> EskfCounts {
        self.counts
    }

    /// The jet source (to prefetch from it).
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    fn geometry(&mut self, c: &Vector2<f64>) -> Result<ContactGeometry, Error> {
        geometry(&mut self.source, c, self.params.radius, self.params.margin)
    }

    /// The contact point under a centre at `p` (m) and J, the top 2×2 of S₃
    /// there; Newton from `start` (a point near the answer keeps the served
    /// jets' Taylor expansions in range).
    pub fn contact_under(
        &mut self,
        p: &Vector3<f64>,
        start: Vector2<f64>,
    ) -> Result<(Vector2<f64>, Matrix2<f64>), Error> {
        crate::contact_under(
            &mut self.source,
            self.params.radius,
            self.params.margin,
            p,
            start,
        )
    }

    fn initialise(
        &mut self,
        t: f64,
        gyro: Vector3<f64>,
        fix: &PoseFix,
        q: UnitQuaternion<f64>,
    ) -> Result<(), Error> {
        let p = fix.position;
        let start = self.state.map_or(p.xy(), |s| s.c);
        let (c, j) = self.contact_under(&p, start)?;
        let (bg, ba) = match self.state {
            // A restart keeps the biases: they were not what failed.
            Some(s) => (s.bg, s.ba),
            None => (Vector3::zeros(), Vector3::zeros()),
        };
        self.state = Some(Nominal {
            t,
            c,
            q,
            bg,
            ba,
            psi: self.state.map_or(0.0, |s| s.psi),
            psi_var: self.state.map_or(0.0, |s| s.psi_var),
            gyro,
        });
        self.history.clear();
        self.history.push(t, c, q);
        let mut p = Mat::zeros();
        let jinv = j.try_inverse().ok_or(Error::Singular("at the first fix"))?;
        let pc = fix.position_std.powi(2) * jinv * jinv.transpose();
        p.fixed_view_mut::<2, 2>(IC, IC).copy_from(&pc);
        let th = fix.orientation_std.powi(2);
        let bg_var = self.params.initial_gyro_bias_std.powi(2);
        let ba_var = self.params.initial_accel_bias_std.powi(2);
        for i in 0..3 {
            p[(ITH + i, ITH + i)] = th;
            p[(IBG + i, IBG + i)] = bg_var;
            p[(IBA + i, IBA + i)] = ba_var;
        }
        self.p = p;
        self.rejected_in_a_row = 0;
        Ok(())
    }

    /// Processes one IMU sample with the pose fix of the same instant, if any.
    /// `None` until the first fix with an orientation arrives.
    pub fn update(
        &mut self,
        imu: &ImuMeasurement,
        fix: Option<&PoseFix>,
    ) -> Result<Option<Estimate>, Error> {
        let gyro = imu.gyro;
        let t = imu.t;
        let Some(prev) = self.state else {
            match fix {
                Some(
                    f @ PoseFix {
                        orientation: Some(q),
                        ..
                    },
                ) => self.initialise(t, gyro, f, *q)?,
                _ => return Ok(None),
            }
            return self.output(&gyro).map(Some);
        };
        let dt = t - prev.t;
        if dt.is_nan() || dt <= 0.0 {
            return Err(Error::TimeNotAdvancing {
                t,
                previous: prev.t,
            });
        }
        let geometry0 = self.geometry(&prev.c)?;
        let (mut x, geometry1) = self.propagate(&prev, &geometry0, gyro, dt)?;
        match fix {
            Some(f) => {
                self.state = Some(x);
                self.history.push(t, x.c, x.q);
                self.fuse_fix(f, t, gyro)?;
            }
            None => {
                if self.params.use_accelerometer {
                    self.fuse_accel(&mut x, &prev, &geometry1, imu, dt);
                }
                self.state = Some(x);
                self.history.push(t, x.c, x.q);
            }
        }
        self.output(&gyro).map(Some)
    }

    /// The mean by Heun's method on the rolling constraint, and the covariance.
    fn propagate(
        &mut self,
        prev: &Nominal,
        g0: &ContactGeometry,
        gyro: Vector3<f64>,
        dt: f64,
    ) -> Result<(Nominal, ContactGeometry), Error> {
        let wb0 = prev.gyro - prev.bg;
        let wb1 = gyro - prev.bg;
        let wb_mid = 0.5 * (wb0 + wb1);
        // Trapezoid plus the two-sample coning term (1/12)(ω₀ × ω₁)Δt².
        let coning = wb0.cross(&wb1) * (dt * dt / 12.0);
        let q1 = prev.q * UnitQuaternion::from_scaled_axis(wb_mid * dt + coning);
        let w0 = prev.q * wb0;
        let w1 = q1 * wb1;
        let v0 = g0.contact_velocity(&w0);
        let pred = prev.c + v0 * dt;
        let v1 = self.geometry(&pred)?.contact_velocity(&w1);
        let c1 = prev.c + 0.5 * (v0 + v1) * dt;
        let g1 = self.geometry(&c1)?;
        let psi = prev.psi + 0.5 * (g0.n.dot(&w0) + g1.n.dot(&w1)) * dt;

        let gmap = velocity_map(g0);
        let r0 = prev.q.to_rotation_matrix().into_inner();
        let mut f = Mat::identity();
        f.fixed_view_mut::<3, 3>(ITH, ITH).copy_from(
            &UnitQuaternion::from_scaled_axis(-wb_mid * dt)
                .to_rotation_matrix()
                .into_inner(),
        );
        f.fixed_view_mut::<3, 3>(ITH, IBG)
            .copy_from(&(-dt * Matrix3::identity()));
        f.fixed_view_mut::<2, 3>(IC, ITH)
            .copy_from(&(-dt * gmap * r0 * wb_mid.cross_matrix()));
        f.fixed_view_mut::<2, 3>(IC, IBG)
            .copy_from(&(-dt * gmap * r0));
        // Gyro noise moves both the orientation and, through ω, the contact.
        // Per-sample white noise over dt: angle variance σ² Δt_s dt (σ² dt²
        // for one sample; a gap of missed samples counts as many).
        let sg2 = self.params.gyro_noise_std.powi(2) * self.params.sample_period / dt;
        let mut l = SMatrix::<f64, N, 3>::zeros();
        l.fixed_view_mut::<2, 3>(IC, 0)
            .copy_from(&(-dt * gmap * r0));
        l.fixed_view_mut::<3, 3>(ITH, 0)
            .copy_from(&(-dt * Matrix3::identity()));
        let mut q = sg2 * l * l.transpose();
        let wg = self.params.gyro_bias_walk.powi(2) * dt;
        let wa = self.params.accel_bias_walk.powi(2) * dt;
        for i in 0..3 {
            q[(IBG + i, IBG + i)] += wg;
            q[(IBA + i, IBA + i)] += wa;
        }
        self.p = f * self.p * f.transpose() + q;
        symmetrize(&mut self.p);
        let psi_var = prev.psi_var + sg2 * dt * dt;
        Ok((
            Nominal {
                t: prev.t + dt,
                c: c1,
                q: q1,
                bg: prev.bg,
                ba: prev.ba,
                psi,
                psi_var,
                gyro,
            },
            g1,
        ))
    }

    fn fuse_accel(
        &mut self,
        x: &mut Nominal,
        prev: &Nominal,
        g1: &ContactGeometry,
        imu: &ImuMeasurement,
        dt: f64,
    ) {
        let r = self.params.radius;
        let rot = x.q.to_rotation_matrix().into_inner();
        let wb1 = x.gyro - x.bg;
        let wb0 = prev.gyro - x.bg;
        let w1 = rot * wb1;
        let wdot = rot * (wb1 - wb0) / dt;
        let ndot = g1.n_jac * g1.contact_velocity(&w1);
        let a = wdot.cross(&(r * g1.n)) + w1.cross(&(r * ndot));
        let u = rot.transpose() * (a - Vector3::new(0.0, 0.0, -self.params.gravity));
        let predicted = u + x.ba;
        let innovation = imu.specific_force - predicted;
        let mut h = SMatrix::<f64, 3, N>::zeros();
        h.fixed_view_mut::<3, 3>(0, ITH)
            .copy_from(&u.cross_matrix());
        h.fixed_view_mut::<3, 3>(0, IBA)
            .copy_from(&Matrix3::identity());
        // The gyro noise the difference carries into ω̇ × R n.
        let diff = r * std::f64::consts::SQRT_2 * self.params.gyro_noise_std / dt;
        let var = self.params.accel_noise_std.powi(2) + diff * diff;
        let rm = Matrix3::identity() * var;
        match self.kalman(&h, &innovation, &rm, GATE_3) {
            Some(dx) => {
                inject(x, &dx);
                self.counts.accel_fused += 1;
            }
            None => self.counts.accel_rejected += 1,
        }
    }

    fn fuse_fix(&mut self, fix: &PoseFix, t: f64, gyro: Vector3<f64>) -> Result<(), Error> {
        let Some(mut x) = self.state else {
            return Ok(());
        };
        // A late fix is compared with the estimate of its own instant.
        let t_fix = t - fix.age.max(0.0);
        let (c_then, q_then) = if fix.age > 0.0 {
            self.history.at(t_fix).unwrap_or((x.c, x.q))
        } else {
            (x.c, x.q)
        };
        let (zc, j) = self.contact_under(&fix.position, c_then)?;
        let jinv = j.try_inverse().ok_or(Error::Singular("under the fix"))?;
        let rc = fix.position_std.max(FIX_STD_FLOOR).powi(2) * jinv * jinv.transpose();
        let dc = zc - c_then;
        let accepted = if let Some(qf) = fix.orientation {
            let dth = (q_then.inverse() * qf).scaled_axis();
            let mut h = SMatrix::<f64, 5, N>::zeros();
            h.fixed_view_mut::<2, 2>(0, IC)
                .copy_from(&Matrix2::identity());
            h.fixed_view_mut::<3, 3>(2, ITH)
                .copy_from(&Matrix3::identity());
            let mut rm = SMatrix::<f64, 5, 5>::zeros();
            rm.fixed_view_mut::<2, 2>(0, 0).copy_from(&rc);
            let th = fix.orientation_std.max(FIX_STD_FLOOR).powi(2);
            for i in 2..5 {
                rm[(i, i)] = th;
            }
            let z = SVector::<f64, 5>::new(dc.x, dc.y, dth.x, dth.y, dth.z);
            self.kalman(&h, &z, &rm, GATE_5)
        } else {
            let mut h = SMatrix::<f64, 2, N>::zeros();
            h.fixed_view_mut::<2, 2>(0, IC)
                .copy_from(&Matrix2::identity());
            self.kalman(&h, &dc, &rc, GATE_2)
        };
        match accepted {
            Some(dx) => {
                let prior = x;
                inject(&mut x, &dx);
                // An exact measurement is taken as it is: H x⁺ = z holds in
                // exact arithmetic, and S can be ill-conditioned when the
                // contact and orientation errors are both bias-driven. (A
                // late one, with the motion since its instant.)
                let late = fix.age > 0.0;
                if fix.position_std == 0.0 {
                    x.c = if late { zc + (prior.c - c_then) } else { zc };
                }
                if let Some(qf) = fix.orientation
                    && fix.orientation_std == 0.0
                {
                    x.q = if late {
                        qf * (q_then.inverse() * prior.q)
                    } else {
                        qf
                    };
                }
                self.history.correct_since(
                    t_fix,
                    x.c - prior.c,
                    (prior.q.inverse() * x.q).scaled_axis(),
                );
                self.state = Some(x);
                self.counts.fixes_fused += 1;
                self.rejected_in_a_row = 0;
            }
            None => {
                self.counts.fixes_rejected += 1;
                self.rejected_in_a_row += 1;
                if self.rejected_in_a_row >= REINIT_AFTER_REJECTED_FIXES
                    && let Some(qf) = fix.orientation
                {
                    self.counts.reinitialisations += 1;
                    self.initialise(t, gyro, fix, qf)?;
                }
            }
        }
        Ok(())
    }

    /// The gated Kalman update of P; returns the error-state correction, or
    /// `None` when the innovation fails the gate (P untouched).
    fn kalman<const M: usize>(
        &mut self,
        h: &SMatrix<f64, M, N>,
        z: &SVector<f64, M>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> Option<Vec11> {
        let pht = self.p * h.transpose();
        let s = h * pht + r;
        let s_inv = s.try_inverse()?;
        let nis = (z.transpose() * s_inv * z)[(0, 0)];
        if !nis.is_finite() || nis > gate {
            return None;
        }
        let k = pht * s_inv;
        let dx = k * z;
        let ikh = Mat::identity() - k * h;
        self.p = ikh * self.p * ikh.transpose() + k * r * k.transpose();
        // The reset: δθ⁺ = (I − ½[δθ]×) δθ after injecting δθ.
        let mut g = Mat::identity();
        let th = Vector3::new(dx[ITH], dx[ITH + 1], dx[ITH + 2]);
        g.fixed_view_mut::<3, 3>(ITH, ITH)
            .copy_from(&(Matrix3::identity() - 0.5 * th.cross_matrix()));
        self.p = g * self.p * g.transpose();
        symmetrize(&mut self.p);
        Some(dx)
    }

    fn output(&mut self, gyro: &Vector3<f64>) -> Result<Estimate, Error> {
        let x = self.state.ok_or(Error::NoState)?;
        let g = self.geometry(&x.c)?;
        let rot = x.q.to_rotation_matrix().into_inner();
        let omega = x.q * (gyro - x.bg);
        let mut t = SMatrix::<f64, 5, N>::zeros();
        t.fixed_view_mut::<2, 2>(0, IC)
            .copy_from(&Matrix2::identity());
        t.fixed_view_mut::<3, 3>(2, ITH).copy_from(&rot);
        let covariance = t * self.p * t.transpose();
        let pbb = self.p.fixed_view::<3, 3>(IBG, IBG).into_owned();
        let omega_cov = rot
            * (pbb + Matrix3::identity() * self.params.gyro_noise_std.powi(2))
            * rot.transpose();
        let diag = |i: usize| {
            Vector3::new(
                self.p[(i, i)],
                self.p[(i + 1, i + 1)],
                self.p[(i + 2, i + 2)],
            )
        };
        Ok(Estimate {
            contact: g.contact,
            centre: g.centre(),
            q: x.q,
            omega,
            contact_velocity: g.contact_velocity(&omega),
            psi: x.psi,
            psi_variance: x.psi_var,
            covariance,
            omega_variance: omega_cov.diagonal(),
            gyro_bias: x.bg,
            gyro_bias_variance: diag(IBG),
            accel_bias: x.ba,
            accel_bias_variance: diag(IBA),
        })
    }
}

/// G with ċ = G ω: G = −R S₃⁺ \[n\]× (2×3), from the geometry's own map.
fn velocity_map(g: &ContactGeometry) -> nalgebra::Matrix2x3<f64> {
    let mut m = nalgebra::Matrix2x3::zeros();
    for i in 0..3 {
        m.set_column(i, &g.contact_velocity(&Vector3::ith(i, 1.0)));
    }
    m
}

fn inject(x: &mut Nominal, dx: &Vec11) {
    x.c += Vector2::new(dx[IC], dx[IC + 1]);
    x.q *= UnitQuaternion::from_scaled_axis(Vector3::new(dx[ITH], dx[ITH + 1], dx[ITH + 2]));
    x.bg += Vector3::new(dx[IBG], dx[IBG + 1], dx[IBG + 2]);
    x.ba += Vector3::new(dx[IBA], dx[IBA + 1], dx[IBA + 2]);
}

fn symmetrize(p: &mut Mat) {
    *p = 0.5 * (*p + p.transpose());
}

#[cfg(test)]
#[path = "eskf_tests.rs"]
mod tests;
