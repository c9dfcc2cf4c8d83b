//! `cargo bench --bench terrain`: terrain from point clouds.
//!
//! 1. Jet evaluation in process: a map fitted to a 10⁵-point crater cloud
//!    against the analytic crater (the baseline), per query (p50, p99 of
//!    batches of 100).
//! 2. Fit time and peak memory for 10⁵, 10⁶ and 10⁷ points (2 mm noise,
//!    default knots) streamed from LAS files, and 10⁶ from LAZ and from an
//!    in-memory binary PLY (the readers before surveys), each `rollo terrain
//!    fit` its own process so its peak RSS is its own; the time of one pass
//!    over the file (one read) is the baseline.
//! 3. The terrain-map server in the set, 10 s real time, every cycle asking
//!    and waiting (`controller.terrain_query = "exact"`): the answer's compute
//!    time in the server and the round trip through iceoryx2 (query sent →
//!    answer in the controller's hands), map against analytic terrain.
//!
//! `ROLLO_BENCH_TERRAIN_MAX_POINTS` caps the fit sizes (default 1e7);
//! results go to `target/rollo-bench/terrain.json`.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use rollo_cloud::spline::{FitOptions, fit};
use rollo_cloud::{SampleOptions, sample};
use rollo_model::noise::Gaussian;
use rollo_model::terrain::{AnalyticTerrain, Terrain};
use rollo_runtime::histogram::Latency;

const ROLLO: &str = env!("CARGO_BIN_EXE_rollo-bench");
const CRATER_EXTENT: [f64; 4] = [-2.0, 2.0, -2.5, 2.0];

fn cloud(n: f64, noise: f64) -> SampleOptions {
    let area = (CRATER_EXTENT[1] - CRATER_EXTENT[0]) * (CRATER_EXTENT[3] - CRATER_EXTENT[2]);
    SampleOptions {
        spacing: (area / n).sqrt(),
        extent: CRATER_EXTENT,
        noise_std: noise,
        holes: vec![],
        outlier_fraction: 0.0,
        outlier_offset: 0.0,
        duplicate_fraction: 0.0,
        seed: 3,
    }
}

/// Per-query time (ns) of `t.jet` at random points: p50 and p99 over
/// batches of 100 queries.
fn query_times<T: Terrain>(t: &T) -> (f64, f64) {
    let mut rng = Gaussian::new(11, 1.0);
    let pts: Vec<(f64, f64)> = (0..100_000)
        .map(|_| (-1.7 + 3.4 * rng.uniform(), -2.2 + 3.9 * rng.uniform()))
        .collect();
    let mut batches = Vec::with_capacity(1000);
    let mut sink = 0.0;
    for _ in 0..3 {
        for chunk in pts.chunks(100) {
            let t0 = Instant::now();
            for &(x, y) in chunk {
                sink += t.jet(x, y).map_or(0.0, |j| j.hxx);
            }
            batches.push(t0.elapsed().as_nanos() as f64 / chunk.len() as f64);
        }
    }
    std::hint::black_box(sink);
    batches.sort_by(f64::total_cmp);
    let at = |q: f64| batches[((batches.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}

fn run(args: &[&str]) -> String {
    let o = Command::new(ROLLO).args(args).output().expect("run rollo");
    assert!(
        o.status.success(),
        "rollo {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The number after `key` in `text` (e.g. "fit " → "12.3 s").
fn number_after(text: &str, key: &str) -> f64 {
    let i = text
        .find(key)
        .unwrap_or_else(|| panic!("`{key}` in {text}"))
        + key.len();
    text[i..]
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(f64::NAN)
}

fn percentiles(json: &serde_json::Value, key: &str) -> serde_json::Value {
    json[key].clone()
}

fn main() {
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/rollo-bench");
    std::fs::create_dir_all(&out).unwrap();
    let mut report = serde_json::Map::new();

    // 1. In-process jets.
    let crater = AnalyticTerrain::paper_crater();
    let pts = sample(&crater, &cloud(1e5, 0.002)).unwrap();
    let (map, _) = fit(&pts, &FitOptions::default()).unwrap();
    let (m50, m99) = query_times(&map);
    let (a50, a99) = query_times(&crater);
    println!("jet in process (ns per query, p50 / p99 of batches of 100):");
    println!("  fitted map     {m50:8.1} / {m99:8.1}");
    println!(
        "  analytic       {a50:8.1} / {a99:8.1}   (baseline; map / analytic at p50: {:.2})",
        m50 / a50
    );
    report.insert(
        "jet_ns".into(),
        serde_json::json!({"map": {"p50": m50, "p99": m99}, "analytic": {"p50": a50, "p99": a99}}),
    );

    // 2. Fit time and peak memory.
    let max: f64 = std::env::var("ROLLO_BENCH_TERRAIN_MAX_POINTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1e7);
    let dir = tempfile::tempdir().unwrap();
    let mut fits = Vec::new();
    println!("fit (2 mm noise, default knots; each fit its own process):");
    for (n, format) in [
        (1e5, "las"),
        (1e6, "las"),
        (1e6, "laz"),
        (1e6, "ply-binary"),
        (1e7, "las"),
    ]
    .into_iter()
    .filter(|&(n, _)| n <= max)
    {
        let ext = format.trim_end_matches("-binary");
        let c = dir.path().join(format!("c{n}.{ext}"));
        let m = dir.path().join(format!("m{n}.rmap"));
        let o = cloud(n, 0.002);
        let spacing = o.spacing.to_string();
        let extent = format!(
            "--extent={},{},{},{}",
            CRATER_EXTENT[0], CRATER_EXTENT[1], CRATER_EXTENT[2], CRATER_EXTENT[3]
        );
        run(&[
            "terrain",
            "sample",
            "--scenario",
            "paper-angular-velocity",
            "--spacing",
            &spacing,
            &extent,
            "--noise",
            "0.002",
            "--format",
            format,
            "--out",
            c.to_str().unwrap(),
        ]);
        let t0 = Instant::now();
        let text = run(&[
            "terrain",
            "fit",
            c.to_str().unwrap(),
            "--out",
            m.to_str().unwrap(),
        ]);
        let wall = t0.elapsed().as_secs_f64();
        let points = number_after(&text, "rollo terrain fit: ");
        let read = number_after(&text, "read ");
        let fit_s = number_after(&text, ", fit ");
        let rss = number_after(&text, "peak RSS ");
        let cells = text
            .lines()
            .find(|l| l.contains("grid"))
            .unwrap_or_default()
            .trim()
            .to_string();
        println!(
            "  {points:>10.0} points {ext:>4}: read {read:6.2} s, fit {fit_s:7.2} s ({:.0}× the read), peak RSS {rss:7.1} MiB, wall {wall:.1} s; {cells}",
            fit_s / read.max(1e-3)
        );
        fits.push(serde_json::json!({
            "points": points, "format": ext, "read_s": read, "fit_s": fit_s, "peak_rss_mib": rss, "grid": cells,
        }));
    }
    report.insert("fit".into(), serde_json::Value::Array(fits));

    // 3. The server in the set.
    let map_file = dir.path().join("crater.rmap");
    map.save(&map_file).unwrap();
    println!("terrain-map server in the set (10 s real time, a blocking query every cycle):");
    let mut served = serde_json::Map::new();
    for (tag, extra) in [
        ("analytic", None),
        ("map", Some(map_file.to_str().unwrap())),
    ] {
        let run_dir = out.join(format!("terrain-{tag}"));
        let prefix = format!("tb{}{tag}", std::process::id());
        let mut args = vec![
            "up",
            "--scenario",
            "paper-angular-velocity",
            "--duration",
            "10",
            "--set",
            "controller.terrain_query=\"exact\"",
            "--prefix",
            &prefix,
            "--out",
            run_dir.to_str().unwrap(),
        ];
        if let Some(m) = extra {
            args.extend(["--terrain-map", m]);
        }
        run(&args);
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run_dir.join("report.json")).unwrap())
                .unwrap();
        let server: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run_dir.join("terrain-map.json")).unwrap(),
        )
        .unwrap();
        let pairs: Vec<(u64, u64)> =
            serde_json::from_value(server["histograms"]["answer_compute"].clone()).unwrap();
        let compute = Latency::from_pairs(&pairs).summary();
        let rt = percentiles(&r["latency_us"], "terrain_query");
        println!(
            "  {tag:<9} answer compute p50 {:.2} µs p99 {:.2} µs | round trip p50 {:.1} µs p99 {:.1} µs p99.9 {:.1} µs",
            compute.p50_us, compute.p99_us, rt["p50"], rt["p99"], rt["p999"]
        );
        served.insert(
            tag.into(),
            serde_json::json!({"answer_compute_us": compute, "round_trip_us": rt}),
        );
    }
    report.insert("server".into(), serde_json::Value::Object(served));
    let path = out.join("terrain.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap()).unwrap();
    println!("wrote {}", path.display());
}
