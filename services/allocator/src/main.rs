//! `rollo-allocator --run RUN.toml`: the allocator process (also `rollo service allocator`).

fn main() -> std::process::ExitCode {
    rollo_runtime::lifecycle::service_main("allocator", rollo_allocator::run)
}
