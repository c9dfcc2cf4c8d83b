//! `rollo terrain`: sample a cloud from an analytic terrain, fit a map to a
//! cloud, query a map, check a map against an analytic terrain.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use rollo_cloud::map::Map;
use rollo_cloud::read::{CloudFormat, read_cloud, write_cloud};
use rollo_cloud::spline::{FitOptions, fit, fit_stream};
use rollo_cloud::survey;
use rollo_cloud::tiles::{self, TiledFitOptions, fit_tiled};
use rollo_cloud::{CheckReport, SampleOptions, check, sample};
use rollo_model::simulation::{ControlMode, Scenario};
use rollo_model::terrain::{AnalyticTerrain, Terrain};
use rollo_runtime::scenario::ScenarioConfig;

/// `rollo terrain` subcommands.
#[derive(Debug, Subcommand)]
pub enum TerrainCommand {
    /// Write a cloud sampled from a scenario's analytic terrain.
    Sample(SampleArgs),
    /// Fit a map to a cloud (PLY, PCD, XYZ/CSV) or a survey (LAS, LAZ,
    /// GeoTIFF) and save it (.rmap, or a tiled .rtiles for a large site).
    Fit(FitArgs),
    /// Print the jet of a map at a point, and the frame it answers in.
    Query {
        /// The map (.rmap or .rtiles).
        map: PathBuf,
        /// x (m, the map's local frame; the source's coordinates with
        /// `--source-coordinates`).
        #[arg(allow_negative_numbers = true)]
        x: f64,
        /// y (m, likewise).
        #[arg(allow_negative_numbers = true)]
        y: f64,
        /// x and y are in the source's coordinates (e.g. UTM), not the
        /// map's local frame.
        #[arg(long)]
        source_coordinates: bool,
    },
    /// Compare a map with a scenario's analytic terrain on held-out points.
    Check(CheckArgs),
}

/// The terrain of a scenario, with parameter overrides.
#[derive(Debug, Args)]
pub struct TerrainSource {
    /// Scenario whose terrain to use (paper-angular-velocity: the crater,
    /// paper-trajectory: the bowl).
    #[arg(long, default_value = "paper-trajectory")]
    pub scenario: String,
    /// Override a scenario parameter, e.g. `--param terrain.kind=\"plane\"`.
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
}

/// Arguments of `rollo terrain sample`.
#[derive(Debug, Args)]
pub struct SampleArgs {
    /// The terrain.
    #[command(flatten)]
    pub source: TerrainSource,
    /// Mean point spacing (m).
    #[arg(long, default_value_t = 0.05)]
    pub spacing: f64,
    /// x_min,x_max,y_min,y_max (m), as `--extent=-2,2,-2.5,2`; default the
    /// scenario's path, 1 m around.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub extent: Option<Vec<f64>>,
    /// Height noise, one standard deviation (m).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Number of holes (no points), at random places.
    #[arg(long, default_value_t = 0)]
    pub holes: usize,
    /// Hole radius (m).
    #[arg(long, default_value_t = 0.3)]
    pub hole_radius: f64,
    /// Fraction of points made outliers.
    #[arg(long, default_value_t = 0.0)]
    pub outliers: f64,
    /// Height offset of an outlier (m).
    #[arg(long, default_value_t = 0.5)]
    pub outlier_offset: f64,
    /// Fraction of points written twice.
    #[arg(long, default_value_t = 0.0)]
    pub duplicates: f64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// ply, ply-binary, pcd, pcd-binary, xyz, las or laz.
    #[arg(long, default_value = "ply-binary")]
    pub format: String,
    /// las/laz: survey coordinates of the terrain's origin, added to every
    /// point, as `--shift=500000,4100000,1000` (m).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub shift: Option<Vec<f64>>,
    /// las/laz: the EPSG code of the projected CRS to declare.
    #[arg(long)]
    pub epsg: Option<u16>,
    /// las/laz: fraction of extra points off the ground (class 5, high
    /// vegetation, 0.2 to 2 m up); the ground points are class 2.
    #[arg(long, default_value_t = 0.0)]
    pub non_ground: f64,
    /// The cloud file.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `rollo terrain fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// The cloud.
    pub cloud: PathBuf,
    /// The map file to write: `.rmap` (one tile, at most 200 cells a side
    /// by default), or `.rtiles` (tiled, any size).
    #[arg(long)]
    pub out: PathBuf,
    /// Fit a tiled map with tiles of this many cells a side (default 64
    /// when `--out` ends in `.rtiles`).
    #[arg(long)]
    pub tile: Option<usize>,
    /// Tiled fit: cells of overlap around each tile's own (default
    /// automatic: 12, widened to what the chosen smoothing needs).
    #[arg(long)]
    pub margin: Option<usize>,
    /// Knot spacing (m); default twice the mean point spacing (for one
    /// tile, at most 200 cells a side).
    #[arg(long)]
    pub knot_spacing: Option<f64>,
    /// Relative smoothing λ; default chosen from the noise (discrepancy principle).
    #[arg(long)]
    pub smoothing: Option<f64>,
    /// Points needed around a query for it to have data.
    #[arg(long, default_value_t = 6)]
    pub min_points: u32,
    /// x_min,x_max,y_min,y_max (m, the cloud's coordinates), as
    /// `--extent=-2,2,-2.5,2`; default the cloud's bounding box.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub extent: Option<Vec<f64>>,
    /// The map's local origin in the cloud's coordinates, as
    /// `--origin=500000,4100000,1000` (m); default 0, or for a survey (a
    /// CRS, or coordinates past 100 km) the extent's lower corner rounded
    /// down to the metre at height 0.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub origin: Option<Vec<f64>>,
    /// LAS/LAZ classes to fit, as `--classes 2,9`; default the ground
    /// (class 2) when the file is classified, else every point.
    #[arg(long, value_delimiter = ',')]
    pub classes: Option<Vec<u8>>,
}

/// Arguments of `rollo terrain check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The map (.rmap or .rtiles).
    pub map: PathBuf,
    /// The analytic terrain to compare with.
    #[command(flatten)]
    pub source: TerrainSource,
    /// Held-out points.
    #[arg(long, default_value_t = 20_000)]
    pub points: usize,
    /// Margin left out along the map's edges (m).
    #[arg(long, default_value_t = 0.3)]
    pub inset: f64,
    /// Seed of the held-out points.
    #[arg(long, default_value_t = 9)]
    pub seed: u64,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

fn scenario(src: &TerrainSource) -> Result<Scenario> {
    let Some(preset) = Scenario::by_name(&src.scenario) else {
        bail!(
            "--scenario `{}` is not known; choose one of {}",
            src.scenario,
            Scenario::NAMES.join(", ")
        );
    };
    Ok(ScenarioConfig::from_scenario(&preset)
        .with_overrides(None, &src.params)?
        .build(&src.scenario)?)
}

/// The scenario's contact path (a 1 kHz single-process run), 1 m around,
/// rounded out to 0.5 m.
pub fn default_extent(s: &Scenario) -> Result<[f64; 4]> {
    let mut cl = rollo_model::simulation::ClosedLoop::new(
        s,
        ControlMode::ZeroOrderHold { rate_hz: 1000.0 },
    )?;
    let mut e = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    cl.run(s.duration, 0.01, |p| {
        e[0] = e[0].min(p.contact.x);
        e[1] = e[1].max(p.contact.x);
        e[2] = e[2].min(p.contact.y);
        e[3] = e[3].max(p.contact.y);
    })?;
    let down = |v: f64| ((v - 1.0) * 2.0).floor() / 2.0;
    let up = |v: f64| ((v + 1.0) * 2.0).ceil() / 2.0;
    Ok([down(e[0]), up(e[1]), down(e[2]), up(e[3])])
}

fn extent_arg(v: &Option<Vec<f64>>) -> Result<Option<[f64; 4]>> {
    match v.as_deref() {
        None => Ok(None),
        Some([a, b, c, d]) if a < b && c < d => Ok(Some([*a, *b, *c, *d])),
        Some(other) => {
            bail!("--extent wants x_min,x_max,y_min,y_max with min < max, got {other:?}")
        }
    }
}

/// Runs a `rollo terrain` subcommand.
pub fn run(cmd: &TerrainCommand) -> Result<()> {
    match cmd {
        TerrainCommand::Sample(a) => run_sample(a),
        TerrainCommand::Fit(a) => run_fit(a),
        TerrainCommand::Query {
            map,
            x,
            y,
            source_coordinates,
        } => run_query(map, *x, *y, *source_coordinates),
        TerrainCommand::Check(a) => run_check(a),
    }
}

fn run_sample(a: &SampleArgs) -> Result<()> {
    let s = scenario(&a.source)?;
    let survey = matches!(a.format.as_str(), "las" | "laz");
    let format = match CloudFormat::from_name(&a.format) {
        Some(f) => Some(f),
        None if survey => None,
        None => bail!(
            "--format `{}`: choose ply, ply-binary, pcd, pcd-binary, xyz, las or laz",
            a.format
        ),
    };
    if !survey && (a.shift.is_some() || a.epsg.is_some() || a.non_ground != 0.0) {
        bail!("--shift, --epsg and --non-ground are for --format las or laz");
    }
    if !(0.0..=1.0).contains(&a.non_ground) {
        bail!(
            "--non-ground must be a fraction in [0, 1], got {}",
            a.non_ground
        );
    }
    if !(a.spacing.is_finite() && a.spacing > 0.0) {
        bail!(
            "--spacing must be a positive number of metres, got {}",
            a.spacing
        );
    }
    let extent = match extent_arg(&a.extent)? {
        Some(e) => e,
        None => default_extent(&s)?,
    };
    let mut rng = rollo_model::noise::Gaussian::new(a.seed ^ 0x401E, 1.0);
    let holes = (0..a.holes)
        .map(|_| {
            [
                extent[0] + rng.uniform() * (extent[1] - extent[0]),
                extent[2] + rng.uniform() * (extent[3] - extent[2]),
                a.hole_radius,
            ]
        })
        .collect();
    let opts = SampleOptions {
        spacing: a.spacing,
        extent,
        noise_std: a.noise,
        holes,
        outlier_fraction: a.outliers,
        outlier_offset: a.outlier_offset,
        duplicate_fraction: a.duplicates,
        seed: a.seed,
    };
    let mut pts = sample(&s.terrain, &opts)?;
    match format {
        Some(f) => {
            write_cloud(&a.out, &pts, f).with_context(|| format!("writing {}", a.out.display()))?
        }
        None => {
            let shift = match a.shift.as_deref() {
                None => [0.0; 3],
                Some([x, y, z]) if [x, y, z].iter().all(|v| v.is_finite()) => [*x, *y, *z],
                Some(other) => bail!("--shift wants x,y,z in metres, got {other:?}"),
            };
            // Ground points (class 2), then the vegetation above random ones.
            let mut classes = vec![rollo_cloud::survey::GROUND; pts.len()];
            let extra = (a.non_ground * pts.len() as f64).round() as usize;
            let mut rng = rollo_model::noise::Gaussian::new(a.seed ^ 0x7E6E, 1.0);
            for _ in 0..extra {
                let p = pts[(rng.uniform() * pts.len() as f64) as usize % pts.len()];
                pts.push([p[0], p[1], p[2] + 0.2 + 1.8 * rng.uniform()]);
                classes.push(5);
            }
            let w = rollo_cloud::survey::LasWrite {
                shift,
                epsg: a.epsg,
                classes: Some(classes),
            };
            rollo_cloud::survey::write_las(&a.out, &pts, &w)?;
        }
    }
    println!(
        "rollo terrain sample: {} points of {}'s terrain over [{}, {}] × [{}, {}] m, spacing {} m, noise {} m → {}",
        pts.len(),
        a.source.scenario,
        extent[0],
        extent[1],
        extent[2],
        extent[3],
        a.spacing,
        a.noise,
        a.out.display()
    );
    Ok(())
}

fn run_fit(a: &FitArgs) -> Result<()> {
    let t0 = std::time::Instant::now();
    let origin = match a.origin.as_deref() {
        None => None,
        Some([x, y, z]) => Some([*x, *y, *z]),
        Some(other) => bail!("--origin wants x,y,z in metres, got {other:?}"),
    };
    let opts = FitOptions {
        knot_spacing: a.knot_spacing,
        smoothing: a.smoothing,
        min_points: a.min_points,
        extent: extent_arg(&a.extent)?,
        origin,
    };
    let context = || format!("fitting {}", a.cloud.display());
    let tiled = a.tile.is_some() || a.out.extension().is_some_and(|e| e == "rtiles");
    if tiled {
        return run_fit_tiled(a, opts);
    }
    let (map, r, t_read, dropped) = if survey::is_survey(&a.cloud) {
        // Streamed: passes over the file, memory by the map's size.
        let so = survey::SurveyOptions {
            classes: a.classes.clone(),
        };
        let mut src = survey::open(&a.cloud, &so)?;
        let t_read = t0.elapsed().as_secs_f64();
        let (map, r) = fit_stream(src.as_mut(), &opts).with_context(context)?;
        // One more pass for the counts: the read time, the fit's baseline.
        let t_pass = std::time::Instant::now();
        let c = src.pass(&mut |_| {})?;
        let t_read = t_read + t_pass.elapsed().as_secs_f64();
        let dropped = format!(
            "{} of another class, {} withheld, {} nodata",
            c.other_class, c.withheld, c.no_data
        );
        (map, r, t_read, dropped)
    } else {
        if a.classes.is_some() {
            bail!("--classes is for LAS/LAZ files");
        }
        let cloud = read_cloud(&a.cloud)?;
        let t_read = t0.elapsed().as_secs_f64();
        let (map, r) = fit(&cloud.points, &opts).with_context(context)?;
        (map, r, t_read, format!("{} non-finite", cloud.non_finite))
    };
    let t_fit = t0.elapsed().as_secs_f64() - t_read;
    let rss_mib = rollo_runtime::rt::peak_rss_bytes() as f64 / (1024.0 * 1024.0);
    map.save(&a.out)?;
    println!(
        "rollo terrain fit: {} points ({dropped} dropped, {} outside, {} outliers) from {}",
        r.points,
        r.outside,
        r.outliers,
        a.cloud.display()
    );
    println!("  frame {}", map.frame());
    println!(
        "  grid {} × {} cells at {} m ({} with data), smoothing λ {:.3e}, noise σ̂ {:.3e} m, residual rms {:.3e} m",
        r.cells[0],
        r.cells[1],
        r.knot_spacing,
        r.cells_with_data,
        r.smoothing,
        r.noise_std,
        r.residual_rms
    );
    println!(
        "  read {t_read:.3} s, fit {t_fit:.2} s ({} factorizations, {} refinement iterations, {} passes), peak RSS {:.1} MiB → {}",
        r.factorizations,
        r.refinements,
        r.passes,
        rss_mib,
        a.out.display()
    );
    Ok(())
}

/// `rollo terrain fit` to a tiled map.
fn run_fit_tiled(a: &FitArgs, fit: FitOptions) -> Result<()> {
    let t0 = std::time::Instant::now();
    let opts = TiledFitOptions {
        fit,
        tile: a.tile.unwrap_or(tiles::DEFAULT_TILE),
        margin: a.margin,
        ..TiledFitOptions::default()
    };
    let context = || format!("fitting {}", a.cloud.display());
    let (header, r) = if survey::is_survey(&a.cloud) {
        let so = survey::SurveyOptions {
            classes: a.classes.clone(),
        };
        let mut src = survey::open(&a.cloud, &so)?;
        fit_tiled(src.as_mut(), &opts, &a.out).with_context(context)?
    } else {
        if a.classes.is_some() {
            bail!("--classes is for LAS/LAZ files");
        }
        let cloud = read_cloud(&a.cloud)?;
        let mut src = survey::InMemory {
            points: &cloud.points,
            crs: None,
            name: a.cloud.clone(),
        };
        fit_tiled(&mut src, &opts, &a.out).with_context(context)?
    };
    let rss_mib = rollo_runtime::rt::peak_rss_bytes() as f64 / (1024.0 * 1024.0);
    println!(
        "rollo terrain fit: {} points ({} outside, {} outliers) from {}",
        r.points,
        r.outside,
        r.outliers,
        a.cloud.display()
    );
    println!("  frame {}", header.frame());
    println!(
        "  grid {} × {} cells at {} m ({} with data) in {} × {} tiles of {} (margin {}{}, {} empty), smoothing λ {:.3e}, noise σ̂ {:.3e} m, residual rms {:.3e} m",
        r.cells[0],
        r.cells[1],
        r.knot_spacing,
        r.cells_with_data,
        r.tiles[0],
        r.tiles[1],
        header.tile,
        r.margin,
        if r.margin_wanted > r.margin {
            format!(", λ would want {}", r.margin_wanted)
        } else {
            String::new()
        },
        r.empty_tiles,
        r.smoothing,
        r.noise_std,
        r.residual_rms
    );
    let [s1, s2, s3, s4, s5] = r.seconds;
    println!(
        "  phases: first pass {s1:.1} s, buckets {s2:.1} s, probes (λ) {s3:.1} s, tiles {s4:.1} s, writing {s5:.1} s"
    );
    println!(
        "  fit {:.2} s ({} factorizations, {} refinement iterations, {} passes, {} points bucketed), peak RSS {:.1} MiB → {} ({:.1} MiB)",
        t0.elapsed().as_secs_f64(),
        r.factorizations,
        r.refinements,
        r.passes,
        r.bucketed,
        rss_mib,
        a.out.display(),
        header.file_bytes() as f64 / (1024.0 * 1024.0)
    );
    Ok(())
}

fn run_query(path: &Path, x: f64, y: f64, source_coordinates: bool) -> Result<()> {
    let map = Map::open(path)?;
    let o = map.origin();
    let (x, y) = if source_coordinates {
        (x - o[0], y - o[1])
    } else {
        (x, y)
    };
    println!("frame {}", map.frame());
    println!(
        "at ({x:.6}, {y:.6}) m local = ({:.6}, {:.6}) m in the source's coordinates",
        x + o[0],
        y + o[1]
    );
    let j = map.jet(x, y)?;
    println!("h {:.9} m  σ_h {:.3e} m", j.h, map.height_std(x, y));
    println!("h_x {:.9}  h_y {:.9}", j.hx, j.hy);
    println!(
        "h_xx {:.9}  h_xy {:.9}  h_yy {:.9}  (1/m)",
        j.hxx, j.hxy, j.hyy
    );
    println!(
        "h_xxx {:.9}  h_xxy {:.9}  h_xyy {:.9}  h_yyy {:.9}  (1/m²)",
        j.hxxx, j.hxxy, j.hxyy, j.hyyy
    );
    Ok(())
}

/// The check of a map against an analytic terrain (what `rollo terrain check` prints).
pub fn check_map(map: &Map, truth: &AnalyticTerrain, a: &CheckArgs) -> Result<CheckReport> {
    Ok(check(map, truth, map.extent(), a.inset, a.points, a.seed)?)
}

fn run_check(a: &CheckArgs) -> Result<()> {
    let map = Map::open(&a.map)?;
    let s = scenario(&a.source)?;
    let r = check_map(&map, &s.terrain, a)?;
    if a.json {
        let row = |e: &rollo_cloud::ErrorStats| serde_json::json!({"max": e.max, "rms": e.rms});
        println!(
            "{}",
            serde_json::json!({
                "points": r.points, "no_data": r.no_data,
                "height_m": row(&r.height), "gradient": row(&r.gradient),
                "hessian_per_m": row(&r.hessian), "third_per_m2": row(&r.third),
                "mean_height_std_m": r.mean_height_std,
                "knot_spacing_m": map.fit_settings().0, "smoothing": map.fit_settings().1,
                "noise_std_m": map.fit_settings().2,
            })
        );
        return Ok(());
    }
    println!(
        "rollo terrain check: {} against {}'s terrain, {} held-out points ({} without data), {} m in from the edges",
        a.map.display(),
        a.source.scenario,
        r.points,
        r.no_data,
        a.inset
    );
    println!("  quantity                     max          rms");
    for (name, e) in [
        ("height (m)", &r.height),
        ("gradient", &r.gradient),
        ("Hessian (1/m)", &r.hessian),
        ("third derivatives (1/m²)", &r.third),
    ] {
        println!("  {name:<24} {:>10.3e}   {:>10.3e}", e.max, e.rms);
    }
    println!("  the map's own σ_h, mean: {:.3e} m", r.mean_height_std);
    Ok(())
}
