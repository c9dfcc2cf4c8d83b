//! `rollo up`: the launcher. Starts the set as separate OS processes, pins
//! and prioritises them by the deployment, waits until all are ready, runs
//! the scenario, stops them, removes every iceoryx2 resource of its prefix,
//! and writes the run report: [`options`] (what it is asked), [`supervise`]
//! (the processes, on events), [`deaths`] (what followed each death),
//! [`report`] and [`print`] (the report), [`run_file`] (a set without it).

mod child;
pub mod deaths;
pub mod options;
pub mod print;
pub mod report;
pub mod run_file;
pub mod supervise;

pub use deaths::FaultRecord;
pub use options::{
    DEFAULT_DEPLOYMENT, DEFAULT_SCENARIO, UpOptions, deployment_with, load_deployment, load_faults,
    scenario_of, scenario_preset, unique_prefix,
};
pub use print::print_report;
pub use report::{Estimation, Report, estimation_errors};
pub use run_file::write_run_file;
pub use supervise::{Supervise, launch};

use anyhow::{Context, Result, bail};
use rollo_runtime::config::RunConfig;
use rollo_runtime::process::{Process, Role};
use rollo_runtime::scenario::ScenarioConfig;

/// Runs the set and returns its report.
pub fn up(opts: &UpOptions) -> Result<Report> {
    rollo_runtime::lifecycle::install_signal_handlers();
    for w in &opts.without {
        if w.role() != Role::Chain {
            bail!(
                "--without `{w}`: not a process of the chain (known: {})",
                Process::names(&Process::CHAIN)
            );
        }
    }
    let deployment = load_deployment(opts.config.as_deref())?;
    let mut deployment = deployment_with(&deployment, &opts.set)?;
    let scenario_name = scenario_of(opts.scenario.as_deref(), &deployment);
    let preset = options::scenario_preset(&scenario_name)?;
    if let Some(f) = &opts.faults {
        deployment.faults.extend(load_faults(f)?);
    }
    if opts.lockstep && deployment.for_lockstep() && !opts.quiet {
        eprintln!(
            "rollo up: lockstep: every process unpinned under the normal scheduler (the step is the set's time; `--set lockstep_realtime=true` applies the real-time plans)"
        );
    }
    let mut params = opts.params.clone();
    if let Some(d) = opts.duration {
        params.push(format!("duration={d:?}"));
    }
    let scenario_cfg = ScenarioConfig::from_scenario(&preset)
        .with_overrides(opts.params_file.as_deref(), &params)?;
    let scenario = scenario_cfg.build(&scenario_name)?;
    if scenario.identification.is_some() {
        bail!(
            "--param identify=true: the online identification runs in `rollo sim` only so far; the set's controller does not identify yet (docs/rotors-and-governor.md)"
        );
    }
    let out = opts
        .out
        .clone()
        .unwrap_or_else(|| crate::sim::fresh_out_dir("up"));
    let prefix = opts.prefix.clone().unwrap_or_else(unique_prefix);
    // One set per prefix, held until this launcher ends (however it ends).
    let _one_set = rollo_runtime::ipc::SetLock::acquire(&rollo_runtime::ipc::lock_dir(), &prefix)?;
    // PM QoS for the run's life, held before the first process starts.
    let (_pm_qos, pm_qos) = rollo_runtime::pm_qos::hold(deployment.cpu_dma_latency_us);
    if !pm_qos.held && pm_qos.requested_us.is_some() {
        eprintln!("rollo up: PM QoS {}", pm_qos.summary());
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let out = out.canonicalize()?;
    let run = RunConfig {
        prefix: prefix.clone(),
        out_dir: out.clone(),
        lockstep: opts.lockstep,
        duration_s: scenario.duration,
        scenario_name: scenario_name.clone(),
        deployment,
        scenario: scenario_cfg.clone(),
    };
    let run_path = out.join("run.toml");
    run.save(&run_path)?;
    let stale = rollo_runtime::ipc::cleanup_dead_nodes(&prefix).unwrap_or(0);
    // A plant state left by an earlier run in this folder is not this run's.
    let _ = std::fs::remove_file(rollo_plant::Resume::path(&out));

    let mut names: Vec<Process> = Process::CHAIN
        .into_iter()
        .filter(|n| !opts.without.contains(n))
        .collect();
    let mut children: Vec<(Process, Vec<String>)> = names
        .iter()
        .map(|n| {
            let args = vec![
                "service".into(),
                n.to_string(),
                "--run".into(),
                run_path.display().to_string(),
            ];
            (*n, args)
        })
        .collect();
    if run.deployment.px4.is_some() {
        if !opts.without.contains(&Process::Plant) {
            bail!(
                "the deployment has [px4]: start it with `--without plant` (the PX4 driver stands in for the plant)"
            );
        }
        let exe = sibling_executable(Process::Px4, "rollo-px4-driver")?;
        // In the plant's place: before the first process that follows the plant.
        let at = children
            .iter()
            .position(|(n, _)| *n > Process::Plant)
            .unwrap_or(children.len());
        children.insert(
            at,
            (
                Process::Px4,
                vec!["--run".into(), run_path.display().to_string()],
            ),
        );
        names.push(Process::Px4);
        eprintln!("rollo up: the PX4 driver is {}", exe.display());
    }
    if let Some(file) = &opts.record {
        // First, so it is subscribed before anything is published.
        children.insert(
            0,
            (
                Process::Recorder,
                vec![
                    "record".into(),
                    "--run".into(),
                    run_path.display().to_string(),
                    "--out".into(),
                    file.display().to_string(),
                ],
            ),
        );
        names.push(Process::Recorder);
    }
    if let Some(addr) = &opts.foxglove {
        // Before the set, like the recorder: subscribed before anything is published.
        children.insert(
            0,
            (
                Process::Foxglove,
                vec![
                    "foxglove".into(),
                    "--run".into(),
                    run_path.display().to_string(),
                    "--listen".into(),
                    addr.clone(),
                ],
            ),
        );
        names.push(Process::Foxglove);
    }
    if opts.gateway {
        let exe = gateway_executable()?;
        // Before the set, like the recorder: subscribed before anything is published.
        children.insert(
            0,
            (
                Process::Gateway,
                vec!["--run".into(), run_path.display().to_string()],
            ),
        );
        names.push(Process::Gateway);
        eprintln!("rollo up: the gateway is {}", exe.display());
    }
    if opts.ros2 {
        let exe = sibling_executable(Process::Ros2, "rollo-ros2")?;
        // Before the set, like the recorder: subscribed before anything is published.
        children.insert(
            0,
            (
                Process::Ros2,
                vec!["--run".into(), run_path.display().to_string()],
            ),
        );
        names.push(Process::Ros2);
        eprintln!("rollo up: the ROS 2 bridge is {}", exe.display());
    }
    // What a user needs while it runs, before it runs.
    if !opts.quiet {
        eprintln!(
            "rollo up: `{}` for {} s on prefix `{prefix}` (watch it: rollo top --prefix {prefix}){}; results in {}",
            scenario_name,
            scenario.duration,
            opts.foxglove
                .as_ref()
                .map(|a| format!("; Foxglove at ws://{a}"))
                .unwrap_or_default(),
            out.display()
        );
    }
    let done_when =
        (opts.lockstep && names.contains(&Process::Plant)).then_some(Process::Plant.name());
    // In lockstep there is no supervision node: make the node counter
    // owner-only before the processes open the domain all the same.
    let counter = if opts.lockstep {
        Some(rollo_runtime::ipc::SetNode::new(&prefix, "launcher")?)
    } else {
        None
    };
    let supervise = (!opts.lockstep).then(|| Supervise {
        prefix: prefix.clone(),
        policy: run.deployment.supervisor.clone(),
        period_ns: run.period_ns(),
        kills: opts.kill.clone(),
        out: out.clone(),
    });
    let children: Vec<(String, Vec<String>)> = children
        .into_iter()
        .map(|(p, args)| (p.to_string(), args))
        .collect();
    let (result, stop_result) = launch(
        &out,
        &children,
        scenario.duration,
        done_when,
        supervise.as_ref(),
    );
    drop(counter);
    let cleaned = rollo_runtime::ipc::cleanup_dead_nodes(&prefix).unwrap_or(0) + stale;
    let mut leftovers = rollo_runtime::ipc::leftover_files(&prefix);
    for f in &leftovers {
        let _ = std::fs::remove_file(f);
    }
    leftovers.retain(|f| f.exists());
    let stopped_ns = rollo_runtime::clock::now_ns();
    let faults = result?;
    stop_result?;
    let mut report = report::make_report(
        &run,
        &scenario,
        &names,
        &opts.without,
        leftovers.len(),
        cleaned,
    )?;
    // How long it ran: from the epoch the set was given to its stop.
    if let Some(epoch) = std::fs::read_to_string(out.join("started"))
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok())
        && !opts.lockstep
    {
        report.ran_s = (stopped_ns.saturating_sub(epoch) as f64 * 1e-9).min(scenario.duration);
    }
    report.interrupted = rollo_runtime::lifecycle::termination_signal().map(str::to_string);
    report.restarts = faults.iter().filter(|f| f.restarted).count();
    report.pm_qos = pm_qos;
    report.faults = faults;
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    if !opts.quiet {
        print_report(&report);
    }
    Ok(report)
}

/// The executable of process `name` of the set, given rollo's own: the
/// gateway is `rollo-gateway` beside it (its own crate, out of rollo's
/// build: Zenoh is heavy), or the one `ROLLO_GATEWAY` names; the PX4
/// driver likewise `rollo-px4` (DDS stays out of rollo's build), or
/// `ROLLO_PX4`, and the ROS 2 bridge `rollo-ros2`, or `ROLLO_ROS2`; every
/// other process is a subcommand of rollo.
pub(crate) fn executable(rollo: &std::path::Path, name: &str) -> std::path::PathBuf {
    let (env, exe) = match name.parse() {
        Ok(Process::Gateway) => (GATEWAY_ENV, GATEWAY_EXE),
        Ok(Process::Px4) => (PX4_ENV, PX4_EXE),
        Ok(Process::Ros2) => (ROS2_ENV, ROS2_EXE),
        _ => return rollo.to_path_buf(),
    };
    std::env::var_os(env)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| rollo.with_file_name(exe))
}

/// The ROS 2 bridge's executable.
pub const ROS2_EXE: &str = "rollo-ros2";
/// The environment variable naming another ROS 2 bridge executable.
pub const ROS2_ENV: &str = "ROLLO_ROS2";

/// The PX4 driver's executable.
pub const PX4_EXE: &str = "rollo-px4";
/// The environment variable naming another PX4 driver executable.
pub const PX4_ENV: &str = "ROLLO_PX4";

/// The executable of process `name` that is not rollo itself (built by
/// crate `package`), or an error saying how to build it.
pub fn sibling_executable(name: Process, package: &str) -> Result<std::path::PathBuf> {
    let me = std::env::current_exe().context("locating the rollo executable")?;
    let exe = executable(&me, name.name());
    if !exe.is_file() {
        bail!(
            "the {name} process needs {} beside rollo (not found); build it with `cargo build --release -p {package}`",
            exe.display()
        );
    }
    Ok(exe)
}

/// The gateway's executable.
pub const GATEWAY_EXE: &str = "rollo-gateway";
/// The environment variable naming another gateway executable.
pub const GATEWAY_ENV: &str = "ROLLO_GATEWAY";

/// `rollo-gateway` beside this executable, or an error saying how to build it.
pub fn gateway_executable() -> Result<std::path::PathBuf> {
    sibling_executable(Process::Gateway, "rollo-gateway")
}
