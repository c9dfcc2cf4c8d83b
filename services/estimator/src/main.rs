//! `rollo-estimator --run RUN.toml`: the estimator process (also `rollo service estimator`).

fn main() -> std::process::ExitCode {
    rollo_runtime::lifecycle::service_main(rollo_estimator::PROCESS.name(), rollo_estimator::run)
}
