//! `rollo-terrain-map --run RUN.toml`: the terrain-map process (also `rollo service terrain-map`).

fn main() -> std::process::ExitCode {
    rollo_runtime::service::service_main::<rollo_terrain_map::TerrainMapService>()
}
