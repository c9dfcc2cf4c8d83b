//! `rollo-terrain-map --run RUN.toml`: the terrain-map process (also `rollo service terrain-map`).

fn main() -> std::process::ExitCode {
    rollo_runtime::lifecycle::service_main(
        rollo_terrain_map::PROCESS.name(),
        rollo_terrain_map::run,
    )
}
