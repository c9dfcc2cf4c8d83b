//! The rollo command line: the library behind the robot's `rollo` binary.
//!
//! `rollo` with no arguments runs the whole process set on the paper's
//! trajectory scenario and writes the report; `rollo sim` runs the paper's
//! experiments model-in-the-loop in one process. [`run`] maps each command
//! to one function of [`commands`]; the benchmark, the soak and their
//! helpers are not part of this binary (`rollo-bench`, in `benches/`).

pub mod commands;
pub mod inspect;
pub mod launcher;
pub mod live;
pub mod plot;
pub mod px4;
pub mod recording;
pub mod replay_check;
pub mod sim;
pub mod terrain;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};

/// On-board control of spherical rolling robots on uneven terrain.
#[derive(Debug, Parser)]
#[command(name = "rollo", version, about)]
pub struct Cli {
    /// What to run; without one, the process set on the paper's trajectory scenario.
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
    Record(RecordArgs),
    /// Serve a running set live to Foxglove (`rollo up --foxglove` starts it).
    Foxglove(FoxgloveArgs),
    /// Relay a running set's services over Zenoh to other computers
    /// (`rollo up --gateway` starts it; runs `rollo-gateway` beside rollo).
    Gateway(GatewayArgs),
    /// Republish a recording's services on a prefix, or check a controller against it.
    Replay(ReplayArgs),
    /// The services of a running set, live: ports, rates, ages, latencies.
    Top(TopArgs),
    /// Print a service's samples as they come.
    Echo(EchoArgs),
    /// Write the trajectory, error and latency pictures of a recording.
    Plot(PlotArgs),
    /// Point clouds and fitted maps: sample, fit, query, check.
    Terrain {
        /// What to do.
        #[command(subcommand)]
        command: terrain::TerrainCommand,
    },
    /// Write the run file for a set started by hand or by systemd.
    RunFile(RunFileArgs),
    /// Hold the kernel's CPU latency QoS at the run file's
    /// `cpu_dma_latency_us` until stopped (what `rollo up` does for its
    /// run; the `rollo-pm-qos` unit under systemd).
    PmQos(PmQosArgs),
    /// Ask a running set's PX4 driver to arm, switch to offboard or disarm
    /// PX4 (the set never does by itself).
    Px4 {
        /// What to ask.
        #[command(subcommand)]
        command: px4::Px4Command,
    },
}

/// The scenario and its overrides, shared by `rollo sim` and `rollo up`.
#[derive(Debug, Clone, Args)]
pub struct ScenarioArgs {
    /// Scenario: paper-angular-velocity, paper-trajectory (the paper's, ideal rotors), robot-angular-velocity or robot-trajectory (real rotors, governed). Default: the deployment's `scenario` (robot-trajectory in deploy/robot.toml and px4.toml), else paper-trajectory.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Duration (s); default the scenario's.
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Override a parameter: key=value in TOML syntax (repeatable), e.g.
    /// `--param mass=1.2 --param kv=[8,8,8] --param 'terrain={kind="plane", height=0.0}'`.
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// A TOML file of parameter overrides, applied before `--param`.
    #[arg(long, value_name = "FILE")]
    pub params_file: Option<PathBuf>,
}

/// Arguments of `rollo sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output folder; default a fresh one under ./runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Evaluate the law at this rate (Hz) with a zero-order hold; without it
    /// the law is evaluated inside the integrator (continuous, as the paper),
    /// or at 1000 Hz for a governed scenario (the governor runs per cycle).
    #[arg(long)]
    pub control_rate: Option<f64>,
    /// Print the scenario's parameters as TOML and exit.
    #[arg(long)]
    pub print_params: bool,
    /// Actuators: ideal (the paper's, unbounded) or bounded (MODEL.md's thrust limits).
    #[arg(long)]
    pub actuators: Option<String>,
}

/// Arguments of `rollo up`.
#[derive(Debug, Args)]
pub struct UpArgs {
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Lockstep: the plant steps when the rotor command for its step arrives
    /// (deterministic, faster than real time).
    #[arg(long)]
    pub lockstep: bool,
    /// Deployment TOML; default deploy/sim.toml (built in).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Leave a process out so another program can take its place (repeatable).
    #[arg(long)]
    pub without: Vec<rollo_runtime::process::Process>,
    /// Output folder; default a fresh one under ./runs.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// iceoryx2 prefix (domain and service-name prefix); default unique.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Override a deployment key, e.g. `--set controller.phase_us=300` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Noiseless, unbiased sensors and exact pose fixes (before any `--set`).
    #[arg(long)]
    pub ideal_sensors: bool,
    /// Record every service of the set to this MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Serve the set live to Foxglove on a WebSocket server at ADDR
    /// (default 127.0.0.1:8765, Foxglove's own): every service with its
    /// schema, the 3D scene, errors and latencies (a process of its own,
    /// off the chain's core; port 0 picks a free port, written to
    /// `foxglove.addr` in the run folder).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = live::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
    /// Relay the set over Zenoh by the deployment's `[gateway]` (listen
    /// endpoint, robot name, allow-list, rates, credentials): telemetry out,
    /// pose fixes, path commands and maps in, terrain queries answered (a
    /// process of its own, `rollo-gateway`, off the chain's core).
    #[arg(long)]
    pub gateway: bool,
    /// Be a ROS 2 participant by the deployment's `[ros2]` (domain, frames,
    /// topics, rates): odometry, TF, IMU, contact point, rotors and
    /// diagnostics out as ROS 2's standard messages, pose fixes in (a
    /// process of its own, `rollo-ros2`, off the chain's core).
    #[arg(long)]
    pub ros2: bool,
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

/// Arguments of `rollo service`.
#[derive(Debug, Args)]
pub struct ServiceArgs {
    /// plant, estimator, terrain-map, controller or allocator.
    pub name: rollo_runtime::process::Process,
    /// The run file written by `rollo up`.
    #[arg(long)]
    pub run: PathBuf,
}

/// Arguments of `rollo record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The set's prefix.
    #[arg(long)]
    pub prefix: Option<String>,
    /// The run file of the set (prefix, plan and run file kept in the recording).
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// The MCAP file.
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this many seconds.
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Go on in the next part (`STEM.N.mcap`) after this many seconds; 0:
    /// one file. Default: the run file's `recorder.split_s`, else 600.
    #[arg(long, allow_negative_numbers = true)]
    pub split_s: Option<f64>,
}

/// Arguments of `rollo foxglove`.
#[derive(Debug, Args)]
pub struct FoxgloveArgs {
    /// The run file of the set (prefix, scenario, deployment).
    #[arg(long)]
    pub run: PathBuf,
    /// Address to listen on.
    #[arg(long, default_value = live::DEFAULT_ADDR)]
    pub listen: String,
    /// Most messages per second per service channel.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// Scene updates per second.
    #[arg(long, default_value_t = 20.0)]
    pub scene_rate: f64,
}

/// Arguments of `rollo replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The MCAP file.
    pub file: PathBuf,
    /// The prefix to publish on; default a fresh one.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Only these services (topics, e.g. state/estimate), comma separated.
    #[arg(long, value_delimiter = ',')]
    pub services: Vec<String>,
    /// recorded (the recorded pace) or fast (as fast as possible).
    #[arg(long, default_value = "recorded")]
    pub pace: String,
    /// Feed a fresh controller the recorded estimates, rotor commands
    /// and terrain answers (a lockstep recording) and compare its wrench
    /// requests with the recorded ones, bit for bit.
    #[arg(long)]
    pub check_controller: bool,
    /// Print the recording's channels and counts and exit.
    #[arg(long)]
    pub info: bool,
}

/// Arguments of `rollo gateway`: handed to `rollo-gateway` as they are.
#[derive(Debug, Args)]
pub struct GatewayArgs {
    /// `rollo-gateway`'s arguments (`--run run.toml`; `rollo-gateway --help` for all).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub args: Vec<String>,
}

/// Arguments of `rollo top`.
#[derive(Debug, Args)]
pub struct TopArgs {
    /// The set's prefix.
    #[arg(long)]
    pub prefix: String,
    /// Refresh interval (s).
    #[arg(long, default_value_t = 1.0)]
    pub interval: f64,
    /// Frames to show (0: until Ctrl-C); 1 prints one frame plainly.
    #[arg(long, default_value_t = 0)]
    pub frames: u64,
}

/// Arguments of `rollo echo`.
#[derive(Debug, Args)]
pub struct EchoArgs {
    /// The service (topic), e.g. state/estimate.
    pub service: String,
    /// The set's prefix.
    #[arg(long)]
    pub prefix: String,
    /// Samples to print (0: until Ctrl-C).
    #[arg(long, default_value_t = 0)]
    pub count: u64,
}

/// Arguments of `rollo plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The MCAP file.
    pub file: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `rollo pm-qos`.
#[derive(Debug, Args)]
pub struct PmQosArgs {
    /// The run file (`rollo run-file`); its deployment's `cpu_dma_latency_us`.
    #[arg(long)]
    pub run: PathBuf,
}

/// Arguments of `rollo run-file`.
#[derive(Debug, Args)]
pub struct RunFileArgs {
    /// Deployment TOML; default deploy/sim.toml (built in).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Scenario (its law and reference drive the controller). Default: the
    /// deployment's `scenario`, else paper-trajectory.
    #[arg(long)]
    pub scenario: Option<String>,
    /// iceoryx2 prefix of the set.
    #[arg(long, default_value = "rollo")]
    pub prefix: String,
    /// Folder for run.toml and the processes' results.
    #[arg(long)]
    pub out: PathBuf,
    /// Run duration (s): the plant's, in simulation.
    #[arg(long, default_value_t = 3600.0, allow_negative_numbers = true)]
    pub duration: f64,
}

/// Runs `result` as a program's end: the error printed, the exit code.
pub fn exit_code(result: Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rollo: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Entry point: parse arguments, run, map errors to an exit code.
pub fn main_entry() -> ExitCode {
    exit_code(run(Cli::parse().command))
}

/// Runs a command; without one, the process set on the default scenario.
pub fn run(command: Option<Command>) -> Result<()> {
    use commands as c;
    match command {
        None => c::up_default(),
        Some(Command::Sim(a)) => c::sim(&a),
        Some(Command::Up(a)) => c::up(a),
        Some(Command::Service(a)) => c::service(&a),
        Some(Command::Record(a)) => c::record(&a),
        Some(Command::Foxglove(a)) => c::foxglove(&a),
        Some(Command::Gateway(a)) => c::gateway(&a),
        Some(Command::Replay(a)) => c::replay(a),
        Some(Command::Top(a)) => c::top(&a),
        Some(Command::Echo(a)) => c::echo(&a),
        Some(Command::Plot(a)) => inspect::plot(&a.file, &a.out),
        Some(Command::Terrain { command }) => terrain::run(&command),
        Some(Command::RunFile(a)) => c::run_file(&a),
        Some(Command::PmQos(a)) => c::pm_qos(&a),
        Some(Command::Px4 { command }) => px4::run(&command),
    }
}
