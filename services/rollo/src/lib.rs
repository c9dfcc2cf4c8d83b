//! The rollo command line: the library behind `main`.
//!
//! `rollo sim` runs the paper's experiments model-in-the-loop in one process
//! and writes `trajectory.csv`, `summary.json`, `terrain.svg`, `errors.svg`.
//! `rollo` with no arguments runs both paper scenarios into a fresh folder.

pub mod plot;
pub mod sim;
pub mod up;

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
}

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
        Some(Command::Up(a)) => {
            up::up(&up::UpOptions {
                scenario: a.scenario,
                duration: a.duration,
                lockstep: a.lockstep,
                config: a.config,
                without: a.without,
                out: a.out,
                prefix: a.prefix,
                params: a.params,
                params_file: a.params_file,
                set: a.set,
                quiet: false,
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
        None => {
            up::up(&up::UpOptions::new("paper-trajectory"))?;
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
