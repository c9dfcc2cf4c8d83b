//! A network namespace of the test's own with only loopback up, for DDS:
//! its discovery multicasts, and no packet may leave the machine.

use std::process::Command;

/// Whether this machine lets us make a network namespace; said loudly when not.
pub fn possible() -> bool {
    let ok = Command::new("unshare")
        .args(["--net", "--", "sh", "-c", "ip link set lo up"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!(
            "\n*** SKIPPED: `unshare --net` is not permitted here; the PX4 driver's DDS tests \
             run only inside a network namespace of their own (no DDS packet may leave the machine) ***\n"
        );
    }
    ok
}

/// `script` (sh) to run in a new network namespace with only loopback up,
/// multicast on and a 224.0.0.0/4 route, so DDS discovery stays inside.
pub fn command(script: &str) -> Command {
    let mut c = Command::new("unshare");
    c.args(["--net", "--", "sh", "-c"]).arg(format!(
        "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && {script}"
    ));
    c
}
