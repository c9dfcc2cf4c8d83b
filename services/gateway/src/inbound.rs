//! The inbound relay: fixes, paths and maps from the far side, checked by
//! the contract and published into the set.

use std::path::PathBuf;
use std::sync::mpsc;

use anyhow::Result;
use rollo_interfaces::validate::{self as contract};
use rollo_interfaces::{MapUpdate, PathCommand, PositionFix, topics};
use rollo_relay::Inbound;
use rollo_runtime::clock::now_ns;
use rollo_runtime::ipc::SetNode;

use crate::maps::{next_generation, store_map};

/// What the inbound thread counted.
#[derive(Debug, Default)]
pub(crate) struct InCounts {
    pub(crate) fixes: Inbound,
    pub(crate) paths: Inbound,
    pub(crate) maps_admitted: u64,
    pub(crate) maps_refused: u64,
    pub(crate) ended_with: Option<String>,
}

/// An inbound message: its topic and payload.
pub(crate) type InMessage = (&'static str, Vec<u8>);

pub(crate) fn inbound_thread(
    prefix: String,
    maps: PathBuf,
    rx: mpsc::Receiver<InMessage>,
    ready: mpsc::SyncSender<Result<()>>,
) -> std::thread::JoinHandle<InCounts> {
    std::thread::spawn(move || {
        let mut c = InCounts::default();
        let ports = (|| -> Result<_> {
            let node = SetNode::new(&prefix, "gateway-in")?;
            Ok((
                node.publisher::<PositionFix>(topics::POSITION)?,
                node.publisher::<PathCommand>(topics::PATH_COMMAND)?,
                node.publisher::<MapUpdate>(topics::MAP_UPDATE)?,
                node.notifier(topics::MAP_UPDATE)?,
                node,
            ))
        })();
        let (fix_pub, path_pub, map_pub, map_notify, _node) = match ports {
            Ok(p) => {
                let _ = ready.send(Ok(()));
                p
            }
            Err(e) => {
                let _ = ready.send(Err(e));
                return c;
            }
        };
        let mut generation = next_generation(&maps);
        // Ends when the session is closed (the senders are dropped).
        while let Ok((topic, payload)) = rx.recv() {
            let now = now_ns();
            let sent = if topic == topics::POSITION {
                c.fixes
                    .admit::<PositionFix>(&payload, now, |m| &mut m.header, contract::fix)
                    .map(|m| fix_pub.send_copy(m).map(|_| ()))
            } else if topic == topics::PATH_COMMAND {
                c.paths
                    .admit::<PathCommand>(&payload, now, |m| &mut m.header, contract::path_command)
                    .map(|m| path_pub.send_copy(m).map(|_| ()))
            } else {
                match store_map(&maps, generation, &payload) {
                    Ok(u) => {
                        generation += 1;
                        c.maps_admitted += 1;
                        eprintln!(
                            "rollo-gateway: map {} received ({} bytes)",
                            u.generation, u.size_bytes
                        );
                        let r = map_pub.send_copy(u).map(|_| ());
                        let _ = map_notify.notify();
                        Some(r)
                    }
                    Err(e) => {
                        c.maps_refused += 1;
                        eprintln!("rollo-gateway: map refused: {e:#}");
                        None
                    }
                }
            };
            if let Some(Err(e)) = sent {
                c.ended_with = Some(format!("publishing {topic}: {e:?}"));
                break;
            }
        }
        c
    })
}
