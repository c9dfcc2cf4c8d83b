//! What `rollo up` is asked to do: the options, the deployment with its
//! `--set` overrides and `--faults` file, the prefix.

use rollo_runtime::process::Process;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};
use rollo_runtime::clock::now_ns;
use rollo_runtime::config::Deployment;

/// The scenario when neither the command line nor the deployment names one.
pub const DEFAULT_SCENARIO: &str = "paper-trajectory";

/// The deployment used when `--config` is not given (`deploy/sim.toml`).
pub const DEFAULT_DEPLOYMENT: &str = include_str!("../../../../deploy/sim.toml");

/// What `rollo up` is asked to do.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// Scenario name; default the deployment's `scenario`, else
    /// [`DEFAULT_SCENARIO`].
    pub scenario: Option<String>,
    /// Duration (s); default the scenario's.
    pub duration: Option<f64>,
    /// Lockstep instead of real time.
    pub lockstep: bool,
    /// Deployment file; default `deploy/sim.toml` (built in).
    pub config: Option<PathBuf>,
    /// Processes to leave out.
    pub without: Vec<Process>,
    /// Output folder.
    pub out: Option<PathBuf>,
    /// iceoryx2 prefix; default unique per run.
    pub prefix: Option<String>,
    /// Scenario parameter overrides.
    pub params: Vec<String>,
    /// Scenario parameter file.
    pub params_file: Option<PathBuf>,
    /// Deployment overrides `key=value` (TOML), applied after the file.
    pub set: Vec<String>,
    /// Record every service to this MCAP file.
    pub record: Option<PathBuf>,
    /// Serve the set live to Foxglove at this address.
    pub foxglove: Option<String>,
    /// Start the Zenoh gateway (`rollo-gateway`) by the deployment's `[gateway]`.
    pub gateway: bool,
    /// Start the ROS 2 bridge (`rollo-ros2`) by the deployment's `[ros2]`.
    pub ros2: bool,
    /// Print less.
    pub quiet: bool,
    /// `kill -9` of process `name` at `t` s after the start (real time).
    pub kill: Vec<(Process, f64)>,
    /// A TOML file of `[[faults]]` to add to the deployment's.
    pub faults: Option<PathBuf>,
}

impl UpOptions {
    /// The defaults: the paper's trajectory scenario in real time.
    pub fn new(scenario: &str) -> Self {
        Self {
            scenario: Some(scenario.into()),
            duration: None,
            lockstep: false,
            config: None,
            without: vec![],
            record: None,
            foxglove: None,
            gateway: false,
            ros2: false,
            out: None,
            prefix: None,
            params: vec![],
            params_file: None,
            set: vec![],
            quiet: false,
            kill: vec![],
            faults: None,
        }
    }
}

/// A prefix no other run uses.
pub fn unique_prefix() -> String {
    let n = now_ns() % 1_000_000_000;
    format!("rollo{}x{n}", std::process::id())
}

/// Applies `key=value` overrides to a deployment (TOML values); unknown keys
/// are refused with their name.
pub fn deployment_with(base: &Deployment, set: &[String]) -> Result<Deployment> {
    let mut table = toml::Table::try_from(base)?;
    for pair in set {
        let (k, v) = pair
            .split_once('=')
            .ok_or_else(|| anyhow!("--set `{pair}`: expected key=value"))?;
        let value: toml::Value = match format!("v = {v}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(v.into())),
            Err(_) => toml::Value::String(v.trim().into()),
        };
        let mut t = &mut table;
        let parts: Vec<&str> = k.trim().split('.').collect();
        for (i, p) in parts.iter().enumerate() {
            if i + 1 == parts.len() {
                t.insert((*p).to_string(), value.clone());
            } else {
                t = t
                    .entry((*p).to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                    .as_table_mut()
                    .ok_or_else(|| anyhow!("--set `{pair}`: `{p}` is not a table"))?;
            }
        }
    }
    let d: Deployment = toml::Value::Table(table)
        .try_into()
        .map_err(|e| anyhow!("--set: {e}"))?;
    d.validate().map_err(|e| anyhow!("--set: {e}"))?;
    Ok(d)
}

/// The `[[faults]]` of a TOML file (nothing else in it); errors name the
/// file, line and key.
pub fn load_faults(path: &Path) -> Result<Vec<rollo_runtime::faults::FaultSpec>> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        faults: Vec<rollo_runtime::faults::FaultSpec>,
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let f: File = toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    for (i, spec) in f.faults.iter().enumerate() {
        spec.validate(i)
            .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    }
    Ok(f.faults)
}

/// The scenario preset called `name`, or the error that lists the names.
pub fn scenario_preset(name: &str) -> Result<rollo_model::simulation::Scenario> {
    use rollo_model::simulation::Scenario;
    Scenario::by_name(name).ok_or_else(|| {
        anyhow!(
            "--scenario `{name}` is not known; choose one of {}",
            Scenario::NAMES.join(", ")
        )
    })
}

/// The scenario to run: the command line's, else the deployment's, else
/// [`DEFAULT_SCENARIO`].
pub fn scenario_of(cli: Option<&str>, deployment: &Deployment) -> String {
    cli.or(deployment.scenario.as_deref())
        .unwrap_or(DEFAULT_SCENARIO)
        .to_string()
}

/// Where the built-in deployment is named in errors.
const DEFAULT_ORIGIN: &str = "deploy/sim.toml (built in)";

/// The deployment file `config` laid over the built-in `deploy/sim.toml`
/// ([`Deployment::parse_over`]: what the file leaves out, the built-in
/// gives, real-time plans included), or the built-in alone.
pub fn load_deployment(config: Option<&Path>) -> Result<Deployment> {
    match config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading deployment file {}", p.display()))?;
            Ok(Deployment::parse_over(
                DEFAULT_DEPLOYMENT,
                DEFAULT_ORIGIN,
                &text,
                &p.display().to_string(),
            )?)
        }
        None => Ok(Deployment::parse(DEFAULT_DEPLOYMENT, DEFAULT_ORIGIN)?),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn over(text: &str) -> Deployment {
        Deployment::parse_over(DEFAULT_DEPLOYMENT, DEFAULT_ORIGIN, text, "x.toml").unwrap()
    }

    #[test]
    fn a_partial_file_keeps_the_built_in_real_time_plans() {
        let sim = Deployment::parse(DEFAULT_DEPLOYMENT, DEFAULT_ORIGIN).unwrap();
        let d = over("[controller]\nphase_us = 300\n");
        assert_eq!(d.controller.phase_us, 300);
        assert_eq!(d.processes, sim.processes);
        assert!(
            d.plan(Process::Controller).priority > 0 && d.plan(Process::Controller).core.is_some()
        );
        // One key of one plan changes that key alone.
        let d = over("[processes.plant]\ncore = 0\n");
        assert_eq!(d.plan(Process::Plant).core, Some(0));
        assert_eq!(
            d.plan(Process::Plant).priority,
            sim.plan(Process::Plant).priority
        );
        assert_eq!(d.plan(Process::Estimator), sim.plan(Process::Estimator));
    }

    #[test]
    fn a_partial_files_errors_still_name_its_line_and_key() {
        let e = Deployment::parse_over(
            DEFAULT_DEPLOYMENT,
            DEFAULT_ORIGIN,
            "[controller]\nphase_us = 300\nphase = 1\n",
            "x.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("x.toml") && e.contains("line 3") && e.contains("phase"),
            "{e}"
        );
        // A range error of the merged whole names the key and the file.
        let e = Deployment::parse_over(
            DEFAULT_DEPLOYMENT,
            DEFAULT_ORIGIN,
            "period_us = 1\n",
            "x.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("x.toml") && e.contains("period_us"), "{e}");
    }

    /// The shipped files are complete: laid over the built-in they read as
    /// they read alone, but for the plans of processes they leave out.
    #[test]
    fn the_shipped_files_read_the_same_laid_over_the_built_in() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy");
        for f in ["sim.toml", "robot.toml", "px4.toml", "faults-drill.toml"] {
            let text = std::fs::read_to_string(dir.join(f)).unwrap();
            let alone = Deployment::parse(&text, f).unwrap();
            let mut laid =
                Deployment::parse_over(DEFAULT_DEPLOYMENT, DEFAULT_ORIGIN, &text, f).unwrap();
            laid.processes
                .retain(|k, _| alone.processes.contains_key(k));
            assert_eq!(laid, alone, "{f}");
        }
    }
}
