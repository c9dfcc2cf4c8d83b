//! `rollo-ros2 --run run.toml`: the set on ROS 2 (what `rollo up --ros2`
//! starts).

fn main() -> std::process::ExitCode {
    rollo_runtime::service::service_main::<rollo_ros2::Ros2Service>()
}
