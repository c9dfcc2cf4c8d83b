//! rollo-ros2, built inside the system-test package (the launcher runs it
//! when `ROLLO_ROS2` names it).

fn main() -> std::process::ExitCode {
    rollo_runtime::service::service_main::<rollo_ros2::Ros2Service>()
}
