//! Writes `interfaces/ros2/rollo_msgs/` (the ROS 2 package of rollo's own
//! messages) from the `message!` declarations: `cargo run -p
//! rollo-interfaces --example write_rollo_msgs`.

fn main() -> std::io::Result<()> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("ros2/rollo_msgs");
    let msg = root.join("msg");
    if msg.exists() {
        std::fs::remove_dir_all(&msg)?;
    }
    std::fs::create_dir_all(&msg)?;
    for (path, text) in rollo_interfaces::ros_msgs::files() {
        std::fs::write(root.join(&path), text)?;
        println!("wrote {}", root.join(path).display());
    }
    Ok(())
}
