//! `rollo-ros2 --run run.toml`: the set on ROS 2 (what `rollo up --ros2`
//! starts).

fn main() -> std::process::ExitCode {
    rollo_runtime::lifecycle::service_main(rollo_ros2::PROCESS.name(), rollo_ros2::run)
}
