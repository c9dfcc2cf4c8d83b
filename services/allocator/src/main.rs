//! `rollo-allocator --run RUN.toml`: the allocator process (also `rollo service allocator`).

fn main() -> std::process::ExitCode {
    rollo_runtime::service::service_main::<rollo_allocator::AllocatorService>()
}
