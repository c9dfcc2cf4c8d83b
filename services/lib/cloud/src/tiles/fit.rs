//! The tiled fit: one smoothing spline over a grid of any size, solved tile
//! by tile.
//!
//! **Method** (overlapping domain decomposition). One pass over the stream
//! sorts the points into buckets, one per tile, each holding the points of
//! its tile and of a margin of cells around it (a scratch file, so the
//! memory does not grow with the points; the widest margin the fit may
//! use, so the one pass serves whatever λ is chosen). Each tile is then
//! fitted on the points of its bucket within its margin by the single-tile fit ([`crate::spline`]) on its own
//! stretch of the one knot grid, and keeps the coefficients it owns (its
//! cells' lower-left ones; the last tiles also the 3 past the edge). The
//! whole map is then one coefficient grid, so one C² surface
//! ([`super`]). A smoothing spline's coefficients depend on the data with
//! an influence that decays geometrically with distance, so with a margin
//! of a few cells a tile's own coefficients are those of the whole fit to
//! well below the noise (tested against the single fit).
//!
//! **The same fit everywhere.** Every tile uses the whole map's mean data
//! weight per coefficient w̄ and one λ: the given smoothing, or the
//! discrepancy principle's over up to 9 probe tiles at once (the fullest
//! tile of each ninth of the map, while they hold at most
//! [`PROBE_POINTS`]: their summed RSS against their points times the noise
//! estimated from all of them, each counting only its own cells, where its
//! surface is the whole fit's). Outliers are found per tile, against that
//! tile's pilot.
//!
//! **No data.** A tile whose bucket has fewer than 16 points, or whose fit
//! is singular, gets zero coefficients, and every cell whose surface
//! depends on one of them has no support: it answers "no data".

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::tiling::{Buckets, Codec, Tiling};
use super::{DEFAULT_TILE, MAX_TILE, TiledHeader, write};
use crate::spline::fit::{Grid, Plan, Prepared, Tuning, discrepancy, fit_planned, plan};
use crate::spline::{FitError, FitOptions, basis_values};
use crate::survey::{InMemory, PointStream};

mod tiles;
use tiles::Tiles;

/// Settings of a tiled fit.
#[derive(Debug, Clone, PartialEq)]
pub struct TiledFitOptions {
    /// The fit's settings (the knot spacing is not capped: the default is
    /// twice the mean point spacing however many cells that makes).
    pub fit: FitOptions,
    /// Cells a tile side (default [`DEFAULT_TILE`]).
    pub tile: usize,
    /// Cells of overlap around each tile's own, 4 to the tile; default
    /// automatic: [`DEFAULT_MARGIN`] for the probes, widened to
    /// [`margin_for`] the chosen λ for the tiles, at most
    /// [`MAX_AUTO_MARGIN`] (the points are bucketed for that widest margin,
    /// in one pass).
    pub margin: Option<usize>,
    /// Where the point buckets are written (default the output's folder).
    pub scratch: Option<PathBuf>,
    /// Tiles fitted at once (default the available cores).
    pub threads: Option<usize>,
}

impl Default for TiledFitOptions {
    fn default() -> Self {
        Self {
            fit: FitOptions::default(),
            tile: DEFAULT_TILE,
            margin: None,
            scratch: None,
            threads: None,
        }
    }
}

/// What the tiled fit did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TiledFitReport {
    /// Points given.
    pub points: usize,
    /// Points outside the extent (ignored).
    pub outside: usize,
    /// Points in the fit's cells that no tile kept (outliers).
    pub outliers: usize,
    /// Knot spacing (m).
    pub knot_spacing: f64,
    /// Cells along x and y.
    pub cells: [usize; 2],
    /// Tiles along x and y.
    pub tiles: [usize; 2],
    /// Tiles without enough points (zero coefficients, no data).
    pub empty_tiles: usize,
    /// Relative smoothing λ used.
    pub smoothing: f64,
    /// Noise estimate σ̂ of the probe tile (m).
    pub noise_std: f64,
    /// RMS residual of the points kept (m).
    pub residual_rms: f64,
    /// Cells with at least one point.
    pub cells_with_data: usize,
    /// Cholesky factorizations made, over all tiles.
    pub factorizations: usize,
    /// Conjugate-gradient iterations made on an earlier factor instead of
    /// factoring again, over all tiles.
    pub refinements: usize,
    /// Passes over the source.
    pub passes: usize,
    /// Points written to the buckets (a point near a border goes to each
    /// tile whose margin holds it).
    pub bucketed: usize,
    /// Cells of margin used (an automatic margin grows to
    /// [`margin_for`] the chosen λ, at most the tile and
    /// [`MAX_AUTO_MARGIN`]).
    pub margin: usize,
    /// The margin the chosen λ wants ([`margin_for`]).
    pub margin_wanted: usize,
    /// Wall time (s) of the first pass (extent and count), the bucket
    /// pass, the probes (λ), the other tiles and the writing.
    pub seconds: [f64; 5],
}

/// The whole map's coefficients and cell support, filled tile by tile.
struct Whole {
    coef: Vec<f64>,
    support: Vec<u32>,
    ss: Vec<f32>,
    /// Coefficients of tiles that could not be fitted.
    bad: Vec<bool>,
}

/// One tile's result.
struct TileFit {
    map: crate::spline::SplineMap,
    report: crate::spline::FitReport,
}

/// Most points the probe tiles hold together (they are in memory at once):
/// the fullest tile is always a probe, and others join while there is room.
pub const PROBE_POINTS: usize = 4_000_000;

/// The probe tiles: the fullest tile (at least 16 points) of each of the
/// 3 × 3 parts of the tile grid, fullest first, while they hold at most
/// [`PROBE_POINTS`] together (the first always).
fn probe_tiles(tiling: &Tiling, points: impl Fn(usize) -> usize) -> Vec<usize> {
    let [tx, ty] = tiling.tiles;
    let part = |k: usize, n: usize| (k * n / 3)..((k + 1) * n / 3).max(k * n / 3 + 1).min(n);
    let mut out = Vec::new();
    for b in 0..3 {
        for a in 0..3 {
            let best = part(b, ty)
                .flat_map(|y| part(a, tx).map(move |x| y * tx + x))
                .filter(|&t| points(t) >= 16)
                .max_by_key(|&t| points(t));
            if let Some(t) = best
                && !out.contains(&t)
            {
                out.push(t);
            }
        }
    }
    out.sort_by_key(|&t| std::cmp::Reverse(points(t)));
    let mut total = 0;
    out.retain(|&t| {
        total += points(t);
        total == points(t) || total <= PROBE_POINTS
    });
    out
}

/// Fits a tiled map to the points of a stream and writes it to `out`
/// (`.rtiles`). See the module docs for the method.
pub fn fit_tiled(
    src: &mut dyn PointStream,
    opts: &TiledFitOptions,
    out: &Path,
) -> Result<(TiledHeader, TiledFitReport), FitError> {
    if !(4..=MAX_TILE).contains(&opts.tile) {
        return Err(FitError::Setting(format!(
            "tiles of {} cells: 4 to {MAX_TILE}",
            opts.tile
        )));
    }
    let given = opts.margin;
    if let Some(m) = given
        && !(4..=opts.tile).contains(&m)
    {
        return Err(FitError::Setting(format!(
            "a margin of {m} cells: 4 to the tile's {}",
            opts.tile
        )));
    }
    let t0 = std::time::Instant::now();
    let plan0 = plan(src, &opts.fit, None)?;
    let plan_s = t0.elapsed().as_secs_f64();
    let (header, mut report) = fit_planned_tiles(src, opts, &plan0, out)?;
    report.seconds[0] += plan_s;
    Ok((header, report))
}

/// Cells of margin a smoothing λ needs for a tile's own coefficients to be
/// the whole fit's: the fit's influence decays over about λ^¼ cells (the
/// second-difference penalty against the data weight), so 7 of those
/// lengths leave it below 10⁻³.
pub fn margin_for(lambda: f64) -> usize {
    ((7.0 * lambda.max(0.0).powf(0.25)).ceil() as usize).max(4)
}

/// The margin a tiled fit starts with when none is given.
pub const DEFAULT_MARGIN: usize = 12;

/// The widest margin an automatic margin grows to. A very smooth fit (a
/// flat, noisy site: λ near its largest, 10⁴, would want 70 cells) is
/// left at this: each point would otherwise go to up to 9 tiles, and what
/// the narrower margin changes is the fit's response to the noise beyond
/// it, which so much smoothing has averaged away.
pub const MAX_AUTO_MARGIN: usize = 24;

/// The margin the points are bucketed with: the given one, or the widest
/// an automatic margin may grow to, so that one pass serves whatever λ the
/// probes choose.
fn bucket_margin(opts: &TiledFitOptions) -> usize {
    opts.margin.unwrap_or(MAX_AUTO_MARGIN).min(opts.tile)
}

/// The bucket pass, the probes and the tiles, on the plan of the first pass.
/// The pass over the points: each point into the bucket of every tile of
/// `bucketing` whose stretch holds it, and w̄, the mean over the
/// coefficients of the squared basis weights' sum.
fn bucket_pass(
    src: &mut dyn PointStream,
    plan0: &Plan,
    bucketing: &Tiling,
    scratch: &Path,
) -> Result<(Buckets, f64), FitError> {
    let grid = plan0.grid;
    let [ox, oy, _] = plan0.origin;
    let [x0, x1, y0, y1] = plan0.extent;
    let codec = Codec::new([x0, y0, plan0.z_range[0]], [x1, y1, plan0.z_range[1]]);
    let mut buckets = Buckets::new(scratch, bucketing.count(), codec)?;
    let mut diag = 0.0;
    let mut io_error = None;
    src.pass(&mut |batch| {
        for p in batch {
            if !(p.iter().all(|v| v.is_finite())
                && p[0] >= x0
                && p[0] <= x1
                && p[1] >= y0
                && p[1] <= y1)
            {
                continue;
            }
            let u = ((p[0] - ox - grid.x0) / grid.h).clamp(0.0, grid.nx as f64);
            let v = ((p[1] - oy - grid.y0) / grid.h).clamp(0.0, grid.ny as f64);
            let i = (u.floor() as usize).min(grid.nx - 1);
            let j = (v.floor() as usize).min(grid.ny - 1);
            let sq = |w: [f64; 4]| w.iter().map(|a| a * a).sum::<f64>();
            diag += sq(basis_values(u - i as f64)) * sq(basis_values(v - j as f64));
            for tj in bucketing.along(j, bucketing.tiles[1]) {
                for ti in bucketing.along(i, bucketing.tiles[0]) {
                    if let Err(e) = buckets.push(tj * bucketing.tiles[0] + ti, *p) {
                        io_error.get_or_insert(e);
                    }
                }
            }
        }
    })?;
    if let Some(e) = io_error.take().or_else(|| buckets.finish().err()) {
        return Err(FitError::Setting(format!(
            "writing the point buckets in {}: {e}",
            scratch.display()
        )));
    }
    let wbar = (diag / grid.coefficients() as f64).max(1e-12);
    Ok((buckets, wbar))
}

/// The probe tiles' fits, by tile.
type ProbeFits = Vec<(usize, TileFit)>;

/// A cell whose surface depends on a coefficient of a tile that could not
/// be fitted has no support.
fn drop_unsupported(whole: &mut Whole, grid: Grid) {
    let stride = grid.nx + 3;
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            let depends_on_bad =
                (0..4).any(|b| (0..4).any(|a| whole.bad[(j + b) * stride + i + a]));
            if depends_on_bad {
                whole.support[j * grid.nx + i] = 0;
                whole.ss[j * grid.nx + i] = 0.0;
            }
        }
    }
}

fn fit_planned_tiles(
    src: &mut dyn PointStream,
    opts: &TiledFitOptions,
    plan0: &Plan,
    out: &Path,
) -> Result<(TiledHeader, TiledFitReport), FitError> {
    let grid = plan0.grid;
    let tiling_with = |margin: usize| Tiling {
        grid,
        tile: opts.tile,
        margin,
        tiles: [grid.nx.div_ceil(opts.tile), grid.ny.div_ceil(opts.tile)],
    };
    // Bucketed once with the widest margin; the probes fit with the given
    // or default margin, the tiles with the one their λ needs.
    let bucketing = tiling_with(bucket_margin(opts));
    let probe_margin = opts.margin.unwrap_or(DEFAULT_MARGIN).min(opts.tile);
    let cells = grid.nx * grid.ny;
    if cells > 400_000_000 {
        return Err(FitError::Setting(format!(
            "{} × {} cells at {} m: more than 4·10⁸",
            grid.nx, grid.ny, grid.h
        )));
    }
    let scratch = match &opts.scratch {
        Some(d) => d.clone(),
        None => out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
    };
    let mut clock = std::time::Instant::now();
    let mut lap = || {
        let s = clock.elapsed().as_secs_f64();
        clock = std::time::Instant::now();
        s
    };
    let (buckets, wbar) = bucket_pass(src, plan0, &bucketing, &scratch)?;
    let threads = opts
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, 64);
    // The probes are solved one after another, each factorization on all
    // the cores; the other tiles side by side, one core each.
    let tuning = Tuning {
        pilot: Some(opts.fit.smoothing.unwrap_or(crate::spline::LAMBDA_PILOT)),
        wbar: Some(wbar),
        factor_threads: None,
    };
    let tile_tuning = Tuning {
        factor_threads: (threads > 1).then_some(1),
        ..tuning
    };
    let tiles = Tiles {
        opts,
        plan0,
        buckets: &buckets,
        scratch: &scratch,
        tuning,
        tile_tuning,
    };
    // λ: given, or the discrepancy principle over probe tiles at once: the
    // fullest tile of each ninth of the map (up to 9).
    let bucket_s = lap();
    let probing = tiling_with(probe_margin);
    let probes = probe_tiles(&probing, |t| tiles.buckets.len(t));
    if probes.is_empty() {
        return Err(FitError::TooFewPoints(plan0.inside));
    }
    let (smoothing, noise_std, mut probe_fits) = match opts.fit.smoothing {
        Some(l) => (l, f64::NAN, Vec::new()),
        None => tiles.probe_smoothing(&probing, &probes)?,
    };
    let probe_s = lap();
    // An automatic margin widens to what the chosen λ needs (the probes
    // count their own cells only, so their λ does not depend on it); the
    // probe tiles are then fitted again with it, as the others.
    let margin_wanted = margin_for(smoothing);
    let margin = match opts.margin {
        Some(m) => m.min(opts.tile),
        None => probe_margin.max(margin_wanted.min(bucket_margin(opts))),
    };
    let tiling = tiling_with(margin);
    let whole = Mutex::new(Whole {
        coef: vec![0.0; grid.coefficients()],
        support: vec![0; cells],
        ss: vec![0.0; cells],
        bad: vec![false; grid.coefficients()],
    });
    let keep = |t: usize, f: Option<&TileFit>| {
        let (ti, tj) = (t % tiling.tiles[0], t / tiling.tiles[0]);
        let oi = tiling.owned(ti, tiling.tiles[0], grid.nx);
        let oj = tiling.owned(tj, tiling.tiles[1], grid.ny);
        let s = tiling.extended(t);
        let stride = grid.nx + 3;
        let mut w = whole.lock().expect("no tile panicked holding it");
        for j in oj.clone() {
            for i in oi.clone() {
                match f {
                    Some(f) => {
                        let ls = f.map.nx + 3;
                        w.coef[j * stride + i] = f.map.coef[(j - s.j0) * ls + (i - s.i0)];
                    }
                    None => w.bad[j * stride + i] = true,
                }
                if let Some(f) = f
                    && i < grid.nx
                    && j < grid.ny
                {
                    let lk = (j - s.j0) * f.map.nx + (i - s.i0);
                    w.support[j * grid.nx + i] = f.map.support[lk];
                    w.ss[j * grid.nx + i] = f.map.residual_ss[lk];
                }
            }
        }
    };
    let next = AtomicUsize::new(0);
    let factorizations = AtomicUsize::new(0);
    let refinements = AtomicUsize::new(0);
    let empty = AtomicUsize::new(0);
    for (t, f) in &probe_fits {
        factorizations.fetch_add(f.report.factorizations, Ordering::Relaxed);
        refinements.fetch_add(f.report.refinements, Ordering::Relaxed);
        if margin == probe_margin {
            keep(*t, Some(f));
        }
    }
    if margin != probe_margin {
        probe_fits.clear();
    }
    let first_error: Mutex<Option<FitError>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let t = next.fetch_add(1, Ordering::Relaxed);
                    if t >= tiling.count() {
                        return;
                    }
                    if probe_fits.iter().any(|(p, _)| *p == t) {
                        continue;
                    }
                    match tiles.fit(&tiling, t, smoothing) {
                        Ok(f) => {
                            if let Some(f) = &f {
                                factorizations
                                    .fetch_add(f.report.factorizations, Ordering::Relaxed);
                                refinements.fetch_add(f.report.refinements, Ordering::Relaxed);
                            } else {
                                empty.fetch_add(1, Ordering::Relaxed);
                            }
                            keep(t, f.as_ref());
                        }
                        Err(e) => {
                            first_error.lock().expect("held briefly").get_or_insert(e);
                            next.store(usize::MAX / 2, Ordering::Relaxed);
                            return;
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().expect("threads ended") {
        return Err(e);
    }
    let tiles_s = lap();
    let mut whole = whole.into_inner().expect("threads ended");
    drop_unsupported(&mut whole, grid);
    let stride = grid.nx + 3;
    let header = TiledHeader {
        origin: plan0.origin,
        crs: plan0.crs.clone(),
        x0: grid.x0,
        y0: grid.y0,
        h: grid.h,
        nx: grid.nx,
        ny: grid.ny,
        tile: opts.tile,
        min_points: opts.fit.min_points,
        smoothing,
        noise_std,
    };
    write(
        out,
        &header,
        &mut |i, j| whole.coef[j * stride + i],
        &mut |i, j| (whole.support[j * grid.nx + i], whole.ss[j * grid.nx + i]),
    )
    .map_err(|e| FitError::Setting(e.to_string()))?;
    let write_s = lap();
    let used: u64 = whole.support.iter().map(|&n| u64::from(n)).sum();
    let total_ss: f64 = whole.ss.iter().map(|&v| f64::from(v)).sum();
    let report = TiledFitReport {
        points: plan0.given,
        outside: plan0.finite - plan0.inside,
        outliers: plan0.inside.saturating_sub(used as usize),
        knot_spacing: grid.h,
        cells: [grid.nx, grid.ny],
        tiles: tiling.tiles,
        empty_tiles: empty.into_inner(),
        smoothing,
        noise_std,
        residual_rms: (total_ss / used.max(1) as f64).sqrt(),
        cells_with_data: whole.support.iter().filter(|&&n| n > 0).count(),
        factorizations: factorizations.into_inner(),
        refinements: refinements.into_inner(),
        passes: 2 + usize::from(opts.fit.extent.is_some()),
        bucketed: buckets.written,
        margin,
        margin_wanted,
        seconds: [0.0, bucket_s, probe_s, tiles_s, write_s],
    };
    Ok((header, report))
}

#[cfg(test)]
#[path = "fit_tests.rs"]
mod tests;
