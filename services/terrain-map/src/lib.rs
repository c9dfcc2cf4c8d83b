//! The terrain-map server: answers [`TerrainQuery`]s with the jet at the
//! point by iceoryx2 request–response, with a status (ok, outside the map,
//! too concave for the sphere, invalid query). It sleeps on the request
//! event and notifies the answer event after each batch, so a waiting client
//! blocks instead of polling.
//!
//! It serves the scenario's analytic terrain or, with `terrain_map.source =
//! "map"`, a map fitted to a point cloud (`rollo terrain fit`), whose answers
//! carry the fit's height uncertainty and say `NO_DATA` where the cloud had
//! too few points.
//!
//! A new map can arrive while it runs (from another computer, through the
//! gateway): a [`MapUpdate`] names a file of the run folder's `maps/`; a
//! loader thread reads and checks it off the answer path ([`load_update`])
//! and the server swaps it in between two answers. A map that fails its
//! checks is refused and counted; the old one stays.

use anyhow::{Context, Result};
use std::sync::Arc;

use rollo_cloud::map::Map;
use rollo_cloud::spline::SplineMap;
use rollo_interfaces::{
    Header, MapUpdate, TerrainAnswer, TerrainQuery, fnv1a64, map_file_name, terrain_status, topics,
};
use rollo_model::geometry::{ContactGeometry, GeometryError};
use rollo_model::terrain::{AnalyticTerrain, Jet, Shifted, Terrain, TerrainError};
use rollo_runtime::clock::now_ns;
use rollo_runtime::config::RunConfig;
use rollo_runtime::config::TerrainMapSource;
use rollo_runtime::counts::TerrainMapCounts;
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::{SetNode, wait_event};
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::process::Process;
use rollo_runtime::rt::LockMode;
use rollo_runtime::service::{ProcessContext, Service};

/// This process of the set.
pub const PROCESS: Process = Process::TerrainMap;

/// The answer to `q` on `terrain` (pure).
pub fn answer<T: Terrain>(terrain: &T, q: &TerrainQuery, margin: f64, seq: u64) -> TerrainAnswer {
    let mut a = TerrainAnswer {
        header: Header::new(seq, 0, q.header.origin_ns),
        query_sequence: q.header.seq,
        x: q.x,
        y: q.y,
        ..TerrainAnswer::default()
    };
    if rollo_interfaces::validate::terrain_query(q).is_err() {
        a.status = terrain_status::INVALID_QUERY;
        return a;
    }
    match terrain.jet(q.x, q.y) {
        Ok(jet) => {
            a.jet = jet.to_array();
            a.height_std_m = terrain.height_std(q.x, q.y);
            match ContactGeometry::new(q.x, q.y, &jet, q.radius, margin) {
                Ok(g) => a.max_curvature = g.max_curvature,
                Err(GeometryError::TooConcave { curvature, .. }) => {
                    a.max_curvature = curvature;
                    a.status = terrain_status::TOO_CONCAVE;
                }
                Err(GeometryError::NonFiniteJet { .. }) => a.status = terrain_status::INVALID_QUERY,
            }
        }
        Err(TerrainError::OutsideDomain { .. }) => a.status = terrain_status::OUTSIDE_MAP,
        Err(TerrainError::NonFinite { .. }) => a.status = terrain_status::INVALID_QUERY,
        Err(TerrainError::NoData { .. }) => a.status = terrain_status::NO_DATA,
    }
    a
}

/// The terrain served: analytic or fitted.
pub enum Served {
    /// The scenario's analytic terrain.
    Analytic(AnalyticTerrain),
    /// A fitted map, whole or tiled, seen from the robot's inertial frame.
    Map(Arc<Shifted<Map>>),
}

/// A map seen from the inertial frame whose origin the deployment puts at
/// `inertial_origin` (the map's source coordinates; `None`: the map's own
/// local origin).
pub fn in_inertial_frame(map: Map, inertial_origin: Option<[f64; 3]>) -> Shifted<Map> {
    let m = map.origin();
    let offset = match inertial_origin {
        None => [0.0; 3],
        Some(o) => [o[0] - m[0], o[1] - m[1], o[2] - m[2]],
    };
    Shifted {
        terrain: map,
        offset,
    }
}

impl Served {
    /// Where the inertial frame has its origin in the served terrain's
    /// source coordinates (m): what every answer carries.
    pub fn frame_origin(&self) -> [f64; 3] {
        match self {
            Served::Analytic(_) => [0.0; 3],
            Served::Map(m) => {
                let (o, d) = (m.terrain.origin(), m.offset);
                [o[0] + d[0], o[1] + d[1], o[2] + d[2]]
            }
        }
    }

    /// What the server serves, in words (its log line and report note).
    pub fn frame(&self) -> String {
        match self {
            Served::Analytic(_) => "the scenario's analytic terrain, in the inertial frame".into(),
            Served::Map(m) => format!(
                "a map in the inertial frame, whose origin is at [{:.3}, {:.3}, {:.3}] m in the \
                 map's frame ({})",
                m.offset[0],
                m.offset[1],
                m.offset[2],
                m.terrain.frame()
            ),
        }
    }
}

impl Terrain for Served {
    fn jet(&self, x: f64, y: f64) -> Result<Jet, TerrainError> {
        match self {
            Served::Analytic(t) => t.jet(x, y),
            Served::Map(m) => m.jet(x, y),
        }
    }

    fn height_std(&self, x: f64, y: f64) -> f64 {
        match self {
            Served::Analytic(t) => t.height_std(x, y),
            Served::Map(m) => m.height_std(x, y),
        }
    }
}

/// The terrain the deployment asks for; a map that cannot be read is an
/// error naming the file and the byte.
pub fn served(cfg: &RunConfig, analytic: &AnalyticTerrain) -> Result<Served> {
    let tm = &cfg.deployment.terrain_map;
    Ok(match (tm.source, &tm.map_file) {
        (TerrainMapSource::Analytic, _) => Served::Analytic(analytic.clone()),
        (TerrainMapSource::Map, Some(path)) => Served::Map(Arc::new(in_inertial_frame(
            Map::open(path).context("key `terrain_map.map_file`")?,
            tm.inertial_origin,
        ))),
        (TerrainMapSource::Map, None) => {
            anyhow::bail!("key `terrain_map.map_file`: needed when `terrain_map.source = \"map\"`")
        }
    })
}

/// The map a [`MapUpdate`] names, read from `maps_dir` and checked: the
/// contract's checks, the size and checksum it gives, and the map file's
/// own checks. Errors name the file.
pub fn load_update(maps_dir: &std::path::Path, m: &MapUpdate) -> Result<SplineMap> {
    rollo_interfaces::validate::map_update(m, now_ns())
        .map_err(|why| anyhow::anyhow!("map update {}: refused ({})", m.generation, why.name()))?;
    let path = maps_dir.join(map_file_name(m.generation));
    let bytes = std::fs::read(&path).with_context(|| format!("reading map {}", path.display()))?;
    if bytes.len() as u64 != m.size_bytes {
        anyhow::bail!(
            "map {}: {} bytes where the update says {}",
            path.display(),
            bytes.len(),
            m.size_bytes
        );
    }
    if fnv1a64(&bytes) != m.checksum {
        anyhow::bail!("map {}: checksum differs from the update's", path.display());
    }
    Ok(SplineMap::from_bytes(&path, &bytes)?)
}

/// A map loaded by the loader thread, waiting to be swapped in.
struct Loaded {
    generation: u64,
    map: Result<SplineMap>,
}

/// The loader thread: waits on map updates (an event, or termination),
/// loads each and hands it over; it never touches the answer path.
fn spawn_loader(
    prefix: String,
    maps_dir: std::path::PathBuf,
    ready: std::sync::mpsc::SyncSender<Result<()>>,
    out: std::sync::mpsc::Sender<Loaded>,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let ports = (|| -> Result<_> {
            let node = SetNode::new(&prefix, "terrain-map-loader")?;
            let sub = node.subscriber::<MapUpdate>(topics::MAP_UPDATE)?;
            let listener = node.listener(topics::MAP_UPDATE)?;
            Ok((node, sub, listener))
        })();
        let (_node, sub, listener) = match ports {
            Ok(p) => {
                let _ = ready.send(Ok(()));
                p
            }
            Err(e) => {
                let _ = ready.send(Err(e));
                return;
            }
        };
        let mut last = 0u64;
        // A restarted server finds the last update in the service's history.
        loop {
            while let Ok(Some(s)) = sub.receive() {
                let m = *s;
                if m.generation <= last {
                    continue;
                }
                last = m.generation;
                let map = load_update(&maps_dir, &m);
                if out
                    .send(Loaded {
                        generation: m.generation,
                        map,
                    })
                    .is_err()
                {
                    return;
                }
            }
            if terminating() {
                return;
            }
            wait_event(&listener);
        }
    })
}

/// What the prefetch thread did with a tiled map's tiles.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TileCounts {
    /// Tiles brought in.
    pub loaded: u64,
    /// Of those, locked in memory (the rest were read page by page).
    pub locked: u64,
    /// Tiles let go.
    pub released: u64,
    /// Tiles refused for a non-finite coefficient (they answer no data:
    /// their jets are non-finite and refused as invalid).
    pub bad: u64,
    /// Most tiles kept at once.
    pub resident_max: u64,
}

impl TileCounts {
    fn record(self, into: &mut TileCounts) {
        into.loaded += self.loaded;
        into.locked += self.locked;
        into.released += self.released;
        into.bad += self.bad;
        into.resident_max = into.resident_max.max(self.resident_max);
    }
}

/// Where the robot is, for the prefetch thread.
#[derive(Default)]
struct Wanted {
    tile: Option<[usize; 2]>,
    stop: bool,
}

/// The prefetch thread of a tiled map: told the tile of each answer when it
/// changes, it brings in the tiles around it and lets go of those left
/// behind ([`NearTiles`](rollo_cloud::tiles::NearTiles)), off the answer
/// path, under the normal scheduler. It sleeps on a condition variable
/// between moves.
struct Prefetch {
    map: Arc<Shifted<Map>>,
    shared: Arc<(std::sync::Mutex<Wanted>, std::sync::Condvar)>,
    last: Option<[usize; 2]>,
    thread: std::thread::JoinHandle<TileCounts>,
}

impl Prefetch {
    /// Starts the thread for a tiled map (`None` for any other terrain).
    fn start(terrain: &Served, radius: usize) -> Option<Self> {
        let Served::Map(map) = terrain else {
            return None;
        };
        let Map::Tiled(tiled) = &map.terrain else {
            return None;
        };
        let shared = Arc::new((
            std::sync::Mutex::new(Wanted::default()),
            std::sync::Condvar::new(),
        ));
        let (m, s) = (Arc::clone(map), Arc::clone(&shared));
        let mut near = rollo_cloud::tiles::NearTiles::new(tiled.tiles(), radius);
        let thread = std::thread::spawn(move || {
            // Started from the answer thread, it would inherit its
            // SCHED_FIFO priority: tiles are brought in under the normal
            // scheduler, below every stage of the chain and the plant.
            if let Err(e) = rollo_runtime::rt::normal_scheduler_for_this_thread() {
                eprintln!("terrain-map: prefetch thread: {e}");
            }
            let Map::Tiled(tiled) = &m.terrain else {
                unreachable!("started for a tiled map")
            };
            let mut counts = TileCounts::default();
            loop {
                let tile = {
                    let (lock, cv) = &*s;
                    let mut w = lock.lock().expect("never poisoned: no panic holds it");
                    while w.tile.is_none() && !w.stop {
                        w = cv.wait(w).expect("never poisoned");
                    }
                    // The last move asked for is made before stopping.
                    match w.tile.take() {
                        Some(t) => t,
                        None => return counts,
                    }
                };
                let (load, release) = near.move_to(tile);
                for t in release {
                    tiled.release_tile(t);
                    counts.released += 1;
                }
                for t in load {
                    counts.loaded += 1;
                    match tiled.load_tile(t) {
                        Ok(rollo_cloud::tiles::Residence::Locked) => counts.locked += 1,
                        Ok(rollo_cloud::tiles::Residence::Touched) => {}
                        Err(e) => {
                            counts.bad += 1;
                            eprintln!("terrain-map: {e}");
                        }
                    }
                }
                counts.resident_max = counts.resident_max.max(near.kept() as u64);
            }
        });
        Some(Self {
            map: Arc::clone(map),
            shared,
            last: None,
            thread,
        })
    }

    /// An answer was at inertial (x, y): tell the thread if its tile changed.
    fn near(&mut self, x: f64, y: f64) {
        let Map::Tiled(tiled) = &self.map.terrain else {
            return;
        };
        let [dx, dy, _] = self.map.offset;
        let Some(t) = tiled.tile_of(x + dx, y + dy) else {
            return;
        };
        if self.last == Some(t) {
            return;
        }
        self.last = Some(t);
        let (lock, cv) = &*self.shared;
        lock.lock().expect("never poisoned").tile = Some(t);
        cv.notify_one();
    }

    /// Stops the thread; what it did.
    fn stop(self) -> TileCounts {
        let (lock, cv) = &*self.shared;
        lock.lock().expect("never poisoned").stop = true;
        cv.notify_one();
        self.thread.join().unwrap_or_default()
    }
}

/// Whether the run's map is a tiled one.
fn tiled(cfg: &RunConfig) -> bool {
    let tm = &cfg.deployment.terrain_map;
    match (tm.source, &tm.map_file) {
        (TerrainMapSource::Map, Some(p)) => rollo_cloud::map::is_tiled(p).unwrap_or(false),
        _ => false,
    }
}

/// The terrain-map server as a process of the set.
pub struct TerrainMapService;

impl Service for TerrainMapService {
    const PROCESS: Process = PROCESS;

    /// A tiled map is mapped, not read: with memory locked it is locked a
    /// page at a time as its tiles are brought in, never whole.
    fn lock_mode(cfg: &RunConfig) -> LockMode {
        if tiled(cfg) {
            LockMode::OnFault
        } else {
            LockMode::Now
        }
    }

    fn run(ctx: ProcessContext) -> Result<(), rollo_runtime::service::RunError> {
        Ok(run(&ctx)?)
    }
}

/// Runs the server until termination.
pub fn run(ctx: &ProcessContext) -> Result<()> {
    let cfg = &ctx.cfg;
    let node = &ctx.node;
    let scenario = cfg.scenario()?;
    let tm = &cfg.deployment.terrain_map;
    let tiled = tiled(cfg);
    let mut terrain = served(cfg, &scenario.terrain)?;
    eprintln!("terrain-map: serving {}", terrain.frame());
    let mut tile_counts = TileCounts::default();
    let mut prefetch = Prefetch::start(&terrain, tm.tile_radius);
    if let Some(p) = prefetch.as_mut() {
        let c = scenario.initial_contact;
        p.near(c.x, c.y);
    }
    let service = node.request_response::<TerrainQuery, TerrainAnswer>(topics::TERRAIN_JET)?;
    let server = service
        .server_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("creating terrain server: {e:?}"))?;
    let requests = node.listener(topics::TERRAIN_REQUEST_EVENT)?;
    let answered = node.notifier(topics::TERRAIN_ANSWER_EVENT)?;
    let log = node.publisher::<TerrainAnswer>(topics::TERRAIN_ANSWERS)?;
    let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
    let (maps_tx, maps_rx) = std::sync::mpsc::channel();
    let loader = spawn_loader(
        cfg.prefix.clone(),
        cfg.out_dir.join("maps"),
        ready_tx,
        maps_tx,
    );
    ready_rx
        .recv()
        .context("the map loader thread ended before it was ready")??;
    let (mut generation, mut maps_loaded, mut maps_refused) = (0u64, 0u64, 0u64);
    let _epoch = ctx.wait_for_start()?;
    let mut seq = 0u64;
    let mut invalid = 0u64;
    let mut refused = rollo_interfaces::validate::Rejections::default();
    let mut compute = Latency::new();
    while !terminating() {
        wait_event(&requests);
        // Between two batches of answers: swap in a map the loader read.
        while let Ok(l) = maps_rx.try_recv() {
            match l.map {
                Ok(m) => {
                    if let Some(p) = prefetch.take() {
                        p.stop().record(&mut tile_counts);
                    }
                    terrain = Served::Map(Arc::new(in_inertial_frame(
                        Map::Whole(m),
                        cfg.deployment.terrain_map.inertial_origin,
                    )));
                    generation = l.generation;
                    maps_loaded += 1;
                    eprintln!("terrain-map: serving map {generation}: {}", terrain.frame());
                }
                Err(e) => {
                    maps_refused += 1;
                    eprintln!("terrain-map: {e:#}");
                }
            }
        }
        let mut any = false;
        while let Some(req) = server.receive().context("receiving terrain query")? {
            let t0 = now_ns();
            seq += 1;
            if let Err(why) = rollo_interfaces::validate::terrain_query(req.payload()) {
                refused.record(why);
            }
            let mut a = answer(&terrain, req.payload(), scenario.concavity_margin, seq);
            if let Some(p) = prefetch.as_mut() {
                p.near(a.x, a.y);
            }
            a.frame_origin = terrain.frame_origin();
            if a.status == terrain_status::INVALID_QUERY {
                invalid += 1;
            }
            a.header.publish_ns = now_ns();
            req.send_copy(a).context("sending terrain answer")?;
            log.send_copy(a).context("logging terrain answer")?;
            compute.record_ns(now_ns() - t0);
            any = true;
        }
        if any {
            answered.notify().context("notifying terrain answer")?;
        }
    }
    // The loader wakes on termination (its wait polls the termination fd).
    let _ = loader.join();
    if let Some(p) = prefetch.take() {
        p.stop().record(&mut tile_counts);
    }
    let mut r = ctx.result();
    r.notes.push(format!("serving {}", terrain.frame()));
    let tiles = |n: u64| tiled.then_some(n);
    r.set_counts(&TerrainMapCounts {
        answers: seq,
        maps_loaded,
        maps_refused,
        map_generation: generation,
        invalid_queries: invalid,
        tiles_loaded: tiles(tile_counts.loaded),
        tiles_locked: tiles(tile_counts.locked),
        tiles_released: tiles(tile_counts.released),
        tiles_bad: tiles(tile_counts.bad),
        tiles_resident_max: tiles(tile_counts.resident_max),
        inputs: refused
            .named()
            .filter(|(reason, _)| *reason != "sequence_gaps")
            .map(|(reason, v)| (format!("input.terrain_query.{reason}"), v))
            .collect(),
    });
    r.histogram("answer_compute", &compute);
    Ok(ctx.write(r)?)
}

#[cfg(test)]
mod tests;
