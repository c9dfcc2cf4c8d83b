//! The rollo command line: the library behind `main`.
//!
//! `rollo sim` runs the paper's experiments model-in-the-loop in one process
//! and writes `trajectory.csv`, `summary.json`, `terrain.svg`, `errors.svg`.
//! `rollo` with no arguments runs both paper scenarios into a fresh folder.

pub mod bench;
pub mod inspect;
pub mod launcher;
pub mod plot;
pub mod recording;
pub mod reference;
pub mod replay_check;
pub mod sim;
pub mod soak;
pub mod terrain;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::{Args, Parser, Subcommand};
use rollo_model::simulation::{ControlMode, Scenario};

use rollo_runtime::scenario::ScenarioConfig;

/// On-board control of spherical rolling robots on uneven terrain.
#[derive(Debug, Parser)]
#[command(name = "rollo", version, about)]
pub struct Cli {
    /// What to run; without one, both paper scenarios are simulated.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a paper scenario model-in-the-loop in one process.
    Sim(SimArgs),
    /// Run the whole process set on a scenario and write the report.
    Up(UpArgs),
    /// Run one process of the set (what `rollo up` starts).
    Service(ServiceArgs),
    /// Record a running set's services to an MCAP file (until Ctrl-C or --duration).
    Record {
        /// The set's prefix.
        #[arg(long)]
        prefix: Option<String>,
        /// The run file of the set (prefix, plan and run file kept in the recording).
        #[arg(long)]
        run: Option<PathBuf>,
        /// The MCAP file.
        #[arg(long)]
        out: PathBuf,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Republish a recording's services on a prefix, or check a controller against it.
    Replay {
        /// The MCAP file.
        file: PathBuf,
        /// The prefix to publish on; default a fresh one.
        #[arg(long)]
        prefix: Option<String>,
        /// Only these services (topics, e.g. state/estimate), comma separated.
        #[arg(long, value_delimiter = ',')]
        services: Vec<String>,
        /// recorded (the recorded pace) or fast (as fast as possible).
        #[arg(long, default_value = "recorded")]
        pace: String,
        /// Feed a fresh controller the recorded estimates, rotor commands
        /// and terrain answers (a lockstep recording) and compare its wrench
        /// requests with the recorded ones, bit for bit.
        #[arg(long)]
        check_controller: bool,
        /// Print the recording's channels and counts and exit.
        #[arg(long)]
        info: bool,
    },
    /// The services of a running set, live: ports, rates, ages, latencies.
    Top {
        /// The set's prefix.
        #[arg(long)]
        prefix: String,
        /// Refresh interval (s).
        #[arg(long, default_value_t = 1.0)]
        interval: f64,
        /// Frames to show (0: until Ctrl-C); 1 prints one frame plainly.
        #[arg(long, default_value_t = 0)]
        frames: u64,
    },
    /// Print a service's samples as they come.
    Echo {
        /// The service (topic), e.g. state/estimate.
        service: String,
        /// The set's prefix.
        #[arg(long)]
        prefix: String,
        /// Samples to print (0: until Ctrl-C).
        #[arg(long, default_value_t = 0)]
        count: u64,
    },
    /// Write the trajectory, error and latency pictures of a recording.
    Plot {
        /// The MCAP file.
        file: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Point clouds and fitted maps: sample, fit, query, check.
    Terrain {
        /// What to do.
        #[command(subcommand)]
        command: terrain::TerrainCommand,
    },
    /// The latency benchmark: the set against a bare timer probe and a
    /// Unix-socket pipeline, idle and loaded; pinning plans; a rate sweep.
    Bench(BenchArgs),
    /// The set in real time for a long run (default an hour), sampling
    /// resident memory, file descriptors and /dev/shm entries.
    Soak {
        /// Run length (s).
        #[arg(long, default_value_t = 3600.0)]
        duration: f64,
        /// Sampling interval (s).
        #[arg(long, default_value_t = 10.0)]
        interval: f64,
        /// Warm-up (s): growth is measured from the first sample after it.
        #[arg(long, default_value_t = 30.0)]
        warmup: f64,
        /// Scenario.
        #[arg(long, default_value = "paper-trajectory")]
        scenario: String,
        /// Output folder; default a fresh one under ./runs.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Write the run file for a set started by hand or by systemd.
    RunFile {
        /// Deployment TOML; default deploy/sim.toml (built in).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Scenario (its law and reference drive the controller).
        #[arg(long, default_value = "paper-trajectory")]
        scenario: String,
        /// iceoryx2 prefix of the set.
        #[arg(long, default_value = "rollo")]
        prefix: String,
        /// Folder for run.toml and the processes' results.
        #[arg(long)]
        out: PathBuf,
        /// Run duration (s): the plant's, in simulation.
        #[arg(long, default_value_t = 3600.0)]
        duration: f64,
    },
    /// Publish rotor commands on a set's prefix (the permission test's
    /// intruder): opens the rotor-command service as a publisher and sends
    /// `count` commands of `thrust` N on every rotor; fails if it may not.
    #[command(hide = true)]
    PublishRotors {
        /// The set's prefix.
        #[arg(long)]
        prefix: String,
        /// Commands to send.
        #[arg(long, default_value_t = 100)]
        count: u64,
        /// Thrust of every rotor (N).
        #[arg(long, default_value_t = 1.0)]
        thrust: f64,
    },
    /// A CPU hog on one core (the benchmark's load).
    #[command(hide = true)]
    Hog {
        /// Core to spin on.
        #[arg(long)]
        core: usize,
    },
    /// One stage of the socket pipeline (the benchmark's reference).
    #[command(hide = true)]
    ReferenceStage {
        /// plant, estimator, controller or allocator.
        name: String,
        /// The run file.
        #[arg(long)]
        run: PathBuf,
        /// The socket folder.
        #[arg(long)]
        dir: PathBuf,
    },
    /// The bare timer probe (the benchmark's reference).
    #[command(hide = true)]
    ReferenceProbe {
        /// The run file.
        #[arg(long)]
        run: PathBuf,
    },
}

/// Arguments of `rollo bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Seconds per run of the main comparison (6 runs: probe, set, sockets; idle and loaded).
    #[arg(long, default_value_t = 60.0)]
    pub duration: f64,
    /// Seconds per run of the plan comparison and the rate sweep (8 runs).
    #[arg(long, default_value_t = 15.0)]
    pub compare_duration: f64,
    /// Scenario.
    #[arg(long, default_value = "paper-trajectory")]
    pub scenario: String,
    /// Output folder; default a fresh one under ./runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Only the main comparison (no plans, no rate sweep).
    #[arg(long)]
    pub main_only: bool,
}

/// Arguments of `rollo up`.
#[derive(Debug, Args)]
pub struct UpArgs {
    /// Scenario: paper-angular-velocity or paper-trajectory.
    #[arg(long, default_value = "paper-trajectory")]
    pub scenario: String,
    /// Run duration (s); default the scenario's.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Lockstep: the plant steps when the rotor command for its step arrives
    /// (deterministic, faster than real time).
    #[arg(long)]
    pub lockstep: bool,
    /// Deployment TOML; default deploy/sim.toml (built in).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Leave a process out so another program can take its place (repeatable).
    #[arg(long)]
    pub without: Vec<String>,
    /// Output folder; default a fresh one under ./runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// iceoryx2 prefix (domain and service-name prefix); default unique.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Override a scenario parameter (as `rollo sim --param`).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// A TOML file of scenario overrides.
    #[arg(long, value_name = "FILE")]
    pub params_file: Option<PathBuf>,
    /// Override a deployment key, e.g. `--set controller.phase_us=300` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Noiseless, unbiased sensors and exact pose fixes (before any `--set`).
    #[arg(long)]
    pub ideal_sensors: bool,
    /// Record every service of the set to this MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// `kill -9` a process of the set at a time after the start, e.g.
    /// `--kill controller@2.5` (repeatable; real time): the launcher
    /// detects the death, restarts it by the deployment's `[supervisor]`
    /// policy, and reports detection and recovery times.
    #[arg(long, value_name = "NAME@SECONDS")]
    pub kill: Vec<String>,
    /// Add the `[[faults]]` of this TOML file to the deployment's (bad data
    /// injected into the set's own streams; see deploy/faults-drill.toml).
    #[arg(long, value_name = "FILE")]
    pub faults: Option<PathBuf>,
    /// Serve this fitted map (`rollo terrain fit`) instead of the analytic
    /// terrain; the plant keeps the analytic one as the true world.
    #[arg(long, value_name = "FILE.rmap")]
    pub terrain_map: Option<PathBuf>,
}

/// The `--set` overrides that make the plant's sensors ideal.
pub const IDEAL_SENSORS: [&str; 6] = [
    "plant.gyro_noise_std=0.0",
    "plant.gyro_bias=[0.0, 0.0, 0.0]",
    "plant.accel_noise_std=0.0",
    "plant.accel_bias=[0.0, 0.0, 0.0]",
    "plant.fix_position_std=0.0",
    "plant.fix_orientation_std=0.0",
];

/// Arguments of `rollo service`.
#[derive(Debug, Args)]
pub struct ServiceArgs {
    /// plant, estimator, terrain-map, controller or allocator.
    pub name: String,
    /// The run file written by `rollo up`.
    #[arg(long)]
    pub run: PathBuf,
}

/// Arguments of `rollo sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Scenario: paper-angular-velocity or paper-trajectory.
    #[arg(long, default_value = "paper-trajectory")]
    pub scenario: String,
    /// Simulated duration (s); default the scenario's.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output folder; default a fresh one under ./runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Evaluate the law at this rate (Hz) with a zero-order hold; without it
    /// the law is evaluated inside the integrator (continuous, as the paper).
    #[arg(long)]
    pub control_rate: Option<f64>,
    /// Override a parameter: key=value in TOML syntax (repeatable), e.g.
    /// `--param mass=1.2 --param kv=[8,8,8] --param terrain.kind=\"plane\"`.
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// A TOML file of parameter overrides, applied before `--param`.
    #[arg(long, value_name = "FILE")]
    pub params_file: Option<PathBuf>,
    /// Print the scenario's parameters as TOML and exit.
    #[arg(long)]
    pub print_params: bool,
    /// Actuators: ideal (the paper's, unbounded) or bounded (MODEL.md's thrust limits).
    #[arg(long)]
    pub actuators: Option<String>,
}

/// A fresh folder under the system's temporary directory.
fn tempfile_dir() -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("rollo-replay-{}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// Entry point: parse arguments, run, map errors to an exit code.
pub fn main_entry() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rollo: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Some(Command::Sim(args)) => run_sim(&args),
        Some(Command::Terrain { command }) => terrain::run(&command),
        Some(Command::Record {
            prefix,
            run,
            out,
            duration,
        }) => {
            let run_cfg = run
                .as_deref()
                .map(rollo_runtime::config::RunConfig::load)
                .transpose()?;
            let prefix = match (prefix, &run_cfg) {
                (Some(p), _) => p,
                (None, Some(r)) => r.prefix.clone(),
                (None, None) => bail!("--prefix or --run is needed"),
            };
            rollo_runtime::lifecycle::install_signal_handlers();
            rollo_runtime::lifecycle::follow_launcher();
            let (n, missed) = recording::record(&recording::RecorderOptions {
                prefix,
                file: out.clone(),
                duration_s: duration,
                run_toml: run.as_deref().map(std::fs::read_to_string).transpose()?,
                results_dir: run_cfg.as_ref().map(|r| r.out_dir.clone()),
                plan: run_cfg
                    .as_ref()
                    .map(|r| r.deployment.plan("recorder"))
                    .unwrap_or_default(),
            })?;
            eprintln!(
                "rollo record: {n} messages, {missed} missed → {}",
                out.display()
            );
            Ok(())
        }
        Some(Command::Replay {
            file,
            prefix,
            services,
            pace,
            check_controller,
            info,
        }) => {
            if info {
                print!("{}", recording::summary(&file)?);
                return Ok(());
            }
            let prefix = prefix.unwrap_or_else(launcher::unique_prefix);
            rollo_runtime::lifecycle::install_signal_handlers();
            if check_controller {
                let dir = tempfile_dir()?;
                let r = replay_check::check_controller(&file, &prefix, &dir)?;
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
            let recorded_pace = match pace.as_str() {
                "recorded" => true,
                "fast" => false,
                other => bail!("--pace `{other}`: recorded or fast"),
            };
            let n = recording::replay(&recording::ReplayOptions {
                file: file.clone(),
                prefix: prefix.clone(),
                services,
                recorded_pace,
            })?;
            println!("rollo replay: {n} messages on prefix {prefix}");
            Ok(())
        }
        Some(Command::Top {
            prefix,
            interval,
            frames,
        }) => {
            rollo_runtime::lifecycle::install_signal_handlers();
            if !(interval.is_finite() && interval > 0.0) {
                bail!("--interval must be a positive number of seconds");
            }
            inspect::top(
                &prefix,
                std::time::Duration::from_secs_f64(interval),
                frames,
            )
        }
        Some(Command::Echo {
            service,
            prefix,
            count,
        }) => {
            rollo_runtime::lifecycle::install_signal_handlers();
            inspect::echo(&prefix, &service, count)
        }
        Some(Command::Plot { file, out }) => inspect::plot(&file, &out),
        Some(Command::Up(a)) => {
            launcher::up(&launcher::UpOptions {
                scenario: a.scenario,
                duration: a.duration,
                lockstep: a.lockstep,
                config: a.config,
                without: a.without,
                out: a.out,
                prefix: a.prefix,
                params: a.params,
                params_file: a.params_file,
                set: {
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
                    set
                },
                record: a.record.map(std::path::absolute).transpose()?,
                quiet: false,
                kill: a
                    .kill
                    .iter()
                    .map(|k| {
                        let (n, t) = k.split_once('@').ok_or_else(|| {
                            anyhow::anyhow!("--kill `{k}`: expected NAME@SECONDS")
                        })?;
                        let t: f64 = t.parse().map_err(|_| {
                            anyhow::anyhow!("--kill `{k}`: `{t}` is not a time in seconds")
                        })?;
                        if !rollo_runtime::config::PROCESSES.contains(&n)
                            || !t.is_finite()
                            || t < 0.0
                        {
                            bail!(
                                "--kill `{k}`: expected one of {} and a time ≥ 0 s",
                                rollo_runtime::config::PROCESSES.join(", ")
                            );
                        }
                        Ok((n.to_string(), t))
                    })
                    .collect::<Result<_>>()?,
                faults: a.faults,
            })?;
            Ok(())
        }
        Some(Command::Service(a)) => {
            let run: fn(&rollo_runtime::config::RunConfig) -> Result<()> = match a.name.as_str() {
                "plant" => rollo_plant::run,
                "estimator" => rollo_estimator::run,
                "terrain-map" => rollo_terrain_map::run,
                "controller" => rollo_controller::run,
                "allocator" => rollo_allocator::run,
                other => bail!(
                    "service `{other}`: no such process (known: {})",
                    rollo_runtime::config::PROCESSES.join(", ")
                ),
            };
            let code = rollo_runtime::lifecycle::run_service(&a.name, &a.run, run);
            if code == ExitCode::SUCCESS {
                Ok(())
            } else {
                std::process::exit(1)
            }
        }
        Some(Command::Bench(a)) => {
            bench::bench(&bench::BenchOptions {
                duration: a.duration,
                compare_duration: a.compare_duration,
                scenario: a.scenario,
                out: a.out.unwrap_or_else(|| sim::fresh_out_dir("bench")),
                main_only: a.main_only,
            })?;
            Ok(())
        }
        Some(Command::Soak {
            duration,
            interval,
            warmup,
            scenario,
            out,
        }) => {
            let r = soak::soak(&soak::SoakOptions {
                duration_s: duration,
                interval_s: interval,
                warmup_s: warmup,
                scenario,
                out: out.unwrap_or_else(|| sim::fresh_out_dir("soak")),
            })?;
            soak::print(&r);
            Ok(())
        }
        Some(Command::PublishRotors {
            prefix,
            count,
            thrust,
        }) => {
            use rollo_interfaces::{Header, RotorCommand, topics};
            use rollo_runtime::clock::now_ns;
            let node = rollo_runtime::ipc::SetNode::new(&prefix, "intruder")?;
            let p = node.publisher::<RotorCommand>(topics::ROTORS)?;
            let n = node.notifier(topics::ROTORS)?;
            for k in 1..=count {
                let now = now_ns();
                p.send_copy(RotorCommand {
                    header: Header::new(k, now, now),
                    thrust: [thrust; 6],
                    ..RotorCommand::default()
                })
                .map_err(|e| anyhow::anyhow!("publishing: {e:?}"))?;
                n.notify()
                    .map_err(|e| anyhow::anyhow!("notifying: {e:?}"))?;
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            println!("published {count} rotor commands on {prefix}");
            Ok(())
        }
        Some(Command::Hog { core }) => reference::run_hog(core),
        Some(Command::RunFile {
            config,
            scenario,
            prefix,
            out,
            duration,
        }) => {
            let p =
                launcher::write_run_file(config.as_deref(), &scenario, &prefix, &out, duration)?;
            println!("wrote {}", p.display());
            Ok(())
        }
        Some(Command::ReferenceStage { name, run, dir }) => {
            rollo_runtime::lifecycle::install_signal_handlers();
            let cfg = rollo_runtime::config::RunConfig::load(&run)?;
            reference::run_stage(&name, &cfg, &dir)
        }
        Some(Command::ReferenceProbe { run }) => {
            rollo_runtime::lifecycle::install_signal_handlers();
            let cfg = rollo_runtime::config::RunConfig::load(&run)?;
            reference::run_probe(&cfg)
        }
        None => {
            launcher::up(&launcher::UpOptions::new("paper-trajectory"))?;
            Ok(())
        }
    }
}

fn run_sim(args: &SimArgs) -> Result<()> {
    let Some(preset) = Scenario::by_name(&args.scenario) else {
        bail!(
            "--scenario `{}` is not known; choose one of {}",
            args.scenario,
            Scenario::NAMES.join(", ")
        );
    };
    let mut params = args.params.clone();
    if let Some(d) = args.duration {
        params.push(format!("duration={d:?}"));
    }
    if let Some(a) = &args.actuators {
        params.push(format!("actuators={a:?}"));
    }
    let cfg = ScenarioConfig::from_scenario(&preset)
        .with_overrides(args.params_file.as_deref(), &params)?;
    if args.print_params {
        print!("{}", toml::to_string(&cfg)?);
        return Ok(());
    }
    let scenario = cfg.build(&args.scenario)?;
    let mode = match args.control_rate {
        None => ControlMode::Continuous,
        Some(r) if r.is_finite() && r > 0.0 => ControlMode::ZeroOrderHold { rate_hz: r },
        Some(r) => bail!("--control-rate must be a positive number of Hz, got {r}"),
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| sim::fresh_out_dir(&args.scenario));
    let report = sim::run(&scenario, mode, cfg.settle_fraction, &out)?;
    sim::print_summary(&report, &out);
    Ok(())
}
