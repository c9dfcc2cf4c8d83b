//! Terrain queries from the far side, answered by the terrain-map server.

use std::sync::mpsc;

use anyhow::{Result, anyhow};
use rollo_interfaces::schema::{Message, to_cdr};
use rollo_interfaces::{Header, TerrainAnswer, TerrainQuery, topics};
use rollo_relay::encoding;
use rollo_runtime::clock::now_ns;
use rollo_runtime::ipc::{SetNode, wait_event_until};
use rollo_runtime::lifecycle::terminating;
use zenoh::Wait;

use crate::TERRAIN_DEADLINE_NS;

/// What the terrain thread counted.
#[derive(Debug, Default)]
pub(crate) struct TerrainCounts {
    pub(crate) answered: u64,
    pub(crate) undecodable: u64,
    pub(crate) late: u64,
}

pub(crate) fn terrain_thread(
    prefix: String,
    rx: mpsc::Receiver<zenoh::query::Query>,
    ready: mpsc::SyncSender<Result<()>>,
) -> std::thread::JoinHandle<TerrainCounts> {
    std::thread::spawn(move || {
        let mut c = TerrainCounts::default();
        let ports = (|| -> Result<_> {
            let node = SetNode::new(&prefix, "gateway-terrain")?;
            let service =
                node.request_response::<TerrainQuery, TerrainAnswer>(topics::TERRAIN_JET)?;
            let client = service
                .client_builder()
                .create()
                .map_err(|e| anyhow!("creating terrain client: {e:?}"))?;
            Ok((
                client,
                node.notifier(topics::TERRAIN_REQUEST_EVENT)?,
                node.listener(topics::TERRAIN_ANSWER_EVENT)?,
                node,
            ))
        })();
        let (client, ask, answered, _node) = match ports {
            Ok(p) => {
                let _ = ready.send(Ok(()));
                p
            }
            Err(e) => {
                let _ = ready.send(Err(e));
                return c;
            }
        };
        let mut seq = 0u64;
        while let Ok(q) = rx.recv() {
            let bytes = q
                .payload()
                .map(|p| p.to_bytes().into_owned())
                .unwrap_or_default();
            let Some(mut tq) = rollo_interfaces::schema::from_cdr::<TerrainQuery>(&bytes) else {
                c.undecodable += 1;
                let _ = q
                    .reply_err(format!(
                        "expected a CDR {} ({} bytes), got {} bytes",
                        TerrainQuery::TYPE_NAME,
                        4 + std::mem::size_of::<TerrainQuery>(),
                        bytes.len()
                    ))
                    .wait();
                continue;
            };
            seq += 1;
            let now = now_ns();
            tq.header = Header::new(seq, now, now);
            let answer = (|| -> Option<TerrainAnswer> {
                let pending = client.send_copy(tq).ok()?;
                ask.notify().ok()?;
                let deadline = now + TERRAIN_DEADLINE_NS;
                loop {
                    if let Ok(Some(r)) = pending.receive() {
                        return Some(*r.payload());
                    }
                    if now_ns() >= deadline || terminating() {
                        return None;
                    }
                    wait_event_until(&answered, deadline);
                }
            })();
            match answer.and_then(|a| to_cdr(&a)) {
                Some(b) => {
                    c.answered += 1;
                    let _ = q
                        .reply(q.key_expr().clone(), b)
                        .encoding(encoding(TerrainAnswer::TYPE_NAME))
                        .wait();
                }
                None => {
                    c.late += 1;
                    let _ = q
                        .reply_err(format!(
                            "the terrain-map server did not answer within {} ms",
                            TERRAIN_DEADLINE_NS / 1_000_000
                        ))
                        .wait();
                }
            }
        }
        c
    })
}
