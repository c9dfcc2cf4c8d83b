//! rollo-ros2, built inside the system-test package (the launcher runs it
//! when `ROLLO_ROS2` names it).

fn main() -> std::process::ExitCode {
    rollo_runtime::lifecycle::service_main("ros2", rollo_ros2::run)
}
