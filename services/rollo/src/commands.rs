//! One function per command of the `rollo` binary: each turns its parsed
//! arguments into the library's calls and prints what a person reads.

use std::process::ExitCode;

use anyhow::{Result, anyhow, bail};
use rollo_model::simulation::ControlMode;
use rollo_runtime::config::RunConfig;
use rollo_runtime::lifecycle::install_signal_handlers;
use rollo_runtime::process::{Process, Role};
use rollo_runtime::scenario::ScenarioConfig;

use crate::{
    EchoArgs, RecordArgs, ReplayArgs, RunFileArgs, ScenarioArgs, ServiceArgs, SimArgs, TopArgs,
    UpArgs, inspect, launcher, recording, replay_check, sim,
};

/// The `--set` overrides that make the plant's sensors ideal.
pub const IDEAL_SENSORS: [&str; 6] = [
    "plant.gyro_noise_std=0.0",
    "plant.gyro_bias=[0.0, 0.0, 0.0]",
    "plant.accel_noise_std=0.0",
    "plant.accel_bias=[0.0, 0.0, 0.0]",
    "plant.fix_position_std=0.0",
    "plant.fix_orientation_std=0.0",
];

/// `rollo` alone: the set on the paper's trajectory scenario in real time.
pub fn up_default() -> Result<()> {
    let report = launcher::up(&launcher::UpOptions::new("paper-trajectory"))?;
    interrupted_exit(&report)
}

/// `--duration` as one more parameter override, after the others.
fn overrides(s: &ScenarioArgs) -> Vec<String> {
    let mut params = s.params.clone();
    if let Some(d) = s.duration {
        params.push(format!("duration={d:?}"));
    }
    params
}

/// `rollo sim`.
pub fn sim(a: &SimArgs) -> Result<()> {
    let name = a
        .scenario
        .scenario
        .as_deref()
        .unwrap_or(launcher::DEFAULT_SCENARIO);
    let preset = launcher::scenario_preset(name)?;
    let mut params = overrides(&a.scenario);
    if let Some(act) = &a.actuators {
        params.push(format!("actuators={act:?}"));
    }
    let cfg = ScenarioConfig::from_scenario(&preset)
        .with_overrides(a.scenario.params_file.as_deref(), &params)?;
    if a.print_params {
        print!("{}", cfg.to_toml()?);
        return Ok(());
    }
    let scenario = cfg.build(name)?;
    let mode = match a.control_rate {
        // A governor runs at control instants: the set's 1 kHz.
        None if scenario.governor.is_some() => ControlMode::ZeroOrderHold { rate_hz: 1000.0 },
        None => ControlMode::Continuous,
        Some(r) if r.is_finite() && r > 0.0 => ControlMode::ZeroOrderHold { rate_hz: r },
        Some(r) => bail!("--control-rate must be a positive number of Hz, got {r}"),
    };
    let out = a.out.clone().unwrap_or_else(|| sim::fresh_out_dir(name));
    let report = sim::run(&scenario, mode, cfg.settle_fraction, &out)?;
    sim::print_summary(&report, &out);
    Ok(())
}

/// `--kill NAME@SECONDS`, checked.
fn parse_kill(k: &str) -> Result<(Process, f64)> {
    let (n, t) = k
        .split_once('@')
        .ok_or_else(|| anyhow!("--kill `{k}`: expected NAME@SECONDS"))?;
    let t: f64 = t
        .parse()
        .map_err(|_| anyhow!("--kill `{k}`: `{t}` is not a time in seconds"))?;
    let p = n
        .parse::<Process>()
        .ok()
        .filter(|p| p.role() != Role::Driver);
    match p {
        Some(p) if t.is_finite() && t >= 0.0 => Ok((p, t)),
        _ => bail!(
            "--kill `{k}`: expected one of {}, {} and a time ≥ 0 s",
            Process::names(&Process::CHAIN),
            Process::names(&Process::OBSERVERS)
        ),
    }
}

/// `rollo up`.
pub fn up(a: UpArgs) -> Result<()> {
    let mut set: Vec<String> = Vec::new();
    if a.ideal_sensors {
        set.extend(IDEAL_SENSORS.iter().map(|s| s.to_string()));
    }
    if let Some(m) = &a.terrain_map {
        let m = std::path::absolute(m)?;
        set.push("terrain_map.source=\"map\"".into());
        set.push(format!(
            "terrain_map.map_file={:?}",
            m.display().to_string()
        ));
    }
    set.extend(a.set);
    let report = launcher::up(&launcher::UpOptions {
        scenario: a.scenario.scenario,
        duration: a.scenario.duration,
        lockstep: a.lockstep,
        config: a.config,
        without: a.without,
        out: a.out,
        prefix: a.prefix,
        params: a.scenario.params,
        params_file: a.scenario.params_file,
        set,
        record: a.record.map(std::path::absolute).transpose()?,
        foxglove: a.foxglove,
        gateway: a.gateway,
        ros2: a.ros2,
        quiet: false,
        kill: a
            .kill
            .iter()
            .map(|k| parse_kill(k))
            .collect::<Result<_>>()?,
        faults: a.faults,
    })?;
    interrupted_exit(&report)
}

/// After a run that Ctrl-C cut short (its report written), the shell's
/// status for SIGINT, 130; a service manager's SIGTERM is a normal stop.
pub fn interrupted_exit(report: &launcher::Report) -> Result<()> {
    if report.interrupted.as_deref() == Some("SIGINT") {
        std::process::exit(130);
    }
    Ok(())
}

/// `rollo service NAME --run RUN.toml`: one process of the set.
pub fn service(a: &ServiceArgs) -> Result<()> {
    use rollo_runtime::service::run_service;
    let code = match a.name {
        Process::Plant => run_service::<rollo_plant::PlantService>(&a.run),
        Process::Estimator => run_service::<rollo_estimator::EstimatorService>(&a.run),
        Process::TerrainMap => run_service::<rollo_terrain_map::TerrainMapService>(&a.run),
        Process::Controller => run_service::<rollo_controller::ControllerService>(&a.run),
        Process::Allocator => run_service::<rollo_allocator::AllocatorService>(&a.run),
        other => bail!(
            "service `{other}`: not a process of the chain (known: {}; the others have programs of their own)",
            Process::names(&Process::CHAIN)
        ),
    };
    if code == ExitCode::SUCCESS {
        Ok(())
    } else {
        // run_service printed the error with the process's name.
        std::process::exit(1)
    }
}

/// `rollo foxglove`.
pub fn foxglove(a: &crate::FoxgloveArgs) -> Result<()> {
    let run = RunConfig::load(&a.run)?;
    install_signal_handlers();
    rollo_runtime::lifecycle::follow_launcher();
    crate::live::serve(
        &run,
        &crate::live::LiveOptions {
            listen: a.listen.clone(),
            raw_rate_hz: a.rate,
            scene_rate_hz: a.scene_rate,
            ..crate::live::LiveOptions::default()
        },
    )
}

/// `rollo gateway`: runs `rollo-gateway` (beside rollo) in this process's place.
pub fn gateway(a: &crate::GatewayArgs) -> Result<()> {
    use std::os::unix::process::CommandExt;
    let exe = crate::launcher::gateway_executable()?;
    let e = std::process::Command::new(&exe).args(&a.args).exec();
    Err(anyhow::anyhow!("running {}: {e}", exe.display()))
}

/// `rollo record`.
pub fn record(a: &RecordArgs) -> Result<()> {
    let run_cfg = a.run.as_deref().map(RunConfig::load).transpose()?;
    let prefix = match (&a.prefix, &run_cfg) {
        (Some(p), _) => p.clone(),
        (None, Some(r)) => r.prefix.clone(),
        (None, None) => bail!("--prefix or --run is needed"),
    };
    if let Some(d) = a.duration
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--duration {d}: must be a positive finite number of seconds");
    }
    let split_s = a.split_s.unwrap_or_else(|| {
        run_cfg
            .as_ref()
            .map_or_else(Default::default, |r| r.deployment.recorder)
            .split_s
    });
    if !(split_s.is_finite() && split_s >= 0.0) {
        bail!("--split-s {split_s}: must be a finite number of seconds, 0 or more");
    }
    install_signal_handlers();
    rollo_runtime::lifecycle::follow_launcher();
    // On its own (not the launcher's, which starts it before the set):
    // say so when nothing runs on the prefix yet, instead of a silent wait.
    if !rollo_runtime::lifecycle::launched() && !rollo_runtime::ipc::LiveSet::of(&prefix).is_live()
    {
        eprintln!(
            "rollo record: no live set on prefix `{prefix}` yet: recording what it publishes once one starts (Ctrl-C stops)"
        );
    }
    let (n, missed) = recording::record(&recording::RecorderOptions {
        prefix,
        look_every_ms: if run_cfg.as_ref().is_some_and(|r| r.lockstep) {
            1
        } else {
            5
        },
        file: a.out.clone(),
        split_s,
        duration_s: a.duration,
        run_toml: a.run.as_deref().map(std::fs::read_to_string).transpose()?,
        results_dir: run_cfg.as_ref().map(|r| r.out_dir.clone()),
        plan: run_cfg
            .as_ref()
            .map(|r| r.deployment.plan(Process::Recorder))
            .unwrap_or_default(),
    })?;
    eprintln!(
        "rollo record: {n} messages, {missed} missed → {}",
        a.out.display()
    );
    Ok(())
}

/// `rollo replay`.
pub fn replay(a: ReplayArgs) -> Result<()> {
    if a.info {
        print!("{}", recording::summary(&a.file)?);
        return Ok(());
    }
    let prefix = a.prefix.unwrap_or_else(launcher::unique_prefix);
    // A replay publishes: never into a live set's processes.
    rollo_runtime::ipc::LiveSet::refuse(&prefix, "rollo replay")?;
    install_signal_handlers();
    if a.check_controller {
        let dir = std::env::temp_dir().join(format!("rollo-replay-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let r = replay_check::check_controller(&a.file, &prefix, &dir)?;
        println!(
            "rollo replay --check-controller: {} wrench requests recorded, {} replayed, {} identical (all but header.publish_ns); terrain answered {} from the recording, {} unknown",
            r.recorded, r.replayed, r.identical, r.terrain_answered, r.terrain_unknown
        );
        let _ = rollo_runtime::ipc::cleanup_dead_nodes(&prefix);
        for f in rollo_runtime::ipc::leftover_files(&prefix) {
            let _ = std::fs::remove_file(f);
        }
        if r.identical != r.recorded || r.replayed != r.recorded {
            bail!(
                "the controller differs from the recording (first at wrench request {:?})",
                r.first_difference
            );
        }
        return Ok(());
    }
    let recorded_pace = match a.pace.as_str() {
        "recorded" => true,
        "fast" => false,
        other => bail!("--pace `{other}`: recorded or fast"),
    };
    let n = recording::replay(&recording::ReplayOptions {
        file: a.file,
        prefix: prefix.clone(),
        services: a.services,
        recorded_pace,
    })?;
    println!("rollo replay: {n} messages on prefix {prefix}");
    Ok(())
}

/// `rollo top`.
pub fn top(a: &TopArgs) -> Result<()> {
    install_signal_handlers();
    if !(a.interval.is_finite() && a.interval > 0.0) {
        bail!("--interval must be a positive number of seconds");
    }
    rollo_runtime::ipc::LiveSet::require(&a.prefix)?;
    inspect::top(
        &a.prefix,
        std::time::Duration::from_secs_f64(a.interval),
        a.frames,
    )
}

/// `rollo echo`.
pub fn echo(a: &EchoArgs) -> Result<()> {
    install_signal_handlers();
    rollo_runtime::ipc::LiveSet::require(&a.prefix)?;
    inspect::echo(&a.prefix, &a.service, a.count)
}

/// `rollo run-file`.
pub fn run_file(a: &RunFileArgs) -> Result<()> {
    let p = launcher::write_run_file(
        a.config.as_deref(),
        a.scenario.as_deref(),
        &a.prefix,
        &a.out,
        a.duration,
    )?;
    println!("wrote {}", p.display());
    Ok(())
}

/// `rollo pm-qos`: holds the run file's CPU latency QoS until SIGTERM or
/// Ctrl-C; a refusal (or no `cpu_dma_latency_us`) is an error naming why.
pub fn pm_qos(a: &crate::PmQosArgs) -> Result<()> {
    install_signal_handlers();
    let run = rollo_runtime::config::RunConfig::load(&a.run)?;
    let (hold, report) = rollo_runtime::pm_qos::hold(run.deployment.cpu_dma_latency_us);
    if hold.is_none() {
        anyhow::bail!("PM QoS of {}: {}", a.run.display(), report.summary());
    }
    println!("PM QoS {} until stopped", report.summary());
    rollo_runtime::lifecycle::wait_for_termination();
    drop(hold);
    Ok(())
}
