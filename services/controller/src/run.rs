//! The controller's process: its ports opened from the deployment, the
//! estimate gate of its trigger, and the loop that runs the cycle until
//! termination.

use super::*;

/// The deployment's estimate gate, its first deadline one period after `epoch_ns`.
fn gate(cfg: &RunConfig, epoch_ns: u64) -> EstimateGate {
    let cc = &cfg.deployment.controller;
    let period_ns = cfg.period_ns();
    let trigger = if cfg.lockstep {
        Trigger::Lockstep
    } else if cc.trigger == ControllerTrigger::Estimate {
        Trigger::Estimate {
            period_ns,
            allowance_ns: cc.estimate_deadline_us * 1000,
        }
    } else {
        Trigger::FixedRate { period_ns }
    };
    EstimateGate::new(
        trigger,
        EstimatorLock::new(cc.stale_estimate_cycles, period_ns),
        Admission {
            stale_ns: cc.stale_estimate_cycles * period_ns,
            lockstep: cfg.lockstep,
        },
        epoch_ns,
    )
}

/// Runs the controller until termination.
pub fn run(ctx: &ProcessContext) -> Result<()> {
    let cfg = &ctx.cfg;
    let node = &ctx.node;
    let scenario = cfg.scenario()?;
    let est_sub = node.subscriber::<StateEstimate>(topics::ESTIMATE)?;
    let est_listener = node.chain_listener(topics::ESTIMATE, cfg.deployment.events)?;
    let ports = Ports {
        wrench: node.publisher::<WrenchRequest>(topics::WRENCH)?,
        wrench_notify: node.chain_notifier(topics::WRENCH, cfg.deployment.events)?,
        reference: node.publisher::<ControlReference>(topics::REFERENCE)?,
        diagnostics: node.publisher::<Diagnostics>(topics::DIAGNOSTICS)?,
        rotors: node.subscriber::<RotorCommand>(topics::ROTORS)?,
        paths: node.subscriber::<PathCommand>(topics::PATH_COMMAND)?,
        waypoints: node.subscriber::<WaypointCommand>(rollo_interfaces::waypoints::TOPIC)?,
    };
    let cc = &cfg.deployment.controller;
    let terrain = TerrainClient::open(
        node,
        TerrainClientConfig {
            radius: scenario.body.radius,
            // Exact mode asks for every point; predicted mode expands the
            // answer to the point it prefetched.
            reuse_distance: match cc.terrain_query {
                TerrainQueryMode::Predicted => cc.max_taylor_distance_m,
                TerrainQueryMode::Exact => 0.0,
            },
            fallback_distance: cc.max_taylor_distance_m,
            deadline_us: cc.terrain_deadline_us,
            lockstep: cfg.lockstep,
        },
    )?;
    let mut ctl = Controller {
        cfg,
        body: scenario.body,
        law: scenario.law.clone(),
        governor: scenario
            .governor
            .map(|settings| Governor::new(&scenario.law, scenario.body, settings)),
        governor_time: Latency::new(),
        target: None,
        margin: scenario.concavity_margin,
        mode: cc.terrain_query,
        terrain,
        integral: Integrator::default(),
        gate: gate(cfg, 0),
        holds: HoldCounts::default(),
        last_publish_ns: 0,
        seq: 0,
        diagnostics_seq: 0,
        reference_seq: 0,
        terrain_fallbacks: 0,
        wake: Latency::new(),
        cycle: Latency::new(),
        terrain_query: Latency::new(),
        rotor_inbox: Inbox::default(),
        path_inbox: Inbox::default(),
        waypoint_inbox: Inbox::default(),
        paths: PathSwitch::default(),
        paths_governed: 0,
        inject: Injector::default(),
        rows: RecordStream::create(
            &cfg.out_dir.join("control.csv"),
            Overflow::for_run(cfg.lockstep),
        )?,
    };
    let epoch = ctx.wait_for_start()?;
    // The governor's speed envelope, from the terrain-map server's jets
    // along the path (every set member is up now), before the first cycle.
    if let Some(g) = ctl.governor.as_mut() {
        // Every jet waited for: an answer late on a cold start is not a
        // point with no terrain (σ* = 0 there, and the path slowed for it).
        let samples = g.prepare(
            &mut ctl.terrain.patient(),
            scenario.concavity_margin,
            scenario.duration,
        );
        eprintln!(
            "controller: governor envelope from {samples} terrain jets along the path ({} without a jet)",
            g.envelope_missing_jets()
        );
    }
    ctl.inject = Injector::new(&cfg.deployment.faults, topics::WRENCH, epoch);
    // The run's last sample is the plant's last step (a driver's run
    // lasts as long; an endless one has none).
    ctl.gate = gate(cfg, epoch);
    if cfg.duration_s.is_finite() {
        ctl.gate = ctl
            .gate
            .with_last_sample(epoch + cfg.steps() * cfg.period_ns());
    }
    let diag_every = (0.1 / cfg.period_s()).round().max(1.0) as u64;
    let period = cfg.period_ns();
    // Runs the decided cycle, times it from the wake-up, counts a miss.
    let run_cycle = |ctl: &mut Controller, d: Decision, woke: u64| -> Result<()> {
        ctl.cycle(&ports, d)?;
        let published = ctl.last_publish_ns;
        ctl.cycle.record_ns(published - woke);
        ctl.gate.published(published);
        if ctl.gate.counts().cycles.is_multiple_of(diag_every) {
            ctl.diagnostics(&ports)?;
        }
        Ok(())
    };
    if cfg.lockstep || cc.trigger == ControllerTrigger::Estimate {
        // Woken by each estimate's event (lockstep: a cycle for each; else
        // the newest of a wake-up), with the gate's watchdog deadline as an
        // absolute one.
        while !terminating() {
            let by = ctl.gate.wake_by_ns();
            if now_ns() < by {
                wait_chain_until(&est_listener, by);
            }
            let woke = now_ns();
            let mut taken_publish_ns = None;
            while let Some(s) = est_sub.receive().context("receiving estimate")? {
                let now = now_ns();
                if !ctl.gate.offer(origin(&s), &s, now) {
                    continue;
                }
                if ctl.gate.per_estimate() {
                    if let Some(d) = ctl.gate.decide(now, None) {
                        run_cycle(&mut ctl, d, now)?;
                    }
                } else {
                    taken_publish_ns = Some(s.header.publish_ns);
                }
            }
            if ctl.gate.per_estimate() {
                continue;
            }
            if let Some(p) = taken_publish_ns {
                // Publish → woken: the hop's wake latency.
                ctl.wake.record_ns(woke.saturating_sub(p));
            }
            // None: an event without a taken estimate (refused, or from an
            // estimator not in control) before the deadline; wait again.
            if let Some(d) = ctl.gate.decide(woke, None) {
                run_cycle(&mut ctl, d, woke)?;
            }
        }
    } else {
        let mut clock = FixedRate::new(epoch, period, cc.phase_us * 1000, cc.spin_margin_us * 1000);
        while let Some(tick) = clock.wait() {
            ctl.wake.record_ns(tick.lateness_ns());
            ctl.gate.ticks_skipped(tick.skipped);
            while let Some(s) = est_sub.receive().context("receiving estimate")? {
                ctl.gate.offer(origin(&s), &s, now_ns());
            }
            // The plant's tick this cycle answers: the clock's, less the phase.
            let plant_tick = tick.deadline_ns - cc.phase_us * 1000;
            if let Some(d) = ctl.gate.decide(tick.woke_ns, Some(plant_tick)) {
                run_cycle(&mut ctl, d, tick.woke_ns)?;
            }
        }
    }
    let c = ctl.gate.counts();
    let (h, l) = (ctl.holds, ctl.gate.lock().counts());
    let mut inputs: InputRefusals = ctl
        .gate
        .inbox()
        .counters("estimate")
        .chain(ctl.rotor_inbox.counters("rotors"))
        .chain(ctl.path_inbox.counters("path_command"))
        .chain(ctl.waypoint_inbox.counters("waypoint_command"))
        .collect();
    for (reason, v) in ctl.terrain.answer_rejections.named() {
        if reason != "sequence_gaps" {
            inputs.insert(format!("input.terrain_answer.{reason}"), v);
        }
    }
    let progress = ctl.governor.as_ref().and_then(Governor::progress);
    let record = ctl.rows.finish()?;
    let mut r = ctx.result();
    r.set_counts(&ControllerCounts {
        cycles: c.cycles,
        deadline_misses: c.deadline_misses,
        skipped_cycles: c.skipped_cycles,
        holds_no_estimate: h.no_estimate,
        holds_stale_estimate: h.stale_estimate,
        holds_invalid_estimate: h.invalid_estimate,
        holds_no_terrain: h.no_terrain,
        holds_too_concave: h.too_concave,
        holds_run_ended: h.run_ended,
        terrain_fallbacks: ctl.terrain_fallbacks,
        terrain_predicted_hits: ctl.terrain.taylor_hits,
        terrain_exact_queries: ctl.terrain.exact_queries,
        repeated_estimates: c.repeated_estimates,
        estimate_deadline_holds: c.estimate_deadline_holds,
        estimator_switches: l.switches,
        conflicting_estimates: l.conflicting,
        last_gap_cycles: l.last_gap_cycles,
        max_gap_cycles: l.max_gap_cycles,
        max_recovery_cycles: l.max_recovery_cycles,
        max_recovery_samples: l.max_recovery_samples,
        active_estimator_id: u64::from(ctl.gate.lock().active().unwrap_or(0)),
        period_ns: cfg.period_ns(),
        paths_taken: ctl.paths.taken,
        paths_refused_wrong_law: ctl.paths.wrong_law,
        paths_refused_in_the_past: ctl.paths.in_the_past,
        paths_superseded: ctl.paths.superseded,
        paths_refused_governed: ctl.paths_governed,
        active_path_id: u64::from(ctl.paths.active()),
        faults_injected: ctl.inject.injected,
        governor_envelope_missing_jets: ctl
            .governor
            .as_ref()
            .map_or(0, |g| g.envelope_missing_jets() as u64),
        // When the transition ended, in µs of sample time (the report's
        // path error counts from there).
        governor_transition_end_us: progress
            .map(|p| (p.transition_end * 1e6).round().max(0.0) as u64),
        record_rows_dropped: record.dropped,
        inputs,
    });
    r.histogram("wake", &ctl.wake);
    r.histogram("cycle", &ctl.cycle);
    r.histogram("terrain_query", &ctl.terrain_query);
    r.histogram("terrain_turnaround", &ctl.terrain.turnaround);
    if progress.is_some() {
        r.histogram("governor", &ctl.governor_time);
    }
    Ok(ctx.write(r)?)
}
