//! `rollo-controller --run RUN.toml`: the controller process (also `rollo service controller`).

fn main() -> std::process::ExitCode {
    rollo_runtime::lifecycle::service_main(rollo_controller::PROCESS.name(), rollo_controller::run)
}
