//! One row of the benchmark each: the run file of a run, and the bare
//! probe, the wake chain, the socket pipeline and the set run and read back
//! as a row; the rate sweep's deployment.

use super::*;

pub(super) fn run_config(
    dep: &Deployment,
    scenario: &str,
    duration: f64,
    out: &Path,
) -> Result<(RunConfig, PathBuf)> {
    let preset =
        Scenario::by_name(scenario).ok_or_else(|| anyhow!("unknown scenario `{scenario}`"))?;
    let sc = ScenarioConfig::from_scenario(&preset)
        .with_overrides(None, &[format!("duration={duration:?}")])?;
    std::fs::create_dir_all(out)?;
    let out = out.canonicalize()?;
    let run = RunConfig {
        prefix: format!("rollobench{}", std::process::id()),
        out_dir: out.clone(),
        lockstep: false,
        duration_s: duration,
        scenario_name: scenario.into(),
        deployment: dep.clone(),
        scenario: sc,
    };
    let path = out.join("run.toml");
    run.save(&path)?;
    Ok((run, path))
}

pub(super) fn probe_row(
    dep: &Deployment,
    o: &BenchOptions,
    load: &str,
    out: &Path,
    rate: u64,
) -> Result<Row> {
    let (run, path) = run_config(dep, &o.scenario, o.duration, out)?;
    let children = vec![(
        "probe".to_string(),
        vec![
            "reference-probe".into(),
            "--run".into(),
            path.display().to_string(),
        ],
    )];
    let (r, s) = launch(out, &children, run.duration_s, Some("probe"), None);
    r?;
    s?;
    let p = ServiceResult::read(out, "probe")?;
    let wake = p.latency("wake");
    wake.write_hgrm(&out.join("wake.hgrm"))?;
    let counts: StageCounts = p.counts();
    Ok(Row {
        what: "bare timer probe".into(),
        load: load.into(),
        rate_hz: rate,
        wake: wake.summary(),
        cycle: None,
        terrain_query: None,
        end_to_end: None,
        deadline_misses: counts.deadline_misses.unwrap_or(0),
        cycles: counts.cycles.unwrap_or(0),
        cpu_percent: vec![("probe".into(), p.cpu_percent_of_one_core())],
        hops: Vec::new(),
    })
}

pub(super) fn wake_chain_row(
    dep: &Deployment,
    o: &BenchOptions,
    load: &str,
    out: &Path,
    rate: u64,
    flavour: &str,
) -> Result<Row> {
    let (run, path) = run_config(dep, &o.scenario, o.duration, out)?;
    let children: Vec<(String, Vec<String>)> = crate::wake_chain::STAGES
        .iter()
        .rev() // receivers first
        .map(|s| {
            (
                format!("wake-{flavour}-{s}"),
                vec![
                    "wake-stage".into(),
                    s.to_string(),
                    "--events".into(),
                    flavour.into(),
                    "--run".into(),
                    path.display().to_string(),
                ],
            )
        })
        .collect();
    let source = format!("wake-{flavour}-plant");
    // The source ends the run after its duration; the launcher's own stop
    // comes later, so it never races the source's end.
    let (r, s) = launch(out, &children, run.duration_s + 5.0, Some(&source), None);
    r?;
    s?;
    let res: Vec<ServiceResult> = crate::wake_chain::STAGES
        .iter()
        .map(|s| ServiceResult::read(out, &format!("wake-{flavour}-{s}")))
        .collect::<Result<_, _>>()?;
    let e2e = res[3].latency("end_to_end");
    e2e.write_hgrm(&out.join("end_to_end.hgrm"))?;
    let hops: Vec<(String, Percentiles)> = ["imu", "estimate", "wrench"]
        .iter()
        .zip(&res[1..])
        .map(|(h, r)| (h.to_string(), r.latency("wake").summary()))
        .collect();
    Ok(Row {
        what: format!("wake chain ({flavour} events)"),
        load: load.into(),
        rate_hz: rate,
        wake: res[1].latency("wake").summary(),
        cycle: Some(res[0].latency("notify").summary()),
        terrain_query: None,
        end_to_end: Some(e2e.summary()),
        deadline_misses: 0,
        cycles: res[3].counts::<StageCounts>().samples.unwrap_or(0),
        cpu_percent: res
            .iter()
            .map(|r| (r.name.clone(), r.cpu_percent_of_one_core()))
            .collect(),
        hops,
    })
}

pub(super) fn socket_row(
    dep: &Deployment,
    o: &BenchOptions,
    load: &str,
    out: &Path,
    rate: u64,
) -> Result<Row> {
    let (run, path) = run_config(dep, &o.scenario, o.duration, out)?;
    let dir = crate::reference::socket_dir(out);
    std::fs::create_dir_all(&dir)?;
    let children: Vec<(String, Vec<String>)> = SOCKET_STAGES
        .iter()
        .rev() // receivers first
        .map(|s| {
            (
                format!("uds-{s}"),
                vec![
                    "reference-stage".into(),
                    s.to_string(),
                    "--run".into(),
                    path.display().to_string(),
                    "--dir".into(),
                    dir.display().to_string(),
                ],
            )
        })
        .collect();
    let (r, s) = launch(out, &children, run.duration_s, None, None);
    r?;
    s?;
    let _ = std::fs::remove_dir_all(&dir);
    let res: Vec<ServiceResult> = SOCKET_STAGES
        .iter()
        .map(|s| ServiceResult::read(out, &format!("uds-{s}")))
        .collect::<Result<_, _>>()?;
    let ctl = &res[2];
    let ctl_counts: StageCounts = ctl.counts();
    let alloc = &res[3];
    let (wake, cycle, e2e) = (
        ctl.latency("wake"),
        ctl.latency("cycle"),
        alloc.latency("end_to_end"),
    );
    wake.write_hgrm(&out.join("wake.hgrm"))?;
    cycle.write_hgrm(&out.join("cycle.hgrm"))?;
    e2e.write_hgrm(&out.join("end_to_end.hgrm"))?;
    Ok(Row {
        what: "socket pipeline".into(),
        load: load.into(),
        rate_hz: rate,
        wake: wake.summary(),
        cycle: Some(cycle.summary()),
        terrain_query: None,
        end_to_end: Some(e2e.summary()),
        deadline_misses: ctl_counts.deadline_misses.unwrap_or(0),
        cycles: ctl_counts.cycles.unwrap_or(0),
        cpu_percent: res
            .iter()
            .map(|r| (r.name.clone(), r.cpu_percent_of_one_core()))
            .collect(),
        hops: Vec::new(),
    })
}

pub(super) fn set_row(
    what: &str,
    set: &[String],
    o: &BenchOptions,
    load: &str,
    out: &Path,
    duration: f64,
    rate: u64,
) -> Result<(Row, [Latency; 4])> {
    let mut opts = UpOptions::new(&o.scenario);
    opts.duration = Some(duration);
    opts.out = Some(out.to_path_buf());
    opts.quiet = true;
    opts.set = set.to_vec();
    let r = rollo::launcher::up(&opts)?;
    let read = |f: &str| -> Latency {
        let ctl = ServiceResult::read(out, "controller").unwrap_or_default();
        let alloc = ServiceResult::read(out, "allocator").unwrap_or_default();
        match f {
            "end_to_end" => alloc.latency("end_to_end"),
            other => ctl.latency(other),
        }
    };
    let est = ServiceResult::read(out, "estimator").unwrap_or_default();
    let alloc = ServiceResult::read(out, "allocator").unwrap_or_default();
    let hops = vec![
        ("imu".to_string(), est.latency("imu_hop").summary()),
        ("estimate".to_string(), r.latency_us.wake),
        ("wrench".to_string(), alloc.latency("wrench_hop").summary()),
    ];
    let hists = [
        read("wake"),
        read("cycle"),
        read("terrain_query"),
        read("end_to_end"),
    ];
    Ok((
        Row {
            what: what.into(),
            load: load.into(),
            rate_hz: rate,
            wake: r.latency_us.wake,
            cycle: Some(r.latency_us.cycle),
            terrain_query: Some(r.latency_us.terrain_query),
            end_to_end: Some(r.latency_us.end_to_end),
            deadline_misses: r.deadline_misses,
            cycles: r.cycles,
            cpu_percent: r
                .processes
                .iter()
                .map(|p| (p.name.clone(), p.cpu_percent_of_one_core))
                .collect(),
            hops,
        },
        hists,
    ))
}

/// The sweep's deployment at `rate`: the chain alone on core 1 (the
/// simulated plant's RK4 on core 0), so the highest rate sustained is the
/// chain's, not the simulation's.
pub(super) fn rate_overrides(rate: u64) -> Vec<String> {
    let period = 1_000_000 / rate;
    vec![
        "processes.plant.core=0".to_string(),
        format!("period_us={period}"),
        format!("controller.phase_us={}", period / 4),
        format!("controller.estimate_deadline_us={}", period / 2),
        format!(
            "controller.terrain_deadline_us={}",
            (period * 3 / 10).max(20)
        ),
    ]
}
