//! The gateway: the set's services over Zenoh, to a ground station, a
//! perception computer or a ROS 2 bridge, by the deployment's `[gateway]`.
//!
//! Shaped like iceoryx2's own Zenoh gateway (an allow-list, a relay per
//! service, discovery by key), so that moving to it once it follows
//! iceoryx2 0.10 stays a swap of this process:
//!
//! - **Out**: every allowed service is taken by the set's one observer tap
//!   ([`rollo_runtime::observe::Tap`]: a subscriber with a 256-sample
//!   buffer, looked at every 10 ms, so the chain never waits on the
//!   gateway), decimated to `out_rate_hz` per publisher (the newest sample
//!   each time), and put on `rollo/{robot}/{topic}` as
//!   the recordings' CDR bytes with the encoding `application/cdr;{type}`.
//!   A sender thread puts them with Zenoh's blocking congestion control,
//!   so a slow or dead link fills the gateway's own bounded queue, whose
//!   overflow is dropped and counted ([`rollo_relay::SendQueue`]).
//! - **In**: pose fixes (`rollo/{robot}/in/sensors/position`), path
//!   commands (`…/in/control/path`) and map files (`…/in/terrain/map`, the
//!   `.rmap` bytes) are decoded, given this computer's header and checked
//!   by the contract ([`rollo_relay::Inbound`]); a map is also checked as a
//!   map, written into the run folder's `maps/` and announced to the
//!   terrain-map server ([`rollo_interfaces::MapUpdate`]). Refusals are
//!   counted. Wrench requests, rotor commands and IMU samples are never
//!   relayed in (the deployment refuses to list them).
//! - **Queries**: `rollo/{robot}/@schema/{type}` answers each type's OMG
//!   IDL, `rollo/{robot}/@topics` the relay's description (JSON), and
//!   `rollo/{robot}/terrain/jet` a [`TerrainQuery`] (CDR) with the
//!   terrain-map server's [`TerrainAnswer`] (CDR).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc;

use anyhow::{Context, Result, anyhow};
use rollo_interfaces::topics;
use rollo_relay::{KeySpace, SendQueue, encoding};
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::counts::GatewayCounts;
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::observe::{Rate, Tap};
use rollo_runtime::process::Process;
use rollo_runtime::service::ProcessContext;
use zenoh::Wait;

mod inbound;
mod maps;
mod session;
mod terrain;

use inbound::{InMessage, inbound_thread};
pub use maps::store_map;
use session::schemas;
pub use session::{description, open_session};
use terrain::terrain_thread;

/// This process of the set.
pub const PROCESS: Process = Process::Gateway;

/// The command line of `rollo-gateway`.
#[derive(Debug, clap::Parser)]
#[command(
    name = "rollo-gateway",
    version,
    about = "The set's Zenoh gateway: relays the deployment's `[gateway]` allow-list."
)]
pub struct Cli {
    /// The run file written by `rollo up` (prefix, deployment, run folder).
    #[arg(long)]
    pub run: PathBuf,
}

/// Entry point of `rollo-gateway`: parse, run, map errors to an exit code.
pub fn main_entry() -> std::process::ExitCode {
    use clap::Parser;
    let cli = Cli::parse();
    rollo_runtime::service::run_service::<GatewayService>(&cli.run)
}

rollo_runtime::service!(
    /// The gateway as a process of the set.
    GatewayService,
    PROCESS,
    run
);

/// How often the sampler looks at the allowed services (ns).
const LOOK_EVERY_NS: u64 = 10_000_000;
/// Messages the send queue holds before it drops (about 1 s at the
/// default rates).
const QUEUE: usize = 512;
/// How long a remote terrain query waits for the terrain-map server (ns).
const TERRAIN_DEADLINE_NS: u64 = 100_000_000;

/// Runs the gateway of `ctx`'s set until termination.
pub fn run(ctx: &ProcessContext) -> Result<()> {
    let cfg = &ctx.cfg;
    let g = cfg.deployment.gateway.clone();
    // Below everything else on its core, as the recorder.
    let _ = rustix::process::setpriority_process(None, 10);
    let keys = KeySpace::new(&g.robot);
    // Zenoh first: bad credentials or endpoints end the gateway before it
    // subscribes to anything of the set.
    let session = open_session(&g, &cfg.out_dir)?;
    let node = &ctx.node;
    let mut tap = Tap::new();
    for t in &g.out {
        tap.subscribe(node, t, Rate::AtMost(g.out_rate_hz))
            .with_context(|| format!("key `gateway.out`: `{t}`"))?;
    }
    eprintln!(
        "rollo-gateway: robot `{}` on {:?}, Zenoh id {}",
        g.robot,
        g.listen,
        session.zid()
    );
    // Out: one publisher per service, fed by the sender thread.
    let mut publishers = Vec::new();
    for (topic, type_name) in tap.topics() {
        publishers.push(
            session
                .declare_publisher(keys.topic(topic))
                .encoding(encoding(type_name))
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait()
                .map_err(|e| anyhow!("declaring the publisher of {topic}: {e}"))?,
        );
    }
    let queue = Arc::new(SendQueue::<(usize, Vec<u8>)>::new(QUEUE));
    let sender = {
        let queue = queue.clone();
        std::thread::spawn(move || {
            let mut errors = 0u64;
            while let Some((i, bytes)) = queue.take() {
                if publishers[i].put(bytes).wait().is_err() {
                    errors += 1;
                }
            }
            errors
        })
    };
    // Discovery: the schemas and the relay's description.
    let schema_list = Arc::new(schemas());
    let out_types: Vec<(&str, &str)> = tap.topics().collect();
    let about = description(&g, &keys, &out_types);
    let schema_keys = keys.clone();
    let _schemas = session
        .declare_queryable(keys.schemas())
        .callback(move |q| {
            for (ty, text) in schema_list.iter() {
                let k = schema_keys.schema(ty);
                let hit = zenoh::key_expr::KeyExpr::new(k.as_str())
                    .map(|ke| ke.intersects(q.key_expr()))
                    .unwrap_or(false);
                if hit {
                    let _ = q
                        .reply(k, text.clone())
                        .encoding("text/plain;omgidl")
                        .wait();
                }
            }
        })
        .wait()
        .map_err(|e| anyhow!("declaring the schema queryable: {e}"))?;
    let topics_key = keys.topics();
    let _about = session
        .declare_queryable(keys.topics())
        .callback(move |q| {
            let _ = q
                .reply(topics_key.clone(), about.clone())
                .encoding("application/json")
                .wait();
        })
        .wait()
        .map_err(|e| anyhow!("declaring the description queryable: {e}"))?;
    // In: each allowed topic's subscriber hands its payloads to the inbound thread.
    let (in_tx, in_rx) = mpsc::channel::<InMessage>();
    let (ready_tx, ready_rx) = mpsc::sync_channel(2);
    let inbound = inbound_thread(
        cfg.prefix.clone(),
        cfg.out_dir.join("maps"),
        in_rx,
        ready_tx.clone(),
    );
    let mut subscribers = Vec::new();
    for t in &g.inbound {
        let topic: &'static str = match t.as_str() {
            x if x == topics::POSITION => topics::POSITION,
            x if x == topics::PATH_COMMAND => topics::PATH_COMMAND,
            _ => topics::MAP_UPDATE,
        };
        let tx = in_tx.clone();
        subscribers.push(
            session
                .declare_subscriber(keys.inbound(t))
                .callback(move |s| {
                    let _ = tx.send((topic, s.payload().to_bytes().into_owned()));
                })
                .wait()
                .map_err(|e| anyhow!("declaring the subscriber of {t}: {e}"))?,
        );
    }
    drop(in_tx);
    // Terrain queries answered by the terrain-map server.
    let (q_tx, q_rx) = mpsc::channel::<zenoh::query::Query>();
    let terrain = terrain_thread(cfg.prefix.clone(), q_rx, ready_tx);
    let _terrain_queryable = if g.terrain_queryable {
        let tx = q_tx.clone();
        Some(
            session
                .declare_queryable(keys.terrain())
                .callback(move |q| {
                    let _ = tx.send(q);
                })
                .wait()
                .map_err(|e| anyhow!("declaring the terrain queryable: {e}"))?,
        )
    } else {
        None
    };
    drop(q_tx);
    for _ in 0..2 {
        ready_rx
            .recv()
            .context("a gateway thread ended before it was ready")??;
    }
    let epoch = ctx.wait_for_start()?;
    let mut clock = FixedRate::new(epoch.max(now_ns()), LOOK_EVERY_NS, 0, 0);
    let mut looks = 0u64;
    while !terminating() {
        let Some(tick) = clock.wait() else { break };
        looks += 1;
        tap.drain::<anyhow::Error>(tick.woke_ns, |o| {
            queue.offer((o.index, o.cdr.to_vec()));
            Ok(())
        })?;
    }
    queue.close();
    let put_errors = sender
        .join()
        .map_err(|_| anyhow!("the sender thread panicked"))?;
    drop(subscribers);
    drop(_terrain_queryable);
    let _ = session.close().wait();
    let inc = inbound
        .join()
        .map_err(|_| anyhow!("the inbound thread panicked"))?;
    let tc = terrain
        .join()
        .map_err(|_| anyhow!("the terrain thread panicked"))?;
    if let Some(e) = &inc.ended_with {
        eprintln!("rollo-gateway: the inbound relay stopped: {e}");
    }
    let mut per_topic = std::collections::BTreeMap::new();
    for (topic, c) in tap.counts() {
        for (k, v) in [
            ("received", c.received),
            ("forwarded", c.delivered),
            ("decimated", c.decimated),
            ("missed", c.missed),
        ] {
            per_topic.insert(format!("out.{topic}.{k}"), v);
        }
    }
    for (topic, i) in [
        (topics::POSITION, &inc.fixes),
        (topics::PATH_COMMAND, &inc.paths),
    ] {
        per_topic.insert(format!("in.{topic}.admitted"), i.admitted);
        per_topic.insert(format!("in.{topic}.undecodable"), i.undecodable);
        for (reason, v) in i.refused.named() {
            if reason != "sequence_gaps" {
                per_topic.insert(format!("in.{topic}.refused.{reason}"), v);
            }
        }
    }
    let mut r = ctx.result();
    r.set_counts(&GatewayCounts {
        looks,
        queue_dropped: queue.dropped(),
        put_errors,
        maps_admitted: inc.maps_admitted,
        maps_refused: inc.maps_refused,
        terrain_answered: tc.answered,
        terrain_undecodable: tc.undecodable,
        terrain_late: tc.late,
        per_topic,
    });
    Ok(ctx.write(r)?)
}
