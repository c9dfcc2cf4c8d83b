//! `rollo px4 arm|offboard|disarm`: an operator's request to a running
//! set's PX4 driver, and PX4's answer as the driver sees it. The only way
//! anything in rollo asks PX4 to arm.

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use rollo_interfaces::Header;
use rollo_interfaces::px4::{Px4Request, Px4Status, px4_request, topics};
use rollo_px4::msgs::VehicleStatus;
use rollo_runtime::clock::now_ns;
use rollo_runtime::ipc::{SetNode, wait_event_until};

/// What to ask PX4.
#[derive(Debug, Subcommand)]
pub enum Px4Command {
    /// Arm PX4 (`VehicleCommand` 400, param1 1); done when PX4 reports armed.
    Arm(Px4Args),
    /// Switch PX4 to offboard (176, param1 1, param2 6); done when it reports offboard.
    Offboard(Px4Args),
    /// Disarm PX4 (400, param1 0); done when it reports disarmed.
    Disarm(Px4Args),
}

/// Where the driver runs and how long to wait for PX4.
#[derive(Debug, Clone, Args)]
pub struct Px4Args {
    /// The set's iceoryx2 prefix (`rollo up` prints it at start).
    #[arg(long)]
    pub prefix: String,
    /// How long to wait for PX4 to report the change (s).
    #[arg(long, default_value_t = 3.0)]
    pub timeout_s: f64,
}

/// Sends the request and waits for PX4's status to show it done.
pub fn run(cmd: &Px4Command) -> Result<()> {
    let (args, request, name) = match cmd {
        Px4Command::Arm(a) => (a, px4_request::ARM, "arm"),
        Px4Command::Offboard(a) => (a, px4_request::OFFBOARD, "offboard"),
        Px4Command::Disarm(a) => (a, px4_request::DISARM, "disarm"),
    };
    if !(args.timeout_s.is_finite() && args.timeout_s > 0.0 && args.timeout_s <= 60.0) {
        bail!("--timeout-s {}: must be in (0, 60]", args.timeout_s);
    }
    let node = SetNode::new(&args.prefix, "operator")?;
    let status = node.subscriber::<Px4Status>(topics::STATUS)?;
    let status_event = node.listener(topics::STATUS)?;
    let publisher = node.publisher::<Px4Request>(topics::REQUEST)?;
    let notifier = node.notifier(topics::REQUEST)?;
    let drivers = node.port_counts::<Px4Request>(topics::REQUEST)?;
    if drivers.1 == 0 {
        bail!(
            "no PX4 driver on prefix `{}` (start the set with a [px4] deployment)",
            args.prefix
        );
    }
    let id = (now_ns() as u32) | 1;
    let now = now_ns();
    publisher
        .send_copy(Px4Request {
            header: Header::new(1, now, now),
            request,
            request_id: id,
        })
        .map_err(|e| anyhow!("sending the request: {e:?}"))?;
    notifier
        .notify()
        .map_err(|e| anyhow!("notifying the driver: {e:?}"))?;
    let until = now + (args.timeout_s * 1e9) as u64;
    let mut sent = false;
    let mut last = None;
    loop {
        while let Some(s) = status.receive().context("receiving the driver's status")? {
            sent |= s.last_request_id == id;
            last = Some(*s);
        }
        if let Some(s) = last.filter(|_| sent) {
            let done = match request {
                px4_request::ARM => s.arming_state == u32::from(VehicleStatus::ARMING_STATE_ARMED),
                px4_request::DISARM => {
                    s.arming_state == u32::from(VehicleStatus::ARMING_STATE_DISARMED)
                }
                _ => s.nav_state == u32::from(VehicleStatus::NAVIGATION_STATE_OFFBOARD),
            };
            if done {
                println!(
                    "rollo px4 {name}: done (arming_state {}, nav_state {}, heartbeat {})",
                    s.arming_state, s.nav_state, s.heartbeat
                );
                return Ok(());
            }
        }
        if now_ns() >= until {
            break;
        }
        wait_event_until(&status_event, until);
    }
    match last {
        Some(s) if sent => bail!(
            "rollo px4 {name}: sent, but PX4 did not report it within {} s (arming_state {}, nav_state {}, failsafe {}, heartbeat {}; see PX4's own messages)",
            args.timeout_s,
            s.arming_state,
            s.nav_state,
            s.failsafe,
            s.heartbeat
        ),
        _ => bail!(
            "rollo px4 {name}: the driver did not confirm the request within {} s",
            args.timeout_s
        ),
    }
}
