//! Every file a node of rollo's makes for its domain is its user's alone:
//! iceoryx2's node counter (`…global_mgmt`), made readable and writable by
//! everyone, is made owner-only by the node itself, so a tool (`top`,
//! `echo`, `record`) leaves no world-writable file behind either.

use std::os::unix::fs::PermissionsExt;

use rollo_interfaces::{ImuSample, topics};
use rollo_runtime::ipc::{SetNode, leftover_files};

#[test]
fn a_nodes_files_are_owner_only() {
    let prefix = format!("perm{}", std::process::id());
    {
        let node = SetNode::new(&prefix, "permissions").unwrap();
        let _p = node.publisher::<ImuSample>(topics::IMU).unwrap();
        let _s = node.subscriber::<ImuSample>(topics::IMU).unwrap();
        let _l = node.listener(topics::IMU).unwrap();
        let _n = node.notifier(topics::IMU).unwrap();
        let files = leftover_files(&prefix);
        assert!(
            files
                .iter()
                .any(|f| f.to_string_lossy().ends_with(".global_mgmt")),
            "{files:?}"
        );
        for f in &files {
            let meta = std::fs::metadata(f).unwrap();
            if meta.is_file() {
                let mode = meta.permissions().mode() & 0o777;
                assert_eq!(mode & 0o077, 0, "{} is {mode:o}", f.display());
            }
        }
    }
    // The node gone, only the counter stays (iceoryx2 keeps it per domain).
    for f in leftover_files(&prefix) {
        assert!(f.to_string_lossy().ends_with(".global_mgmt"), "{f:?}");
        std::fs::remove_file(f).unwrap();
    }
}
