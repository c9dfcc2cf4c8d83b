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

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc;

use anyhow::{Context, Result, anyhow};
use rollo_interfaces::schema::{Message, idl, to_cdr};
use rollo_interfaces::validate::{self as contract};
use rollo_interfaces::{
    ControlReference, Diagnostics, Header, MapUpdate, PathCommand, PositionFix, RotorCommand,
    StateEstimate, TerrainAnswer, TerrainQuery, TrueState, fnv1a64, map_file_name, topics,
};
use rollo_relay::{Inbound, KeySpace, SendQueue, SessionSettings, encoding};
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::config::{GatewayConfig, RunConfig};
use rollo_runtime::counts::GatewayCounts;
use rollo_runtime::ipc::{SetNode, wait_event_until};
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::observe::{Rate, Tap};
use rollo_runtime::process::Process;
use rollo_runtime::results::ServiceResult;
use zenoh::Wait;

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
    let result = RunConfig::load(&cli.run).and_then(|run| {
        rollo_runtime::lifecycle::install_signal_handlers();
        rollo_runtime::lifecycle::follow_launcher();
        self::run(&run)
    });
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rollo-gateway: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// How often the sampler looks at the allowed services (ns).
const LOOK_EVERY_NS: u64 = 10_000_000;
/// Messages the send queue holds before it drops (about 1 s at the
/// default rates).
const QUEUE: usize = 512;
/// How long a remote terrain query waits for the terrain-map server (ns).
const TERRAIN_DEADLINE_NS: u64 = 100_000_000;

/// The Zenoh session of `g`: a router on the listen endpoints (other
/// computers connect to it as clients or peers), connected where told,
/// multicast scouting as told (off by default), user/password
/// authentication when a credentials file is given (checked here first, so
/// that a bad file is named with its line).
pub fn open_session(g: &GatewayConfig, run_dir: &Path) -> Result<zenoh::Session> {
    let dictionary = match &g.credentials_file {
        Some(f) => {
            let text = std::fs::read_to_string(f).with_context(|| {
                format!("key `gateway.credentials_file`: reading {}", f.display())
            })?;
            let users = rollo_relay::parse_credentials(&text, &f.display().to_string())?;
            // Zenoh's own reader takes bare `user:password` lines only: it
            // gets the parsed list, owner-only, in the run folder.
            let clean = run_dir.join("gateway-credentials");
            let body: String = users.iter().map(|(u, p)| format!("{u}:{p}\n")).collect();
            write_private(&clean, body.as_bytes())?;
            Some(clean.display().to_string())
        }
        None => None,
    };
    let settings = SessionSettings {
        mode: "router".into(),
        listen: g.listen.clone(),
        connect: g.connect.clone(),
        multicast_scouting: g.multicast_scouting,
        user: g.user.clone().zip(g.password.clone()),
        dictionary_file: dictionary,
    };
    let json = rollo_relay::zenoh_config(&settings);
    let config = zenoh::Config::from_json5(&json)
        .map_err(|e| anyhow!("the gateway's Zenoh configuration: {e}"))?;
    zenoh::open(config).wait().map_err(|e| {
        anyhow!(
            "opening the Zenoh session (listen {:?}, connect {:?}): {e}",
            g.listen,
            g.connect
        )
    })
}

/// Writes `bytes` to `path`, readable by its owner only.
fn write_private(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let _ = std::fs::remove_file(path);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("writing {}", path.display()))?;
    f.write_all(bytes)
        .with_context(|| format!("writing {}", path.display()))
}

/// The types the gateway answers schemas for: (type name, IDL).
fn schemas() -> Vec<(&'static str, String)> {
    fn s<T: Message>() -> (&'static str, String) {
        (T::TYPE_NAME, idl::<T>())
    }
    vec![
        s::<StateEstimate>(),
        s::<ControlReference>(),
        s::<RotorCommand>(),
        s::<Diagnostics>(),
        s::<TrueState>(),
        s::<PositionFix>(),
        s::<TerrainAnswer>(),
        s::<TerrainQuery>(),
        s::<PathCommand>(),
    ]
}

/// The type name carried on an inbound topic.
fn inbound_type(topic: &str) -> &'static str {
    match topic {
        t if t == topics::POSITION => PositionFix::TYPE_NAME,
        t if t == topics::PATH_COMMAND => PathCommand::TYPE_NAME,
        _ => "rollo.MapFile.v1",
    }
}

/// The relay's description, answered at `rollo/{robot}/@topics`.
pub fn description(g: &GatewayConfig, keys: &KeySpace, out_types: &[(&str, &str)]) -> String {
    let out: Vec<_> = out_types
        .iter()
        .map(|(topic, ty)| {
            serde_json::json!({"topic": topic, "key": keys.topic(topic), "type": ty,
                "encoding": encoding(ty), "schema_key": keys.schema(ty), "rate_hz": g.out_rate_hz})
        })
        .collect();
    let inbound: Vec<_> = g
        .inbound
        .iter()
        .map(|topic| {
            let ty = inbound_type(topic);
            serde_json::json!({"topic": topic, "key": keys.inbound(topic), "type": ty,
                "schema_key": keys.schema(ty)})
        })
        .collect();
    serde_json::json!({
        "robot": g.robot,
        "out": out,
        "in": inbound,
        "terrain": g.terrain_queryable.then(|| serde_json::json!({
            "key": keys.terrain(),
            "query_type": TerrainQuery::TYPE_NAME,
            "answer_type": TerrainAnswer::TYPE_NAME,
        })),
    })
    .to_string()
}

/// What the inbound thread counted.
#[derive(Debug, Default)]
struct InCounts {
    fixes: Inbound,
    paths: Inbound,
    maps_admitted: u64,
    maps_refused: u64,
    ended_with: Option<String>,
}

/// An inbound message: its topic and payload.
type InMessage = (&'static str, Vec<u8>);

/// The next map generation: after every map already in `dir`.
fn next_generation(dir: &Path) -> u64 {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return 1;
    };
    rd.filter_map(|e| {
        let n = e.ok()?.file_name().into_string().ok()?;
        n.strip_prefix("map-")?
            .strip_suffix(".rmap")?
            .parse::<u64>()
            .ok()
    })
    .max()
    .map_or(1, |g| g + 1)
}

/// Checks a map file's bytes, writes them as `maps/map-{generation}.rmap`
/// (written aside and renamed: the server never sees half a file) and
/// returns the update that announces it.
pub fn store_map(maps: &Path, generation: u64, bytes: &[u8]) -> Result<MapUpdate> {
    let name = map_file_name(generation);
    let path = maps.join(&name);
    if bytes.len() as u64 > contract::limits::MAP_BYTES {
        anyhow::bail!(
            "map of {} bytes: larger than the contract's limit",
            bytes.len()
        );
    }
    rollo_cloud::spline::SplineMap::from_bytes(&path, bytes)?;
    std::fs::create_dir_all(maps).with_context(|| format!("creating {}", maps.display()))?;
    let tmp = maps.join(format!("{name}.part"));
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("renaming to {}", path.display()))?;
    let now = now_ns();
    Ok(MapUpdate {
        header: Header::new(generation, now, now),
        generation,
        checksum: fnv1a64(bytes),
        size_bytes: bytes.len() as u64,
    })
}

fn inbound_thread(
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

/// What the terrain thread counted.
#[derive(Debug, Default)]
struct TerrainCounts {
    answered: u64,
    undecodable: u64,
    late: u64,
}

fn terrain_thread(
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

/// Runs the gateway of `cfg`'s set until termination.
pub fn run(cfg: &RunConfig) -> Result<()> {
    let started = now_ns();
    let g = cfg.deployment.gateway.clone();
    let realtime = rollo_runtime::rt::apply(&cfg.deployment.plan(PROCESS));
    // Below everything else on its core, as the recorder.
    let _ = rustix::process::setpriority_process(None, 10);
    let keys = KeySpace::new(&g.robot);
    // Zenoh first: bad credentials or endpoints end the gateway before it
    // opens anything of the set.
    let session = open_session(&g, &cfg.out_dir)?;
    let node = SetNode::new(&cfg.prefix, PROCESS.name())?;
    let mut tap = Tap::new();
    for t in &g.out {
        tap.subscribe(&node, t, Rate::AtMost(g.out_rate_hz))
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
    let epoch = ready_and_wait_for_start(PROCESS.name())?;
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
    let mut r = ServiceResult::new(PROCESS.name(), realtime);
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
    r.write(&cfg.out_dir, started)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_are_checked_then_stored_whole_and_numbered() {
        let dir = tempfile::tempdir().unwrap();
        let maps = dir.path().join("maps");
        assert_eq!(next_generation(&maps), 1);
        let e = store_map(&maps, 1, b"not a map").unwrap_err();
        assert!(format!("{e:#}").contains("map-1.rmap"), "{e:#}");
        assert!(!maps.join("map-1.rmap").exists(), "nothing stored");
        let pts: Vec<[f64; 3]> = (0..400)
            .map(|i| {
                let (x, y) = ((i % 20) as f64 * 0.1, (i / 20) as f64 * 0.1);
                [x, y, 0.1 * x * y]
            })
            .collect();
        let (map, _) = rollo_cloud::spline::fit(
            &pts,
            &rollo_cloud::spline::FitOptions {
                knot_spacing: Some(0.5),
                ..Default::default()
            },
        )
        .unwrap();
        let f = dir.path().join("m.rmap");
        map.save(&f).unwrap();
        let bytes = std::fs::read(&f).unwrap();
        let u = store_map(&maps, 1, &bytes).unwrap();
        assert_eq!(
            (u.generation, u.size_bytes, u.checksum),
            (1, bytes.len() as u64, fnv1a64(&bytes))
        );
        assert_eq!(std::fs::read(maps.join("map-1.rmap")).unwrap(), bytes);
        assert_eq!(next_generation(&maps), 2);
        assert!(!maps.join("map-1.rmap.part").exists());
    }

    #[test]
    fn the_description_names_every_relayed_key_and_its_type() {
        let g = GatewayConfig::default();
        let k = KeySpace::new(&g.robot);
        let d: serde_json::Value = serde_json::from_str(&description(
            &g,
            &k,
            &[("state/estimate", StateEstimate::TYPE_NAME)],
        ))
        .unwrap();
        assert_eq!(d["out"][0]["key"], "rollo/rollo/state/estimate");
        assert_eq!(
            d["out"][0]["schema_key"],
            "rollo/rollo/@schema/rollo.StateEstimate.v2"
        );
        assert_eq!(d["in"][1]["key"], "rollo/rollo/in/control/path");
        assert_eq!(d["terrain"]["key"], "rollo/rollo/terrain/jet");
        assert!(
            schemas()
                .iter()
                .any(|(t, idl)| *t == PathCommand::TYPE_NAME && idl.contains("start_time_s"))
        );
    }
}
