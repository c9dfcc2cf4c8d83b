//! The estimator process: it runs the error-state Kalman filter (the
//! default, `estimator.filter = "eskf"`) or the complementary estimator
//! (`"complementary"`) of `rollo-estimation`, on terrain jets from the
//! terrain-map server (`estimator.terrain = "server"`, the runtime's one
//! terrain client) or the scenario's own terrain (`"local"`), and publishes
//! one [`StateEstimate`] per IMU sample. This crate only turns messages into
//! the filter's calls and back.

use anyhow::{Context, Result};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rollo_estimation::{
    ASYNC_FIX_WINDOW_NS, Complementary, Eskf, EskfParams, Estimate, EstimationError, FixQueue,
    ImuMeasurement, PoseFix,
};
use rollo_interfaces::validate::{self as contract, Inbox};
use rollo_interfaces::{Header, ImuSample, PositionFix, StateEstimate, estimate_flags, topics};
use rollo_model::terrain::{AnalyticTerrain, Jet, JetSource, JetUnavailable};
use rollo_runtime::clock::now_ns;
use rollo_runtime::config::RunConfig;
use rollo_runtime::config::{EstimatorFilter, EstimatorTerrain};
use rollo_runtime::counts::EstimatorCounts;
use rollo_runtime::faults::Injector;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::origin;
use rollo_runtime::ipc::wait_chain_until;
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::process::Process;
use rollo_runtime::record::{Overflow, PoseRow, RecordStream};
use rollo_runtime::service::ProcessContext;
use rollo_runtime::terrain::{TerrainClient, TerrainClientConfig};

/// This process of the set.
pub const PROCESS: Process = Process::Estimator;

/// The contract's message for estimate `e` of IMU sample `imu`.
pub fn estimate_message(
    e: &Estimate,
    imu: &ImuSample,
    sequence: u64,
    publish_ns: u64,
    estimator_id: u32,
) -> StateEstimate {
    let c = &e.covariance;
    StateEstimate {
        header: Header::new(sequence, publish_ns, imu.header.origin_ns),
        sample_time_s: imu.sample_time_s,
        contact: e.contact.into(),
        centre: e.centre.into(),
        orientation: [e.q.w, e.q.i, e.q.j, e.q.k],
        omega: e.omega.into(),
        contact_velocity: e.contact_velocity.into(),
        psi: e.psi,
        position_variance: [c[(0, 0)], c[(1, 1)], e.psi_variance],
        orientation_variance: [c[(2, 2)], c[(3, 3)], c[(4, 4)]],
        omega_variance: e.omega_variance.into(),
        covariance: std::array::from_fn(|k| c[(k / 5, k % 5)]),
        gyro_bias: e.gyro_bias.into(),
        accel_bias: e.accel_bias.into(),
        flags: estimate_flags::ALL_VALID,
        estimator_id,
    }
}

/// The estimate that answers a sample the filter could not use: the last
/// good state `last` (or the initial one), flagged invalid with `reason`
/// (an [`estimate_flags`] reason bit). It carries the sample's time and
/// origin where they are sane (a finite time not before the last estimate's,
/// an origin not in the future), so a lockstep plant waiting for that
/// sample's command gets it; else the last estimate's time and now. The
/// chain answers every sample: the controller holds on it.
pub fn invalid_estimate(
    last: &StateEstimate,
    imu: &ImuSample,
    sequence: u64,
    publish_ns: u64,
    reason: u32,
) -> StateEstimate {
    let time_ok = imu.sample_time_s.is_finite() && imu.sample_time_s >= last.sample_time_s;
    let origin_ok = imu.header.origin_ns <= publish_ns && imu.header.origin_ns > 0;
    StateEstimate {
        header: Header::new(
            sequence,
            publish_ns,
            if origin_ok {
                imu.header.origin_ns
            } else {
                publish_ns
            },
        ),
        sample_time_s: if time_ok {
            imu.sample_time_s
        } else {
            last.sample_time_s
        },
        flags: reason,
        ..*last
    }
}

/// The filter's view of an IMU sample.
pub fn imu_measurement(imu: &ImuSample) -> ImuMeasurement {
    ImuMeasurement {
        t: imu.sample_time_s,
        gyro: Vector3::from(imu.gyro),
        specific_force: Vector3::from(imu.accel),
    }
}

/// The filter's view of a pose fix fused with the IMU sample of time
/// `sample_time_s` (s, the run's clock): its age is how much older its own
/// sample time is (0 for a sample's own fix, never negative).
pub fn pose_fix(fix: &PositionFix, sample_time_s: f64) -> PoseFix {
    let q = fix.orientation;
    PoseFix {
        position: Vector3::from(fix.position),
        orientation: (fix.has_orientation == 1)
            .then(|| UnitQuaternion::new_normalize(Quaternion::new(q[0], q[1], q[2], q[3]))),
        position_std: fix.position_std_m,
        orientation_std: fix.orientation_std_rad,
        age: (sample_time_s - fix.sample_time_s).max(0.0),
    }
}

/// The estimator's terrain: served, or the scenario's own.
pub enum Jets {
    /// From the terrain-map server.
    Served(Box<TerrainClient>),
    /// Evaluated in-process.
    Local(AnalyticTerrain),
}

impl JetSource for Jets {
    fn jet_at(&mut self, x: f64, y: f64) -> Result<Jet, JetUnavailable> {
        match self {
            Jets::Served(s) => s.jet_at(x, y),
            Jets::Local(t) => t.jet_at(x, y),
        }
    }
}

/// The filter the process runs.
enum Filter {
    Eskf(Box<Eskf<Jets>>),
    Complementary(Box<Complementary<Jets>>),
}

impl Filter {
    fn update(
        &mut self,
        imu: &ImuMeasurement,
        fix: Option<&PoseFix>,
    ) -> Result<Option<Estimate>, EstimationError> {
        match self {
            Filter::Eskf(f) => f.update(imu, fix),
            Filter::Complementary(f) => f.update(imu, fix),
        }
    }

    fn jets(&mut self) -> &mut Jets {
        match self {
            Filter::Eskf(f) => f.source_mut(),
            Filter::Complementary(f) => f.source_mut(),
        }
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

rollo_runtime::service!(
    /// The state estimator as a process of the set.
    EstimatorService,
    PROCESS,
    run
);

/// Runs the estimator process until termination.
pub fn run(ctx: &ProcessContext) -> Result<()> {
    let cfg = &ctx.cfg;
    let node = &ctx.node;
    let scenario = cfg.scenario()?;
    let imu_sub = node.subscriber::<ImuSample>(topics::IMU)?;
    let fix_sub = node.subscriber::<PositionFix>(topics::POSITION)?;
    let imu_listener = node.chain_listener(topics::IMU, cfg.deployment.events)?;
    let est_pub = node.publisher::<StateEstimate>(topics::ESTIMATE)?;
    let est_notify = node.chain_notifier(topics::ESTIMATE, cfg.deployment.events)?;
    let diag_pub = node.publisher::<rollo_interfaces::Diagnostics>(topics::DIAGNOSTICS)?;
    let ec = &cfg.deployment.estimator;
    let jets = match ec.terrain {
        EstimatorTerrain::Local => Jets::Local(scenario.terrain.clone()),
        EstimatorTerrain::Server => Jets::Served(Box::new(TerrainClient::open(
            node,
            TerrainClientConfig {
                radius: scenario.body.radius,
                reuse_distance: ec.max_taylor_distance_m,
                fallback_distance: ec.max_taylor_distance_m,
                deadline_us: ec.terrain_deadline_us,
                lockstep: cfg.lockstep,
            },
        )?)),
    };
    let mut filter = match ec.filter {
        EstimatorFilter::Complementary => Filter::Complementary(Box::new(Complementary::new(
            jets,
            scenario.body.radius,
            scenario.concavity_margin,
            ec.assumed_gyro_noise_std,
        ))),
        EstimatorFilter::Eskf => Filter::Eskf(Box::new(Eskf::new(
            jets,
            eskf_params(cfg, &scenario.body, scenario.concavity_margin),
        ))),
    };
    let id = ec.estimator_id;
    let period = cfg.period_s();
    let epoch = ctx.wait_for_start()?;
    let mut inject = Injector::new(&cfg.deployment.faults, topics::ESTIMATE, epoch);
    let mut seq = 0u64;
    let mut imu_inbox = Inbox::default();
    let mut fix_inbox = Inbox::default();
    let mut waiting = 0u64;
    let mut failures = 0u64;
    let mut invalid_published = 0u64;
    // What an invalid estimate repeats: the last good one, at first the
    // scenario's initial pose at rest (flags say it is not valid anyway).
    let mut last_good = StateEstimate {
        orientation: [1.0, 0.0, 0.0, 0.0],
        estimator_id: id,
        ..StateEstimate::default()
    };
    let mut last_failure: Option<String> = None;
    // The fixes not yet fused: the plant's own and asynchronous ones
    // (another computer's, via the gateway).
    let mut fixes: FixQueue<PositionFix> = FixQueue::new(8);
    let mut compute = Latency::new();
    let (mut hop, mut stage) = (Latency::new(), Latency::new());
    // The estimates at the plant's record times (every 10 ms), for the report.
    let mut rows = RecordStream::<PoseRow>::create(
        &cfg.out_dir.join("estimates.csv"),
        Overflow::for_run(cfg.lockstep),
    )?;
    // The second line of defence against a lost wake-up: in real time, a
    // one-shot watchdog three periods after the last sample; when it fires
    // the subscriber is drained as after an event, and a sample found then
    // is counted (`imu_watchdog_found`: a wake-up that was lost). Armed once
    // per gap: a set without samples does not wake.
    let watchdog_ns = 3 * cfg.period_ns();
    let (mut watchdog_at, mut watchdog_fired, mut watchdog_found) = (u64::MAX, 0u64, 0u64);
    while !terminating() {
        // Woken by the IMU sample's event (or termination), once.
        let event = wait_chain_until(&imu_listener, watchdog_at);
        let woke = now_ns();
        let fired = !event && woke >= watchdog_at;
        if fired {
            watchdog_fired += 1;
            watchdog_at = u64::MAX;
        }
        let mut first = true;
        while let Some(s) = imu_sub.receive().context("receiving IMU sample")? {
            let imu = *s;
            if !cfg.lockstep {
                watchdog_at = woke + watchdog_ns;
            }
            if first && fired {
                watchdog_found += 1;
            }
            if first {
                // Publish → woken: the IMU hop's wake latency (the first
                // sample of the wake-up; later ones waited in the buffer).
                hop.record_ns(woke.saturating_sub(imu.header.publish_ns));
                first = false;
            }
            // The fix of a sample is published before it: drain the fixes
            // per sample, or a burst would outrun them.
            while let Some(f) = fix_sub.receive().context("receiving position fix")? {
                let fx = *f;
                if !fix_inbox.admit(
                    origin(&f),
                    fx.header.seq,
                    contract::fix(&fx, cfg.check_now()),
                ) {
                    continue;
                }
                fixes.push(fx.header.origin_ns, fx);
            }
            let t0 = now_ns();
            // A sample the filter cannot use still gets an answer: an
            // invalid estimate saying why, so the chain (and a lockstep
            // plant) never waits on an estimate that will not come.
            let mut answer_invalid = |reason: u32| -> Result<()> {
                seq += 1;
                invalid_published += 1;
                inject
                    .send(
                        &est_pub,
                        invalid_estimate(&last_good, &imu, seq, now_ns(), reason),
                    )
                    .context("publishing invalid estimate")?;
                est_notify.notify().context("notifying estimate")?;
                Ok(())
            };
            if !imu_inbox.admit(
                origin(&s),
                imu.header.seq,
                contract::imu(&imu, rollo_interfaces::validate::Now::of(t0, cfg.lockstep)),
            ) {
                fixes.drop_for(imu.header.origin_ns);
                answer_invalid(estimate_flags::SAMPLE_REFUSED)?;
                continue;
            }
            // An asynchronous fix is matched by its arrival; one taken
            // longer than the window before the sample is too old to use.
            let window_s = ASYNC_FIX_WINDOW_NS as f64 * 1e-9;
            let fix = fixes
                .take_fresh_for(imu.header.origin_ns, |f| {
                    imu.sample_time_s - f.sample_time_s <= window_s
                })
                .map(|f| pose_fix(&f, imu.sample_time_s));
            let out = match filter.update(&imu_measurement(&imu), fix.as_ref()) {
                Ok(Some(o)) => o,
                Ok(None) => {
                    waiting += 1;
                    answer_invalid(estimate_flags::AWAITING_FIX)?;
                    continue;
                }
                Err(e) => {
                    failures += 1;
                    last_failure = Some(format!("t = {} s: {e:#}", imu.sample_time_s));
                    answer_invalid(estimate_flags::FILTER_FAILED)?;
                    continue;
                }
            };
            seq += 1;
            let message = estimate_message(&out, &imu, seq, now_ns(), id);
            last_good = message;
            inject
                .send(&est_pub, message)
                .context("publishing estimate")?;
            let published = now_ns();
            compute.record_ns(published - t0);
            stage.record_ns(published - woke);
            est_notify.notify().context("notifying estimate")?;
            if seq.is_multiple_of(100) {
                let s = compute.summary();
                diag_pub
                    .send_copy(rollo_interfaces::Diagnostics {
                        header: Header::new(seq / 100, now_ns(), 0),
                        process: rollo_interfaces::process_name(PROCESS.name()),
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
            if rollo_runtime::record::is_record_time(imu.sample_time_s, period) {
                rows.push(PoseRow {
                    t: imu.sample_time_s,
                    centre: out.centre.into(),
                    q: [out.q.w, out.q.i, out.q.j, out.q.k],
                    omega: out.omega.into(),
                    contact_velocity: out.contact_velocity.into(),
                });
            }
            if let Jets::Served(s) = filter.jets() {
                let next = out.contact.xy() + out.contact_velocity * period;
                s.prefetch(next)?;
            }
        }
    }
    let record = rows.finish()?;
    let mut r = ctx.result();
    let fc = fixes.counts();
    let mut counts = EstimatorCounts {
        estimates: seq,
        rejected_inputs: imu_inbox.rejections.total() + fix_inbox.rejections.total(),
        faults_injected: inject.injected,
        samples_before_first_fix: waiting,
        imu_watchdog_fired: watchdog_fired,
        imu_watchdog_found: watchdog_found,
        own_fixes_fused: fc.own_fused,
        async_fixes_fused: fc.async_fused,
        fixes_superseded: fc.superseded,
        fixes_expired: fc.expired,
        fixes_evicted: fc.evicted,
        fixes_orphaned: fc.orphaned,
        fixes_too_old: fc.too_old,
        update_failures: failures,
        invalid_estimates_published: invalid_published,
        record_rows_dropped: record.dropped,
        inputs: imu_inbox
            .counters("imu")
            .chain(fix_inbox.counters("position"))
            .collect(),
        ..EstimatorCounts::default()
    };
    r.histogram("update_compute", &compute);
    r.histogram("imu_hop", &hop);
    r.histogram("stage", &stage);
    if let Filter::Eskf(f) = &mut filter {
        let c = f.counts();
        counts.fixes_fused = Some(c.fixes_fused);
        counts.fixes_rejected = Some(c.fixes_rejected);
        counts.accel_fused = Some(c.accel_fused);
        counts.accel_rejected = Some(c.accel_rejected);
        counts.reinitialisations = Some(c.reinitialisations);
    }
    if let Jets::Served(s) = filter.jets() {
        counts.terrain_taylor_hits = Some(s.taylor_hits);
        counts.terrain_exact_queries = Some(s.exact_queries);
        for (reason, v) in s.answer_rejections.named() {
            if reason != "sequence_gaps" {
                counts
                    .inputs
                    .insert(format!("input.terrain_answer.{reason}"), v);
            }
        }
        r.histogram("terrain_turnaround", &s.turnaround);
    }
    r.set_counts(&counts);
    if let Some(f) = &last_failure {
        r.notes.push(format!("last update failure: {f}"));
    }
    ctx.write(r)?;
    Ok(())
}
