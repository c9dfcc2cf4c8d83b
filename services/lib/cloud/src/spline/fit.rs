//! The fit: the normal equations summed over a stream of points, the
//! penalty, the banded solve, the outlier rounds and the choice of λ.

use std::path::PathBuf;

use super::band::Stencil;
use super::normal::{CellRun, Normal, PatchSlots, Solver, rss};
use super::{
    FitError, FitOptions, FitReport, LAMBDA_MAX, LAMBDA_MIN, LAMBDA_PILOT, MAX_DEFAULT_CELLS,
    NOISELESS_STD, SplineMap, basis_values,
};
use crate::survey::{InMemory, PointStream};

mod prepared;
pub(crate) use prepared::Prepared;

/// The grid of a fit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Grid {
    pub x0: f64,
    pub y0: f64,
    pub h: f64,
    pub nx: usize,
    pub ny: usize,
}

impl Grid {
    pub(super) fn stride(&self) -> usize {
        self.nx + 3
    }
    pub(crate) fn coefficients(&self) -> usize {
        (self.nx + 3) * (self.ny + 3)
    }
    /// Cell, offsets, and the 16 (index, weight) pairs of a point.
    #[inline]
    pub(crate) fn weights(&self, x: f64, y: f64) -> (usize, [(usize, f64); 16]) {
        let u = ((x - self.x0) / self.h).clamp(0.0, self.nx as f64);
        let v = ((y - self.y0) / self.h).clamp(0.0, self.ny as f64);
        // u, v ≥ 0: truncation is the floor.
        let i = (u as usize).min(self.nx - 1);
        let j = (v as usize).min(self.ny - 1);
        let bu = basis_values(u - i as f64);
        let bv = basis_values(v - j as f64);
        let mut out = [(0, 0.0); 16];
        for jy in 0..4 {
            for ix in 0..4 {
                out[jy * 4 + ix] = ((j + jy) * self.stride() + i + ix, bu[ix] * bv[jy]);
            }
        }
        (j * self.nx + i, out)
    }
}

/// The second-difference penalty DᵀD (xx, 2·xy, yy) on the coefficients.
fn penalty(grid: &Grid) -> Stencil {
    let (sx, sy) = (grid.nx + 3, grid.ny + 3);
    let mut p = Stencil::new(sx * sy, sx);
    let idx = |i: usize, j: usize| j * sx + i;
    let add_row = |p: &mut Stencil, row: &[(usize, f64)], scale: f64| {
        for &(a, va) in row {
            for &(b, vb) in row {
                if a <= b {
                    p.add(a, b, scale * va * vb);
                }
            }
        }
    };
    for j in 0..sy {
        for i in 0..sx {
            if i + 2 < sx {
                add_row(
                    &mut p,
                    &[
                        (idx(i, j), 1.0),
                        (idx(i + 1, j), -2.0),
                        (idx(i + 2, j), 1.0),
                    ],
                    1.0,
                );
            }
            if j + 2 < sy {
                add_row(
                    &mut p,
                    &[
                        (idx(i, j), 1.0),
                        (idx(i, j + 1), -2.0),
                        (idx(i, j + 2), 1.0),
                    ],
                    1.0,
                );
            }
            if i + 1 < sx && j + 1 < sy {
                add_row(
                    &mut p,
                    &[
                        (idx(i, j), 1.0),
                        (idx(i + 1, j), -1.0),
                        (idx(i, j + 1), -1.0),
                        (idx(i + 1, j + 1), 1.0),
                    ],
                    2.0,
                );
            }
        }
    }
    p
}

/// Most points whose pilot residuals a fit keeps (9 bytes each).
const RESIDUAL_CACHE_POINTS: usize = 4_000_000;

/// Each point's residual against the round's pilot (m) and whether the
/// round before kept it, in the order of the passes.
struct PointCache {
    residual: Vec<f64>,
    kept: Vec<bool>,
}

/// Which points a round keeps: all, or those within `limit` of a pilot.
enum Keep {
    All,
    Within { pilot: Vec<f64>, limit: f64 },
}

impl Keep {
    #[inline]
    fn keeps(&self, z: f64, w: &[(usize, f64); 16]) -> bool {
        match self {
            Keep::All => true,
            Keep::Within { pilot, limit } => (z - value(pilot, w)).abs() <= *limit,
        }
    }

    /// Whether the pass's `k`-th point is kept: from `kept` (the flags a
    /// fit that cached its residuals keeps, in pass order) when it holds
    /// it, else from the pilot.
    #[inline]
    fn keeps_at(&self, kept: Option<&[bool]>, k: usize, z: f64, w: &[(usize, f64); 16]) -> bool {
        kept.and_then(|v| v.get(k).copied())
            .unwrap_or_else(|| self.keeps(z, w))
    }
}

#[inline]
fn value(c: &[f64], w: &[(usize, f64); 16]) -> f64 {
    w.iter().map(|&(i, v)| c[i] * v).sum()
}

/// A histogram of |r| on a log scale (512 bins an octave, from 2⁻³⁰ m
/// ≈ 1 nm over 40 octaves to 1 km): the median of a pass's residuals to
/// 0.1 %, in constant memory. A bin is the exponent and the top 9 bits of
/// the mantissa (a logarithm per point was 4 % of a fit).
struct AbsHistogram {
    bins: Vec<u64>,
    n: u64,
}

impl AbsHistogram {
    const SUB_BITS: u32 = 9;
    const LOW_EXP: i64 = -30;
    const OCTAVES: i64 = 40;

    fn new() -> Self {
        Self {
            bins: vec![0; (Self::OCTAVES << Self::SUB_BITS) as usize],
            n: 0,
        }
    }

    #[inline]
    fn add(&mut self, r: f64) {
        let bits = r.abs().to_bits();
        let exp = (bits >> 52) as i64 - 1023;
        let sub = ((bits >> (52 - Self::SUB_BITS)) & ((1 << Self::SUB_BITS) - 1)) as i64;
        let k =
            (((exp - Self::LOW_EXP) << Self::SUB_BITS) + sub).clamp(0, self.bins.len() as i64 - 1);
        self.bins[k as usize] += 1;
        self.n += 1;
    }

    /// The median (the centre of its bin; 0 if in the lowest, below 1 nm).
    fn median(&self) -> f64 {
        let half = self.n.div_ceil(2).max(1);
        let mut seen = 0;
        for (k, &c) in self.bins.iter().enumerate() {
            seen += c;
            if seen >= half {
                if k == 0 {
                    return 0.0;
                }
                let exp = (k >> Self::SUB_BITS) as i64 + Self::LOW_EXP;
                let sub = (k & ((1 << Self::SUB_BITS) - 1)) as f64;
                return 2f64.powi(exp as i32)
                    * (1.0 + (sub + 0.5) / f64::from(1 << Self::SUB_BITS));
            }
        }
        0.0
    }
}

/// The points of a stream, in the fit's local frame, inside the extent.
struct Points<'a> {
    src: &'a mut dyn PointStream,
    origin: [f64; 3],
    extent: [f64; 4],
    passes: usize,
}

impl Points<'_> {
    /// One pass: `f(local point)` for every finite point inside the extent.
    fn each(&mut self, f: &mut dyn FnMut([f64; 3])) -> Result<(), FitError> {
        self.passes += 1;
        let [ox, oy, oz] = self.origin;
        let [x0, x1, y0, y1] = self.extent;
        self.src.pass(&mut |batch| {
            for p in batch {
                if p.iter().all(|v| v.is_finite())
                    && p[0] >= x0
                    && p[0] <= x1
                    && p[1] >= y0
                    && p[1] <= y1
                {
                    f([p[0] - ox, p[1] - oy, p[2] - oz]);
                }
            }
        })?;
        Ok(())
    }
}

fn assemble(
    grid: &Grid,
    slots: &PatchSlots,
    pts: &mut Points,
    keep: &Keep,
) -> Result<Normal, FitError> {
    let mut nrm = Normal::new(grid);
    let mut run = CellRun::new();
    pts.each(&mut |p| {
        let (cell, w) = grid.weights(p[0], p[1]);
        if keep.keeps(p[2], &w) {
            if cell != run.cell {
                run.flush(&mut nrm, slots);
                run.cell = cell;
                run.first = w[0].0;
            }
            run.add(p[2], &w);
        }
    })?;
    run.flush(&mut nrm, slots);
    Ok(nrm)
}

/// The largest λ whose fits leave their summed RSS(λ) ≤ `target` (the
/// discrepancy principle, over one fit or several tiles at once, each
/// counting only the points in its `within` cells when given):
/// bisection in ln λ over [λ_min, λ_max], 7 solves each; `c0` are the fits'
/// coefficients at λ_min. (Regula falsi on ln RSS took more: RSS is flat
/// near the crossing.)
pub(crate) fn discrepancy(
    fits: &mut [&mut Prepared],
    target: f64,
    c0: Vec<Vec<f64>>,
    within: Option<&[[[usize; 4]; 2]]>,
) -> Result<(Vec<Vec<f64>>, f64), FitError> {
    let (mut lo, mut hi) = (LAMBDA_MIN.ln(), LAMBDA_MAX.ln());
    let mut best = (c0, LAMBDA_MIN);
    for _ in 0..7 {
        let mid = 0.5 * (lo + hi);
        let mut cs = Vec::with_capacity(fits.len());
        let mut total = 0.0;
        for (k, f) in fits.iter_mut().enumerate() {
            let (c, r) = f.solve(mid.exp())?;
            total += match within {
                Some(own) => f.rss_in(&c, own[k][0], own[k][1])?.0,
                None => r,
            };
            cs.push(c);
        }
        if total <= target {
            lo = mid;
            best = (cs, mid.exp());
        } else {
            hi = mid;
        }
    }
    Ok(best)
}

/// Fits a map to `points` (m; no CRS: see [`fit_stream`] for a survey).
pub fn fit(points: &[[f64; 3]], opts: &FitOptions) -> Result<(SplineMap, FitReport), FitError> {
    let mut src = InMemory {
        points,
        crs: None,
        name: PathBuf::from("points"),
    };
    fit_stream(&mut src, opts)
}

/// Fits a map to the points of a stream, in passes: memory grows with the
/// cells, not the points. The map's frame is local (see
/// [`FitOptions::origin`]); it keeps the stream's CRS.
pub fn fit_stream(
    src: &mut dyn PointStream,
    opts: &FitOptions,
) -> Result<(SplineMap, FitReport), FitError> {
    let plan = plan(src, opts, Some(MAX_DEFAULT_CELLS))?;
    if plan.grid.coefficients() > 4_000_000 {
        return Err(FitError::Setting(format!(
            "{} × {} cells at {} m: too many for one tile; use a larger knot spacing or \
             a tiled map (`rollo terrain fit --tile`)",
            plan.grid.nx, plan.grid.ny, plan.grid.h
        )));
    }
    fit_planned(src, opts, &plan, &Tuning::default())
}

/// What the first pass learned and the grid it chose.
#[derive(Debug, Clone)]
pub(crate) struct Plan {
    pub crs: Option<String>,
    /// Points given, and those with finite coordinates.
    pub given: usize,
    pub finite: usize,
    /// Points inside the extent.
    pub inside: usize,
    /// [x_min, x_max, y_min, y_max] (m, source coordinates).
    pub extent: [f64; 4],
    /// [z_min, z_max] of the finite points (m, source coordinates).
    pub z_range: [f64; 2],
    pub origin: [f64; 3],
    pub grid: Grid,
}

/// Pass 1 (and, with an explicit extent, a count inside it): the extent,
/// the local origin and the grid. The default knot spacing is twice the
/// mean point spacing, and with `max_cells` at most that many cells a side.
pub(crate) fn plan(
    src: &mut dyn PointStream,
    opts: &FitOptions,
    max_cells: Option<usize>,
) -> Result<Plan, FitError> {
    let crs = src.crs().map(str::to_string);
    // Pass 1: how many points, where.
    let crate::survey::Extent {
        given,
        finite,
        bbox,
        z: z_range,
    } = src.extent()?;
    let extent = opts.extent.unwrap_or(bbox);
    let [x_min, x_max, y_min, y_max] = extent;
    let far = extent.iter().any(|v| v.abs() > 1e5);
    let origin = match opts.origin {
        Some(o) if o.iter().all(|v| v.is_finite()) => o,
        Some(o) => return Err(FitError::Setting(format!("origin {o:?} m"))),
        None if (crs.is_some() || far) && x_min.is_finite() && y_min.is_finite() => {
            [x_min.floor(), y_min.floor(), 0.0]
        }
        None => [0.0; 3],
    };
    let mut inside = 0usize;
    if opts.extent.is_some() {
        let mut pts = Points {
            src,
            origin,
            extent,
            passes: 0,
        };
        pts.each(&mut |_| inside += 1)?;
    } else {
        inside = finite;
    }
    if inside < 16 {
        return Err(FitError::TooFewPoints(inside));
    }
    let (wx, wy) = (x_max - x_min, y_max - y_min);
    if !(wx > 0.0 && wy > 0.0) {
        return Err(FitError::Setting(format!(
            "the extent [{x_min}, {x_max}] × [{y_min}, {y_max}] m is empty"
        )));
    }
    let h = match opts.knot_spacing {
        Some(h) if h.is_finite() && h > 0.0 => h,
        Some(h) => return Err(FitError::Setting(format!("knot spacing {h} m"))),
        None => {
            let spacing = (wx * wy / inside as f64).sqrt();
            let cap = max_cells.map_or(0.0, |m| wx.max(wy) / m as f64);
            (2.0 * spacing).max(cap)
        }
    };
    let grid = Grid {
        x0: x_min - origin[0],
        y0: y_min - origin[1],
        h,
        // At least 4 cells a side, so the 25 slots of a row are distinct;
        // a width a whole number of cells but for rounding (a survey's
        // coordinates less its origin) gets that number, not one more.
        nx: ((wx / h - 1e-6).ceil() as usize).max(4),
        ny: ((wy / h - 1e-6).ceil() as usize).max(4),
    };
    Ok(Plan {
        crs,
        given,
        finite,
        inside,
        extent,
        z_range,
        origin,
        grid,
    })
}

/// What a fit may take from outside its own points: a tile of a tiled fit
/// takes the whole map's pilot smoothing and data weight, so every tile
/// penalizes alike.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Tuning {
    /// The pilot fits' λ (default [`LAMBDA_PILOT`], or the given smoothing).
    pub pilot: Option<f64>,
    /// The mean data weight per coefficient w̄ (default this fit's own).
    pub wbar: Option<f64>,
    /// Threads a factorization may use (default the available cores; 1
    /// when fits run side by side, one per core).
    pub factor_threads: Option<usize>,
}

/// The fit on a planned grid (passes 2 and on).
pub(crate) fn fit_planned(
    src: &mut dyn PointStream,
    opts: &FitOptions,
    plan: &Plan,
    tuning: &Tuning,
) -> Result<(SplineMap, FitReport), FitError> {
    let mut p = Prepared::new(src, opts, plan, tuning)?;
    let (lambda, coef, noise) = match opts.smoothing {
        Some(l) if l.is_finite() && l >= 0.0 => {
            let (c, rss) = p.solve(l)?;
            let dof = p.used.saturating_sub(p.data_coefficients).max(1);
            (l, c, (rss / dof as f64).sqrt())
        }
        Some(l) => return Err(FitError::Setting(format!("smoothing {l}"))),
        None => {
            let (c0, rss0) = p.solve(LAMBDA_MIN)?;
            let noise = p.noise_from(rss0);
            if noise < NOISELESS_STD {
                (LAMBDA_MIN, c0, noise)
            } else {
                let target = p.used as f64 * noise * noise;
                let mut fits = [&mut p];
                let (mut cs, lambda) = discrepancy(&mut fits, target, vec![c0], None)?;
                (lambda, cs.pop().expect("one fit"), noise)
            }
        }
    };
    p.finish(coef, lambda, noise)
}

#[cfg(test)]
#[path = "fit_tests.rs"]
mod tests;
