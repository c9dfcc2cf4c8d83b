//! The estimator process: it runs the error-state Kalman filter of [`eskf`]
//! (the default, `estimator.filter = "eskf"`) or the complementary
//! estimator below (`"complementary"`), on terrain jets from the
//! terrain-map server ([`served`]) or the scenario's own terrain, and
//! publishes one [`StateEstimate`] per IMU sample.
//!
//! The complementary estimator, per IMU sample k (woken by the IMU event, never polling):
//! - orientation: q̂ ← q̂ ⊗ Exp(½(g_{k−1} + g_k) Δt) from the gyro (body frame);
//! - contact point: Heun's method on the rolling constraint ṙ_m = S₃⁺ R ω × n
//!   with ω = R(q̂) g at both ends, on the terrain of the run;
//! - ψ: trapezoidal ∫ n·ω;
//! - at a pose fix of the same sample: the contact point that puts the
//!   centre at the fixed position (Newton on r_C + R n(r_C) = r_P) and the
//!   fixed orientation are blended in with gain K = Q/(Q + σ²), Q the
//!   propagation variance since the last fix; a noiseless fix (σ = 0) is
//!   taken as it is, so with noiseless sensors the estimate is the true state
//!   at every fix, to rounding.

pub mod eskf;
pub mod served;

use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use eskf::{Eskf, EskfOutput, EskfParams};
use nalgebra::{Matrix2, SMatrix, UnitQuaternion, Vector2, Vector3};
use rollo_interfaces::validate::{self as contract, Inbox};
use rollo_interfaces::{
    Header, ImuSample, PositionFix, StateEstimate, TerrainAnswer, TerrainQuery, estimate_flags,
    topics,
};
use rollo_model::geometry::ContactGeometry;
use rollo_model::terrain::{AnalyticTerrain, Terrain};
use rollo_runtime::clock::now_ns;
use rollo_runtime::config::RunConfig;
use rollo_runtime::config::{EstimatorFilter, EstimatorTerrain};
use rollo_runtime::faults::Injector;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::origin;
use rollo_runtime::ipc::{SetNode, wait_event};
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::record::PoseRow;
use rollo_runtime::results::ServiceResult;
use served::{Jets, ServedTerrain};

/// The estimate between samples.
#[derive(Debug, Clone, Copy)]
struct Estimate {
    t: f64,
    contact: Vector2<f64>,
    q: UnitQuaternion<f64>,
    gyro: Vector3<f64>,
    psi: f64,
    /// Propagation variance since the last fix (position m², orientation rad²).
    var_pos: f64,
    var_rot: f64,
}

/// The complementary estimator, free of IPC.
#[derive(Debug, Clone)]
pub struct Complementary {
    terrain: AnalyticTerrain,
    radius: f64,
    margin: f64,
    gyro_noise: f64,
    state: Option<Estimate>,
}

impl EskfOutput {
    /// The contract's message for this estimate of IMU sample `imu`.
    pub fn message(
        &self,
        imu: &ImuSample,
        sequence: u64,
        publish_ns: u64,
        estimator_id: u32,
    ) -> StateEstimate {
        let c = &self.covariance;
        StateEstimate {
            header: Header::new(sequence, publish_ns, imu.header.origin_ns),
            sample_time_s: imu.sample_time_s,
            contact: self.contact.into(),
            centre: self.centre.into(),
            orientation: [self.q.w, self.q.i, self.q.j, self.q.k],
            omega: self.omega.into(),
            contact_velocity: self.contact_velocity.into(),
            psi: self.psi,
            position_variance: [c[(0, 0)], c[(1, 1)], self.psi_variance],
            orientation_variance: [c[(2, 2)], c[(3, 3)], c[(4, 4)]],
            omega_variance: self.omega_variance.into(),
            covariance: std::array::from_fn(|k| c[(k / 5, k % 5)]),
            gyro_bias: self.gyro_bias.into(),
            accel_bias: self.accel_bias.into(),
            flags: estimate_flags::ALL_VALID,
            estimator_id,
        }
    }
}

impl Complementary {
    /// An estimator on `terrain` for a sphere of `radius` (m).
    pub fn new(terrain: AnalyticTerrain, radius: f64, margin: f64, gyro_noise: f64) -> Self {
        Self {
            terrain,
            radius,
            margin,
            gyro_noise,
            state: None,
        }
    }

    fn geometry(&self, c: &Vector2<f64>) -> Result<ContactGeometry> {
        let jet = self.terrain.jet(c.x, c.y)?;
        Ok(ContactGeometry::new(
            c.x,
            c.y,
            &jet,
            self.radius,
            self.margin,
        )?)
    }

    /// The contact point under a centre at `p` (m): Newton on
    /// [x, y] + R n_xy(x, y) = p_xy, whose Jacobian is the top of S₃.
    pub fn contact_under(&self, p: &Vector3<f64>) -> Result<Vector2<f64>> {
        let mut c = Vector2::new(p.x, p.y);
        for _ in 0..20 {
            let g = self.geometry(&c)?;
            let f = Vector2::new(
                c.x + self.radius * g.n.x - p.x,
                c.y + self.radius * g.n.y - p.y,
            );
            let j = Matrix2::new(g.s3[(0, 0)], g.s3[(0, 1)], g.s3[(1, 0)], g.s3[(1, 1)]);
            let step = j
                .lu()
                .solve(&f)
                .context("contact projection: singular S₃")?;
            c -= step;
            if step.norm() < 1e-14 * (1.0 + c.norm()) {
                break;
            }
        }
        Ok(c)
    }

    fn contact_rate(&self, c: &Vector2<f64>, omega: &Vector3<f64>) -> Result<Vector2<f64>> {
        Ok(self.geometry(c)?.contact_velocity(omega))
    }

    /// Processes one IMU sample with the fix of the same instant, if any.
    /// `None` until the first fix arrives.
    /// The estimate is given in the filter's terms: the scalar variances on
    /// the covariance's diagonal, no biases.
    pub fn update(
        &mut self,
        imu: &ImuSample,
        fix: Option<&PositionFix>,
    ) -> Result<Option<EskfOutput>> {
        let gyro = Vector3::from(imu.gyro);
        let t = imu.sample_time_s;
        let mut est = match self.state {
            None => {
                let Some(fix) = fix else { return Ok(None) };
                let q = quaternion(&fix.orientation);
                let contact = self.contact_under(&Vector3::from(fix.position))?;
                Estimate {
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
                Estimate {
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
        if let Some(fix) = fix
            && self.state.is_some()
        {
            let fixed = self.contact_under(&Vector3::from(fix.position))?;
            let rp = fix.position_std_m.powi(2);
            let k = gain(est.var_pos, rp);
            est.contact = if k >= 1.0 {
                fixed
            } else {
                est.contact + k * (fixed - est.contact)
            };
            est.var_pos *= 1.0 - k;
            if fix.has_orientation == 1 {
                let qf = quaternion(&fix.orientation);
                let k = gain(est.var_rot, fix.orientation_std_rad.powi(2));
                est.q = blend(&est.q, &qf, k);
                est.var_rot *= 1.0 - k;
            }
        }
        self.state = Some(est);
        let g = self.geometry(&est.contact)?;
        let omega = est.q * gyro;
        let mut covariance = SMatrix::<f64, 5, 5>::zeros();
        for i in 0..5 {
            covariance[(i, i)] = if i < 2 { est.var_pos } else { est.var_rot };
        }
        Ok(Some(EskfOutput {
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

fn quaternion(q: &[f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
}

/// The filter the process runs.
enum Filter {
    Eskf(Box<Eskf<Jets>>),
    Complementary(Complementary),
}

impl Filter {
    fn update(&mut self, imu: &ImuSample, fix: Option<&PositionFix>) -> Result<Option<EskfOutput>> {
        Ok(match self {
            Filter::Eskf(f) => f.update(imu, fix)?,
            Filter::Complementary(f) => f.update(imu, fix)?,
        })
    }
}

/// The filter's parameters from the deployment and the scenario.
pub fn eskf_params(cfg: &RunConfig, body: &rollo_model::dynamics::Body, margin: f64) -> EskfParams {
    let e = &cfg.deployment.estimator;
    EskfParams {
        radius: body.radius,
        margin,
        sample_period: cfg.period_s(),
        gravity: body.gravity,
        gyro_noise_std: e.assumed_gyro_noise_std,
        gyro_bias_walk: e.assumed_gyro_bias_walk,
        accel_noise_std: e.assumed_accel_noise_std,
        accel_bias_walk: e.assumed_accel_bias_walk,
        initial_gyro_bias_std: e.initial_gyro_bias_std,
        initial_accel_bias_std: e.initial_accel_bias_std,
        use_accelerometer: e.use_accelerometer,
    }
}

/// Runs the estimator process until termination.
pub fn run(cfg: &RunConfig) -> Result<()> {
    let started = now_ns();
    let scenario = cfg.scenario()?;
    let realtime = rollo_runtime::rt::apply(&cfg.deployment.plan("estimator"));
    let node = SetNode::new(&cfg.prefix, "estimator")?;
    let imu_sub = node.subscriber::<ImuSample>(topics::IMU)?;
    let fix_sub = node.subscriber::<PositionFix>(topics::POSITION)?;
    let imu_listener = node.listener(topics::IMU)?;
    let est_pub = node.publisher::<StateEstimate>(topics::ESTIMATE)?;
    let est_notify = node.notifier(topics::ESTIMATE)?;
    let diag_pub = node.publisher::<rollo_interfaces::Diagnostics>(topics::DIAGNOSTICS)?;
    let ec = &cfg.deployment.estimator;
    let mut filter = match ec.filter {
        EstimatorFilter::Complementary => Filter::Complementary(Complementary::new(
            scenario.terrain.clone(),
            scenario.body.radius,
            scenario.concavity_margin,
            ec.assumed_gyro_noise_std,
        )),
        EstimatorFilter::Eskf => {
            let jets = match ec.terrain {
                EstimatorTerrain::Local => Jets::Local(scenario.terrain.clone()),
                EstimatorTerrain::Server => {
                    let service =
                        node.request_response::<TerrainQuery, TerrainAnswer>(topics::TERRAIN_JET)?;
                    let client = service
                        .client_builder()
                        .create()
                        .map_err(|e| anyhow!("creating terrain client: {e:?}"))?;
                    Jets::Served(Box::new(ServedTerrain::new(
                        client,
                        node.notifier(topics::TERRAIN_REQUEST_EVENT)?,
                        node.listener(topics::TERRAIN_ANSWER_EVENT)?,
                        scenario.body.radius,
                        ec.max_taylor_distance_m,
                        ec.terrain_deadline_us,
                        cfg.lockstep,
                    )))
                }
            };
            Filter::Eskf(Box::new(Eskf::new(
                jets,
                eskf_params(cfg, &scenario.body, scenario.concavity_margin),
            )))
        }
    };
    let id = ec.estimator_id;
    let period = cfg.period_s();
    let epoch = ready_and_wait_for_start("estimator")?;
    let mut inject = Injector::new(&cfg.deployment.faults, topics::ESTIMATE, epoch);
    let mut seq = 0u64;
    let mut imu_inbox = Inbox::default();
    let mut fix_inbox = Inbox::default();
    let mut waiting = 0u64;
    let mut failures = 0u64;
    let mut last_failure: Option<String> = None;
    let mut fixes: Vec<PositionFix> = Vec::with_capacity(8);
    let mut compute = Latency::new();
    // The estimates at the plant's record times (every 10 ms), for the report.
    let record_every = (0.01 / period).round().max(1.0);
    let mut rows: Vec<PoseRow> = Vec::with_capacity(cfg.steps() as usize / 10 + 2);
    while !terminating() {
        if !wait_event(&imu_listener, Duration::from_millis(100)) {
            // timeouts and signals: look again (samples may also be there without an event)
        }
        while let Some(s) = imu_sub.receive().context("receiving IMU sample")? {
            let imu = *s;
            // The fix of a sample is published before it: drain the fixes
            // per sample, or a burst would outrun them.
            while let Some(f) = fix_sub.receive().context("receiving position fix")? {
                let fx = *f;
                if !fix_inbox.admit(origin(&f), fx.header.sequence, contract::fix(&fx, now_ns())) {
                    continue;
                }
                if fixes.len() == fixes.capacity() {
                    fixes.remove(0);
                }
                fixes.push(fx);
            }
            let t0 = now_ns();
            if !imu_inbox.admit(origin(&s), imu.header.sequence, contract::imu(&imu, t0)) {
                continue;
            }
            let fix = fixes
                .iter()
                .rev()
                .find(|f| f.header.origin_ns == imu.header.origin_ns)
                .copied();
            let out = match filter.update(&imu, fix.as_ref()) {
                Ok(Some(o)) => o,
                Ok(None) => {
                    waiting += 1;
                    continue;
                }
                Err(e) => {
                    // No estimate for this sample: the controller's staleness
                    // bound decides what happens if this persists.
                    failures += 1;
                    last_failure = Some(format!("t = {} s: {e:#}", imu.sample_time_s));
                    continue;
                }
            };
            seq += 1;
            inject
                .send(&est_pub, out.message(&imu, seq, now_ns(), id))
                .context("publishing estimate")?;
            est_notify.notify().context("notifying estimate")?;
            compute.record_ns(now_ns() - t0);
            if seq.is_multiple_of(100) {
                let s = compute.summary();
                diag_pub
                    .send_copy(rollo_interfaces::Diagnostics {
                        header: Header::new(seq / 100, now_ns(), 0),
                        process: rollo_interfaces::process_name("estimator"),
                        handled: seq,
                        rejected: imu_inbox.rejections.total() + fix_inbox.rejections.total(),
                        stale: imu_inbox.rejections.of(contract::Reject::TooOld)
                            + fix_inbox.rejections.of(contract::Reject::TooOld),
                        deadline_misses: 0,
                        fallbacks: failures,
                        latency_us: [s.p50_us, s.p99_us, s.p999_us, s.p9999_us, s.max_us],
                    })
                    .context("publishing diagnostics")?;
            }
            let k = (imu.sample_time_s / period).round();
            if k % record_every == 0.0 && rows.len() < rows.capacity() {
                rows.push(PoseRow {
                    t: imu.sample_time_s,
                    centre: out.centre.into(),
                    q: [out.q.w, out.q.i, out.q.j, out.q.k],
                    omega: out.omega.into(),
                    contact_velocity: out.contact_velocity.into(),
                });
            }
            if let Filter::Eskf(f) = &mut filter
                && let Jets::Served(s) = f.source_mut()
            {
                let next = out.contact.xy() + out.contact_velocity * period;
                s.prefetch(next)?;
            }
        }
    }
    let mut r = ServiceResult::new("estimator", realtime);
    r.count("estimates", seq);
    r.count(
        "rejected_inputs",
        imu_inbox.rejections.total() + fix_inbox.rejections.total(),
    );
    for (k, v) in imu_inbox
        .counters("imu")
        .chain(fix_inbox.counters("position"))
    {
        r.count(&k, v);
    }
    r.count("faults_injected", inject.injected);
    r.count("samples_before_first_fix", waiting);
    r.count("update_failures", failures);
    r.histogram("update_compute", &compute);
    if let Filter::Eskf(f) = &mut filter {
        let c = f.counts();
        r.count("fixes_fused", c.fixes_fused);
        r.count("fixes_rejected", c.fixes_rejected);
        r.count("accel_fused", c.accel_fused);
        r.count("accel_rejected", c.accel_rejected);
        r.count("reinitialisations", c.reinitialisations);
        if let Jets::Served(s) = f.source_mut() {
            r.count("terrain_taylor_hits", s.taylor_hits);
            r.count("terrain_exact_queries", s.exact_queries);
            r.histogram("terrain_turnaround", &s.turnaround);
        }
    }
    if let Some(f) = &last_failure {
        r.notes.push(format!("last update failure: {f}"));
    }
    rollo_runtime::record::write_poses(&cfg.out_dir.join("estimates.csv"), &rows)?;
    r.write(&cfg.out_dir, started)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_model::plant::{Plant, PlantState};

    #[test]
    fn contact_under_a_centre_inverts_the_offset_along_the_normal() {
        let f = Complementary::new(AnalyticTerrain::paper_crater(), 0.25, 0.05, 1e-4);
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
            let header = Header::new(k + 1, k, k);
            let imu = ImuSample {
                header,
                sample_time_s: plant.t,
                gyro: (s.q.inverse() * s.omega).into(),
                accel: [0.0; 3],
            };
            let fix = PositionFix {
                header,
                sample_time_s: plant.t,
                position: geom.centre().into(),
                orientation: [s.q.w, s.q.i, s.q.j, s.q.k],
                has_orientation: 1,
                ..PositionFix::default()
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
