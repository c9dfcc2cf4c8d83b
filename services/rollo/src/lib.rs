//! The rollo command line: the library behind `main`.
//!
//! `rollo sim` runs the paper's experiments model-in-the-loop in one process
//! and writes `trajectory.csv`, `summary.json`, `terrain.svg`, `errors.svg`.
//! `rollo` with no arguments runs both paper scenarios into a fresh folder.

pub mod plot;
pub mod scenario_config;
pub mod sim;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::{Args, Parser, Subcommand};
use rollo_model::simulation::{ControlMode, Scenario};

use crate::scenario_config::ScenarioConfig;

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
        None => {
            let base = sim::fresh_out_dir("sim");
            for name in Scenario::NAMES {
                run_sim(&SimArgs {
                    scenario: name.into(),
                    duration: None,
                    out: Some(base.join(name)),
                    control_rate: None,
                    params: vec![],
                    params_file: None,
                    print_params: false,
                })?;
            }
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
