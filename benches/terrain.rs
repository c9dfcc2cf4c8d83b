//! `cargo bench -p rollo-bench --bench terrain`: terrain from point clouds.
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
//! 4. Tiled: the 10⁶ and 10⁷ LAS clouds fitted as tiled maps (`--out
//!    x.rtiles`, tiles of 64) on the same knot grid as the whole fits of
//!    section 2, against those whole fits (time, memory, λ); and a 1 km ×
//!    1 km site at 0.1 m cells (10⁸ cells, a 1.7 GB tiled map of the
//!    crater's height field, made by the cubic B-spline quasi-interpolant,
//!    not fitted), served memory-mapped: its jets in process near the robot
//!    (the first touch of each tile and afterwards) against the small
//!    map's, and in the set against the analytic terrain and the small map
//!    (section 3's runs, the same run).
//!
//! `ROLLO_BENCH_TERRAIN_MAX_POINTS` caps the fit sizes (default 1e7; 1e8
//! adds the survey-scale fit: 10⁸ points over 1 km², written to and
//! streamed from a 0.57 GB LAZ file, tiled at 1 m knots, its buckets 3.5 GB
//! of scratch beside it);
//! `ROLLO_BENCH_TERRAIN_SITE_CELLS` the site's cells a side (default
//! 10 000); results go to `target/rollo-bench/terrain.json`.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use rollo_cloud::spline::{FitOptions, fit};
use rollo_cloud::tiles::{TiledHeader, TiledMap, write as write_tiled};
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

/// A tiled map of the crater's height field over n × n cells of `h` (m)
/// centred on the origin, tiles of 64: the cubic B-spline quasi-interpolant
/// c = (1 − δ²ₓ/6)(1 − δ²ᵧ/6) f of the heights at the knots (exact for
/// cubics, O(h⁴) otherwise), every cell with 100 points and no residual.
fn crater_site(crater: &AnalyticTerrain, path: &Path, n: usize, h: f64) -> TiledHeader {
    let header = TiledHeader {
        origin: [0.0; 3],
        crs: None,
        x0: -(n as f64) * h / 2.0,
        y0: -(n as f64) * h / 2.0,
        h,
        nx: n,
        ny: n,
        tile: 64,
        min_points: 6,
        smoothing: 0.0,
        noise_std: 0.0,
    };
    let side = header.tile + 3;
    let (x0, y0) = (header.x0, header.y0);
    // Heights at the knots of a row of coefficients, columns −1 ..= n + 3
    // (coefficient k sits at knot k − 1), kept for two strips of tiles.
    let mut rows: std::collections::BTreeMap<isize, Vec<f64>> = Default::default();
    let mut coef = |i: usize, j: usize| {
        let j = j as isize;
        for l in [j - 1, j, j + 1] {
            if let std::collections::btree_map::Entry::Vacant(e) = rows.entry(l) {
                let y = y0 + (l - 1) as f64 * h;
                e.insert(
                    (-1..=(n as isize + 3))
                        .map(|k| crater.jet(x0 + (k - 1) as f64 * h, y).unwrap().h)
                        .collect(),
                );
                if rows.len() > 2 * side + 4 {
                    rows.pop_first();
                }
            }
        }
        let qx = |l: isize| {
            let (r, k) = (&rows[&l], i + 1);
            r[k] - (r[k - 1] - 2.0 * r[k] + r[k + 1]) / 6.0
        };
        qx(j) - (qx(j - 1) - 2.0 * qx(j) + qx(j + 1)) / 6.0
    };
    write_tiled(path, &header, &mut coef, &mut |_, _| (100, 0.0)).unwrap();
    header
}

/// What one `rollo terrain fit` printed: points, the read and fit times
/// (s), peak RSS (MiB), the wall time around it (s) and its grid line.
struct FitRun {
    points: f64,
    read: f64,
    fit_s: f64,
    rss: f64,
    wall: f64,
    grid: String,
}

/// Runs a fit, the read and fit times after `read_key` and `fit_key`.
fn timed_fit(args: &[&str], read_key: &str, fit_key: &str) -> FitRun {
    let t0 = Instant::now();
    let text = run(args);
    let wall = t0.elapsed().as_secs_f64();
    FitRun {
        points: number_after(&text, "rollo terrain fit: "),
        read: number_after(&text, read_key),
        fit_s: number_after(&text, fit_key),
        rss: number_after(&text, "peak RSS "),
        wall,
        grid: text
            .lines()
            .find(|l| l.contains("grid"))
            .unwrap_or_default()
            .trim()
            .to_string(),
    }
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
        let FitRun {
            points,
            read,
            fit_s,
            rss,
            wall,
            grid: cells,
        } = timed_fit(
            &[
                "terrain",
                "fit",
                c.to_str().unwrap(),
                "--out",
                m.to_str().unwrap(),
            ],
            "read ",
            ", fit ",
        );
        println!(
            "  {points:>10.0} points {ext:>4}: read {read:6.2} s, fit {fit_s:7.2} s ({:.0}× the read), peak RSS {rss:7.1} MiB, wall {wall:.1} s; {cells}",
            fit_s / read.max(1e-3)
        );
        fits.push(serde_json::json!({
            "points": points, "format": ext, "read_s": read, "fit_s": fit_s, "peak_rss_mib": rss, "grid": cells,
        }));
        if ext == "las" && n >= 1e6 {
            // The same cloud, tiled, on the same knot grid.
            let h = number_after(&cells, "cells at ");
            let t = dir.path().join(format!("m{n}.rtiles"));
            let text = run(&[
                "terrain",
                "fit",
                c.to_str().unwrap(),
                "--out",
                t.to_str().unwrap(),
                "--knot-spacing",
                &h.to_string(),
            ]);
            let tiled_s = number_after(&text, "  fit ");
            let rss_t = number_after(&text, "peak RSS ");
            let lambda_w = number_after(&cells, "smoothing λ ");
            let grid_t = text
                .lines()
                .find(|l| l.contains("grid"))
                .unwrap_or_default()
                .trim()
                .to_string();
            let lambda_t = number_after(&grid_t, "smoothing λ ");
            println!(
                "  {points:>10.0} points  tiled: {tiled_s:7.2} s ({:.2}× the whole fit's time), peak RSS {rss_t:7.1} MiB, λ {lambda_t:.3e} (whole {lambda_w:.3e}); {grid_t}",
                tiled_s / fit_s
            );
            fits.push(serde_json::json!({
                "points": points, "format": "las, tiled", "fit_s": tiled_s, "peak_rss_mib": rss_t,
                "whole_fit_s": fit_s, "smoothing": lambda_t, "whole_smoothing": lambda_w, "grid": grid_t,
            }));
        }
    }
    // Survey scale: 10⁸ points over 1 km × 1 km (100 a m², 2 mm noise),
    // streamed from a LAZ file, fitted tiled at 1 m knots (10⁶ cells); the
    // fit's own first pass over the file (extent and count) is the read.
    if max >= 1e8 {
        let c = dir.path().join("c1e8.laz");
        let m = dir.path().join("c1e8.rtiles");
        run(&[
            "terrain",
            "sample",
            "--scenario",
            "paper-angular-velocity",
            "--spacing",
            "0.1",
            "--extent=-500,500,-500,500",
            "--noise",
            "0.002",
            "--format",
            "laz",
            "--out",
            c.to_str().unwrap(),
        ]);
        let FitRun {
            points,
            read,
            fit_s,
            rss,
            wall,
            grid,
        } = timed_fit(
            &[
                "terrain",
                "fit",
                c.to_str().unwrap(),
                "--out",
                m.to_str().unwrap(),
                "--knot-spacing",
                "1",
            ],
            "first pass ",
            "  fit ",
        );
        println!(
            "  {points:>10.0} points  laz, tiled: read {read:6.2} s, fit {fit_s:7.2} s ({:.1}× the read), peak RSS {rss:7.1} MiB, wall {wall:.1} s; {grid}",
            fit_s / read.max(1e-3)
        );
        fits.push(serde_json::json!({
            "points": points, "format": "laz, tiled", "read_s": read, "fit_s": fit_s,
            "peak_rss_mib": rss, "grid": grid,
        }));
        std::fs::remove_file(&c).ok();
    }
    report.insert("fit".into(), serde_json::Value::Array(fits));

    // 4. The 1 km site, served memory-mapped (before 3, so the set serves
    // it too).
    let site_cells: usize = std::env::var("ROLLO_BENCH_TERRAIN_SITE_CELLS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000);
    let site = dir.path().join("site.rtiles");
    let t0 = Instant::now();
    let header = crater_site(&crater, &site, site_cells, 0.1);
    let built = t0.elapsed().as_secs_f64();
    // Cold: the site's pages dropped from the page cache, so the first
    // touch of a tile reads it from the disk.
    let evict = |p: &Path| {
        let f = std::fs::File::open(p).unwrap();
        f.sync_all().unwrap();
        rustix::fs::fadvise(&f, 0, None, rustix::fs::Advice::DontNeed).unwrap();
    };
    evict(&site);
    let tiled = TiledMap::open(&site).unwrap();
    let t0 = Instant::now();
    let mut sink = 0.0;
    for k in 0..100 {
        let a = f64::from(k) * 0.06;
        sink += tiled.jet(1.5 * a.cos(), 1.5 * a.sin()).unwrap().h;
    }
    std::hint::black_box(sink);
    let cold_first = t0.elapsed().as_nanos() as f64 / 100.0;
    let (c50, c99) = query_times(&tiled);
    let (w50, w99) = query_times(&tiled);
    let (s50, s99) = query_times(&map);
    let mut worst = 0f64;
    let mut rng = Gaussian::new(5, 1.0);
    for _ in 0..10_000 {
        let (x, y) = (-1.7 + 3.4 * rng.uniform(), -2.2 + 3.9 * rng.uniform());
        worst = worst.max((tiled.jet(x, y).unwrap().h - crater.jet(x, y).unwrap().h).abs());
    }
    let [ex0, ex1, ey0, ey1] = header.extent();
    println!(
        "site: {} × {} cells at {} m ({:.0} × {:.0} m) in {} × {} tiles of {}, {:.2} GB, made in {built:.1} s; within {worst:.1e} m of the crater",
        header.nx,
        header.ny,
        header.h,
        ex1 - ex0,
        ey1 - ey0,
        header.tiles()[0],
        header.tiles()[1],
        header.tile,
        header.file_bytes() as f64 / 1e9
    );
    println!("  jet in process (ns, p50 / p99 of batches of 100):");
    println!(
        "  site, the first 100 queries from the disk (its pages evicted): {cold_first:.0} ns each"
    );
    println!("  site, first pass  {c50:8.1} / {c99:8.1}");
    println!("  site, afterwards  {w50:8.1} / {w99:8.1}");
    println!(
        "  small map        {s50:8.1} / {s99:8.1}   (baseline, same run; site / small at p99: {:.2})",
        w99 / s99
    );
    report.insert(
        "site".into(),
        serde_json::json!({
            "cells": [header.nx, header.ny], "knot_spacing_m": header.h, "tile": header.tile,
            "file_bytes": header.file_bytes(), "build_s": built, "max_height_error_m": worst,
            "jet_ns": {"cold_first_100_mean": cold_first, "first_pass": {"p50": c50, "p99": c99}, "warm": {"p50": w50, "p99": w99},
                       "small_map": {"p50": s50, "p99": s99}},
        }),
    );
    drop(tiled);
    evict(&site);

    // 3. The server in the set.
    let map_file = dir.path().join("crater.rmap");
    map.save(&map_file).unwrap();
    println!("terrain-map server in the set (10 s real time, a blocking query every cycle):");
    let mut served = serde_json::Map::new();
    for (tag, extra) in [
        ("analytic", None),
        ("map", Some(map_file.to_str().unwrap())),
        ("site", Some(site.to_str().unwrap())),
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
        let tiles = &server["counters"];
        if tag == "site" {
            println!(
                "            tiles brought in {}, let go {}, locked {}, most at once {}",
                tiles["tiles_loaded"],
                tiles["tiles_released"],
                tiles["tiles_locked"],
                tiles["tiles_resident_max"]
            );
        }
        served.insert(
            tag.into(),
            serde_json::json!({"answer_compute_us": compute, "round_trip_us": rt, "counts": tiles}),
        );
    }
    report.insert("server".into(), serde_json::Value::Object(served));
    let path = out.join("terrain.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap()).unwrap();
    println!("wrote {}", path.display());
}
