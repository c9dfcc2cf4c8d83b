//! The soak's far sides, attached as users attach them: a Foxglove
//! WebSocket client subscribed to every channel the live view advertises,
//! and a Zenoh client subscribed to the gateway's estimates. Each records
//! the age of what it receives, so that a backlog (a queue that grows
//! somewhere between the set and the client) shows as an age that grows
//! from one sampling window to the next.

use std::net::TcpStream;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result, bail};
use rollo_runtime::histogram::{Latency, Percentiles};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

/// Ages received in the current window (ns histogram) and in all (count).
#[derive(Debug, Default)]
pub(crate) struct Ages {
    window: Latency,
    total: u64,
}

impl Ages {
    /// One message whose age is `age_ns`.
    pub(crate) fn record(&mut self, age_ns: u64) {
        self.window.record_ns(age_ns);
        self.total += 1;
    }

    /// The window's percentiles, and a new window.
    pub(crate) fn take_window(&mut self) -> Percentiles {
        std::mem::take(&mut self.window).summary()
    }

    /// Messages received in all (count).
    pub(crate) fn total(&self) -> u64 {
        self.total
    }
}

/// Shared between a client's thread or callback and the soak's sampling.
pub(crate) type SharedAges = Arc<Mutex<Ages>>;

/// Locks `a`, a poisoned lock being as good as any (the ages are plain data).
pub(crate) fn lock(a: &SharedAges) -> std::sync::MutexGuard<'_, Ages> {
    a.lock().unwrap_or_else(|e| e.into_inner())
}

/// Wall-clock now (ns since the epoch), the Foxglove SDK's log time.
fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// A Foxglove WebSocket client on the live view whose address file is
/// `addr_file` (written once it listens; waited for up to `wait`). It
/// subscribes to every channel advertised and records, per message, the
/// wall time since the server logged it (the Foxglove SDK stamps a message
/// with `SystemTime` when it is logged). The thread ends when the server
/// closes the connection at the set's stop.
pub(crate) fn foxglove(addr_file: &Path, wait: Duration) -> Result<(JoinHandle<()>, SharedAges)> {
    let t0 = Instant::now();
    let addr = loop {
        match std::fs::read_to_string(addr_file) {
            Ok(a) if !a.trim().is_empty() => break a.trim().to_string(),
            _ if t0.elapsed() < wait => std::thread::sleep(Duration::from_millis(100)),
            _ => bail!("the live view wrote no {} in {wait:?}", addr_file.display()),
        }
    };
    let mut req = format!("ws://{addr}").into_client_request()?;
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
    let (ws, _) =
        tungstenite::connect(req).with_context(|| format!("connecting to ws://{addr}"))?;
    let ages = SharedAges::default();
    let a2 = ages.clone();
    let h = std::thread::Builder::new()
        .name("soak-foxglove".into())
        .spawn(move || read_foxglove(ws, &a2))?;
    Ok((h, ages))
}

/// Subscribes to each advertised channel; records each message's age.
fn read_foxglove(mut ws: WebSocket<MaybeTlsStream<TcpStream>>, ages: &SharedAges) {
    let mut next_id = 1u64;
    while let Ok(m) = ws.read() {
        match m {
            Message::Text(t) => {
                let Ok(v) = serde_json::from_str::<serde_json::Value>(&t) else {
                    continue;
                };
                if v["op"] != "advertise" {
                    continue;
                }
                let subs: Vec<serde_json::Value> = v["channels"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|c| c["id"].as_u64())
                    .map(|ch| {
                        next_id += 1;
                        serde_json::json!({"id": next_id - 1, "channelId": ch})
                    })
                    .collect();
                let sub = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                if ws.send(Message::text(sub.to_string())).is_err() {
                    return;
                }
            }
            // Message data: opcode 1, subscription id (u32), log time (u64 ns), payload.
            Message::Binary(b) if b.len() >= 13 && b[0] == 1 => {
                let logged = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
                lock(ages).record(wall_ns().saturating_sub(logged));
            }
            Message::Close(_) => return,
            _ => {}
        }
    }
}

/// A Zenoh client on the gateway's `endpoint`, subscribed to the robot's
/// estimates; it records publish (in the set) → receipt, both on this
/// machine's CLOCK_MONOTONIC. The session must be kept open.
pub(crate) fn zenoh(endpoint: &str) -> Result<(zenoh::Session, SharedAges)> {
    let ages = SharedAges::default();
    let a2 = ages.clone();
    let session = crate::gateway::far_client(endpoint, move |age_ns| lock(&a2).record(age_ns))?;
    Ok((session, ages))
}
