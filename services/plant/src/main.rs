//! `rollo-plant --run RUN.toml`: the plant process (also `rollo service plant`).

fn main() -> std::process::ExitCode {
    rollo_runtime::service::service_main::<rollo_plant::PlantService>()
}
