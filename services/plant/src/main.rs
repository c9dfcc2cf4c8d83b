//! `rollo-plant --run RUN.toml`: the plant process (also `rollo service plant`).

fn main() -> std::process::ExitCode {
    rollo_runtime::lifecycle::service_main(rollo_plant::PROCESS.name(), rollo_plant::run)
}
