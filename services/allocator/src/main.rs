//! `rollo-allocator --run RUN.toml`: the allocator process (also `rollo service allocator`).

fn main() -> std::process::ExitCode {
    rollo_runtime::lifecycle::service_main(rollo_allocator::PROCESS.name(), rollo_allocator::run)
}
