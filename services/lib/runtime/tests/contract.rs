//! A publisher or subscriber of the wrong message type or version cannot
//! connect to a service of the set: iceoryx2 compares the versioned type
//! name, size and alignment of the payload when a port opens the service.

use iceoryx2::prelude::ZeroCopySend;
use rollo_interfaces::{RotorCommand, topics};
use rollo_runtime::ipc::SetNode;

/// The same bytes under the previous version's name.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("rollo.RotorCommand.v0")]
struct RotorCommandV0 {
    inner: RotorCommand,
}

/// The current name over another layout (a field added without a new version).
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("rollo.RotorCommand.v1")]
struct RotorCommandGrown {
    inner: RotorCommand,
    extra: f64,
}

#[test]
fn a_port_of_another_type_or_version_is_refused() {
    let prefix = format!("rollo-contract-{}", std::process::id());
    {
        let set = SetNode::new(&prefix, "set").expect("node");
        let _rotors = set
            .publisher::<RotorCommand>(topics::ROTORS)
            .expect("the set's publisher");
        let other = SetNode::new(&prefix, "other").expect("node");
        let e = other
            .publisher::<RotorCommandV0>(topics::ROTORS)
            .expect_err("an old version connected");
        assert!(format!("{e:#}").contains("IncompatibleTypes"), "{e:#}");
        let e = other
            .subscriber::<RotorCommandGrown>(topics::ROTORS)
            .expect_err("another layout connected");
        assert!(format!("{e:#}").contains("IncompatibleTypes"), "{e:#}");
        // The right type connects: the refusals above are the types'.
        other
            .subscriber::<RotorCommand>(topics::ROTORS)
            .expect("the right type");
    }
    let left = rollo_runtime::ipc::leftover_files(&prefix);
    for f in &left {
        // Only iceoryx2's node counter, which every node of a domain shares, may stay.
        assert!(f.to_string_lossy().ends_with(".global_mgmt"), "{left:?}");
        std::fs::remove_file(f).expect("remove");
    }
}
