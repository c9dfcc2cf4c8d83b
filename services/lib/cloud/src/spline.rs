//! The smoothing tensor-product cubic B-spline fitted to a cloud.
//!
//! **Surface.** s(x, y) = Σ c_ij B(u − i) B(v − j) on a uniform knot grid of
//! spacing h (u = (x − x₀)/h): C² everywhere — continuous height, gradient and
//! Hessian with its mixed term — and third derivatives defined everywhere
//! (piecewise constant, one-sided on the knot lines). The jet is exact for
//! the fitted surface: the derivatives of the basis, not differences.
//!
//! **Fit.** Penalized least squares (a P-spline, Eilers & Marx):
//! minimize Σ_p w_p (s(x_p, y_p) − z_p)² + λ w̄ (‖D_xx c‖² + 2‖D_xy c‖² +
//! ‖D_yy c‖²), the second differences of the coefficients standing for the
//! thin-plate energy, w̄ the mean data weight per coefficient. The normal
//! equations are banded (half-bandwidth 3(n_x + 3) + 3) and solved by a
//! banded Cholesky factorization. Points are used where they are, never
//! binned.
//!
//! **Robustness.** Pilot fits give residuals; points beyond max(5 σ̂, 5 mm),
//! σ̂ = 1.4826 · median |r|, are outliers and dropped, and the pilot is made
//! again without them (re-admitting the points an outlier had pulled it
//! towards) until the set is stable; then the final fit is made. Duplicates
//! just add weight.
//!
//! **Smoothing.** λ is chosen by the discrepancy principle: the noise is
//! estimated from the least-smoothed fit, σ̂² = RSS/(N − p), and λ raised
//! (bisection in log λ) until RSS(λ) = N σ̂². A cloud without measurable
//! noise (σ̂ < 0.1 mm) keeps the least smoothing.
//!
//! **No data.** A point whose 3 × 3 cells around hold fewer than
//! `min_points` points is "no data" ([`TerrainError::NoData`]).
//!
//! **Uncertainty.** σ_h = √(s² · 16 / n): s² the mean squared residual of
//! the n points in the 3 × 3 cells around, 16 the coefficients one point's
//! surface depends on — the standard error of a local 16-parameter fit.

use std::path::{Path, PathBuf};

use rollo_model::terrain::{Jet, Terrain, TerrainError};

/// The smallest relative smoothing (near interpolation).
pub const LAMBDA_MIN: f64 = 1e-6;
const LAMBDA_MAX: f64 = 1e4;
/// Smoothing of the pilot fit that finds the outliers.
const LAMBDA_PILOT: f64 = 1e-2;
/// Below this noise estimate (m) a cloud is taken as noiseless.
const NOISELESS_STD: f64 = 1e-4;
/// Most cells per axis chosen by default (the banded solve grows as n_x⁴).
pub const MAX_DEFAULT_CELLS: usize = 200;

/// A fitted map: a cubic B-spline surface with its data support.
#[derive(Debug, Clone, PartialEq)]
pub struct SplineMap {
    /// x of the grid's corner (m).
    pub x0: f64,
    /// y of the grid's corner (m).
    pub y0: f64,
    /// Knot spacing (m).
    pub h: f64,
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Coefficients, (nx + 3) × (ny + 3), x fastest (m).
    pub coef: Vec<f64>,
    /// Points per cell used by the fit.
    pub support: Vec<u32>,
    /// Sum of squared residuals per cell (m²).
    pub residual_ss: Vec<f32>,
    /// Points needed in the 3 × 3 cells around a query.
    pub min_points: u32,
    /// Relative smoothing λ used.
    pub smoothing: f64,
    /// Noise estimate σ̂ (m).
    pub noise_std: f64,
}

/// Fit settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Knot spacing (m); default twice the mean point spacing, at most
    /// [`MAX_DEFAULT_CELLS`] cells per axis.
    pub knot_spacing: Option<f64>,
    /// Relative smoothing λ; default the discrepancy principle.
    pub smoothing: Option<f64>,
    /// Points needed in the 3 × 3 cells around a query (default 6).
    pub min_points: u32,
    /// [x_min, x_max, y_min, y_max] (m); default the cloud's bounding box.
    pub extent: Option<[f64; 4]>,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            knot_spacing: None,
            smoothing: None,
            min_points: 6,
            extent: None,
        }
    }
}

/// What the fit did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FitReport {
    /// Points given.
    pub points: usize,
    /// Points outside the extent (ignored).
    pub outside: usize,
    /// Outliers dropped.
    pub outliers: usize,
    /// Knot spacing (m).
    pub knot_spacing: f64,
    /// Cells along x and y.
    pub cells: [usize; 2],
    /// Relative smoothing λ chosen.
    pub smoothing: f64,
    /// Noise estimate σ̂ (m).
    pub noise_std: f64,
    /// RMS residual of the points used (m).
    pub residual_rms: f64,
    /// Cells with at least one point.
    pub cells_with_data: usize,
    /// Cholesky factorizations made.
    pub factorizations: usize,
}

/// Why a fit failed.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// Too few points.
    #[error("{0} points inside the extent: a fit needs at least 16")]
    TooFewPoints(usize),
    /// A setting is out of range.
    #[error("{0}")]
    Setting(String),
    /// The normal equations are not positive definite.
    #[error("the normal equations are singular (no data and no smoothing somewhere?)")]
    Singular,
}

/// The uniform cubic B-spline basis and its derivatives at t ∈ [0, 1].
fn basis(t: f64) -> [[f64; 4]; 4] {
    let (t2, t3) = (t * t, t * t * t);
    let s = 1.0 - t;
    [
        [
            s * s * s / 6.0,
            (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
            (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
            t3 / 6.0,
        ],
        [
            -s * s / 2.0,
            (3.0 * t2 - 4.0 * t) / 2.0,
            (-3.0 * t2 + 2.0 * t + 1.0) / 2.0,
            t2 / 2.0,
        ],
        [s, 3.0 * t - 2.0, -3.0 * t + 1.0, t],
        [-1.0, 3.0, -3.0, 1.0],
    ]
}

impl SplineMap {
    fn stride(&self) -> usize {
        self.nx + 3
    }

    /// The cell of (x, y) and the offsets in it; `None` outside.
    fn locate(&self, x: f64, y: f64) -> Option<(usize, usize, f64, f64)> {
        let u = (x - self.x0) / self.h;
        let v = (y - self.y0) / self.h;
        let eps = 1e-9;
        if !(u >= -eps && v >= -eps && u <= self.nx as f64 + eps && v <= self.ny as f64 + eps) {
            return None;
        }
        let i = (u.floor().max(0.0) as usize).min(self.nx - 1);
        let j = (v.floor().max(0.0) as usize).min(self.ny - 1);
        Some((
            i,
            j,
            (u - i as f64).clamp(0.0, 1.0),
            (v - j as f64).clamp(0.0, 1.0),
        ))
    }

    /// Points and squared residuals in the 3 × 3 cells around cell (i, j).
    fn neighbourhood(&self, i: usize, j: usize) -> (u32, f64) {
        let mut n = 0;
        let mut ss = 0.0;
        for jj in j.saturating_sub(1)..=(j + 1).min(self.ny - 1) {
            for ii in i.saturating_sub(1)..=(i + 1).min(self.nx - 1) {
                n += self.support[jj * self.nx + ii];
                ss += f64::from(self.residual_ss[jj * self.nx + ii]);
            }
        }
        (n, ss)
    }

    /// The extent [x_min, x_max, y_min, y_max] (m).
    pub fn extent(&self) -> [f64; 4] {
        [
            self.x0,
            self.x0 + self.nx as f64 * self.h,
            self.y0,
            self.y0 + self.ny as f64 * self.h,
        ]
    }
}

impl Terrain for SplineMap {
    fn jet(&self, x: f64, y: f64) -> Result<Jet, TerrainError> {
        if !(x.is_finite() && y.is_finite()) {
            return Err(TerrainError::NonFinite { x, y });
        }
        let [x_min, x_max, y_min, y_max] = self.extent();
        let Some((i, j, tu, tv)) = self.locate(x, y) else {
            return Err(TerrainError::OutsideDomain {
                x,
                y,
                x_min,
                x_max,
                y_min,
                y_max,
            });
        };
        let (n, _) = self.neighbourhood(i, j);
        if n < self.min_points {
            return Err(TerrainError::NoData {
                x,
                y,
                points: n,
                needed: self.min_points,
            });
        }
        let bu = basis(tu);
        let bv = basis(tv);
        // d[a][b] = Σ c ∂ᵃ_u ∂ᵇ_v for a + b ≤ 3.
        let mut d = [[0.0; 4]; 4];
        let stride = self.stride();
        for (jy, row) in (0..4).map(|jy| (jy, (j + jy) * stride + i)) {
            let c = &self.coef[row..row + 4];
            let mut along = [0.0; 4];
            for (a, ba) in bu.iter().enumerate() {
                along[a] = c[0] * ba[0] + c[1] * ba[1] + c[2] * ba[2] + c[3] * ba[3];
            }
            for (a, da) in d.iter_mut().enumerate() {
                for (b, dab) in da.iter_mut().enumerate().take(4 - a) {
                    *dab += along[a] * bv[b][jy];
                }
            }
        }
        let (h1, h2, h3) = (1.0 / self.h, 1.0 / (self.h * self.h), 1.0 / self.h.powi(3));
        Ok(Jet {
            h: d[0][0],
            hx: d[1][0] * h1,
            hy: d[0][1] * h1,
            hxx: d[2][0] * h2,
            hxy: d[1][1] * h2,
            hyy: d[0][2] * h2,
            hxxx: d[3][0] * h3,
            hxxy: d[2][1] * h3,
            hxyy: d[1][2] * h3,
            hyyy: d[0][3] * h3,
        })
    }

    fn height_std(&self, x: f64, y: f64) -> f64 {
        let Some((i, j, _, _)) = self.locate(x, y) else {
            return f64::INFINITY;
        };
        let (n, ss) = self.neighbourhood(i, j);
        if n == 0 {
            return f64::INFINITY;
        }
        let n = f64::from(n);
        (ss / n * (16.0 / n).min(1.0)).sqrt()
    }
}

/// A symmetric matrix on the coefficient grid whose entries couple only
/// coefficients at most 3 apart in x and y (a cubic B-spline's normal
/// matrix, and the second-difference penalty): 25 upper-triangle slots per
/// row, offsets (dx, dy) with dy = 0, dx = 0..=3, or dy = 1..=3, dx = −3..=3.
struct Stencil {
    n: usize,
    stride: usize,
    v: Vec<f64>,
}

const SLOTS: usize = 25;

impl Stencil {
    fn new(n: usize, stride: usize) -> Self {
        Self {
            n,
            stride,
            v: vec![0.0; n * SLOTS],
        }
    }

    /// The slot of j relative to i (j ≥ i, within 3 in x and y).
    #[inline]
    fn slot(&self, i: usize, j: usize) -> usize {
        let d = j - i;
        let (dy, r) = ((d + 3) / self.stride, (d + 3) % self.stride);
        if dy == 0 { d } else { 4 + (dy - 1) * 7 + r }
    }

    /// The offset j − i of a slot.
    fn offset(&self, s: usize) -> usize {
        if s < 4 {
            s
        } else {
            let dy = (s - 4) / 7 + 1;
            dy * self.stride + (s - 4) % 7 - 3
        }
    }

    #[inline]
    fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        let s = self.slot(i, j);
        self.v[i * SLOTS + s] += v;
    }

    fn diag(&self, i: usize) -> f64 {
        self.v[i * SLOTS]
    }

    /// y = A x.
    fn mul(&self, x: &[f64]) -> Vec<f64> {
        let offsets: Vec<usize> = (0..SLOTS).map(|s| self.offset(s)).collect();
        let mut y = vec![0.0; self.n];
        for i in 0..self.n {
            let row = &self.v[i * SLOTS..(i + 1) * SLOTS];
            y[i] += row[0] * x[i];
            for (s, &d) in offsets.iter().enumerate().skip(1) {
                if i + d < self.n && row[s] != 0.0 {
                    y[i] += row[s] * x[i + d];
                    y[i + d] += row[s] * x[i];
                }
            }
        }
        y
    }

    /// Solves (self + lambda · pen) c = b by banded Cholesky (right-looking,
    /// rows contiguous, half-bandwidth 3 · stride + 3). `None` if not
    /// positive definite.
    fn solve_with(&self, pen: &Stencil, lambda: f64, b: &[f64]) -> Option<Vec<f64>> {
        let n = self.n;
        let w = 3 * self.stride + 4;
        let mut u = vec![0.0; n * w];
        for i in 0..n {
            for s in 0..SLOTS {
                let d = self.offset(s);
                if i + d < n {
                    u[i * w + d] = self.v[i * SLOTS + s] + lambda * pen.v[i * SLOTS + s];
                }
            }
        }
        for k in 0..n {
            let pivot = u[k * w];
            if pivot.is_nan() || pivot <= 0.0 || !pivot.is_finite() {
                return None;
            }
            let r = pivot.sqrt();
            let top = (n - k).min(w);
            u[k * w] = r;
            for d in 1..top {
                u[k * w + d] /= r;
            }
            let (head, tail) = u.split_at_mut((k + 1) * w);
            let uk = &head[k * w..k * w + top];
            for di in 1..top {
                let f = uk[di];
                if f == 0.0 {
                    continue;
                }
                let i = k + di;
                let row = &mut tail[(i - k - 1) * w..(i - k - 1) * w + (top - di)];
                for (x, &v) in row.iter_mut().zip(&uk[di..top]) {
                    *x -= f * v;
                }
            }
        }
        // Uᵀ y = b, then U c = y.
        let mut y = b.to_vec();
        for k in 0..n {
            y[k] /= u[k * w];
            let top = (n - k).min(w);
            let yk = y[k];
            for d in 1..top {
                y[k + d] -= u[k * w + d] * yk;
            }
        }
        for k in (0..n).rev() {
            let top = (n - k).min(w);
            let mut s = y[k];
            for d in 1..top {
                s -= u[k * w + d] * y[k + d];
            }
            y[k] = s / u[k * w];
        }
        Some(y)
    }
}

/// The grid of a fit.
#[derive(Debug, Clone, Copy)]
struct Grid {
    x0: f64,
    y0: f64,
    h: f64,
    nx: usize,
    ny: usize,
}

impl Grid {
    fn stride(&self) -> usize {
        self.nx + 3
    }
    fn coefficients(&self) -> usize {
        (self.nx + 3) * (self.ny + 3)
    }
    /// Cell, offsets, and the 16 (index, weight) pairs of a point.
    fn weights(&self, x: f64, y: f64) -> (usize, [(usize, f64); 16]) {
        let u = ((x - self.x0) / self.h).clamp(0.0, self.nx as f64);
        let v = ((y - self.y0) / self.h).clamp(0.0, self.ny as f64);
        let i = (u.floor() as usize).min(self.nx - 1);
        let j = (v.floor() as usize).min(self.ny - 1);
        let bu = basis(u - i as f64)[0];
        let bv = basis(v - j as f64)[0];
        let mut out = [(0, 0.0); 16];
        for jy in 0..4 {
            for ix in 0..4 {
                out[jy * 4 + ix] = ((j + jy) * self.stride() + i + ix, bu[ix] * bv[jy]);
            }
        }
        (j * self.nx + i, out)
    }
}

/// Normal equations of the data: G = BᵀB, b = Bᵀz, zᵀz.
struct Normal {
    g: Stencil,
    b: Vec<f64>,
    zz: f64,
    n: usize,
}

fn assemble(grid: &Grid, points: &[[f64; 3]], keep: &[bool]) -> Normal {
    let n = grid.coefficients();
    let mut g = Stencil::new(n, grid.stride());
    let mut b = vec![0.0; n];
    let mut zz = 0.0;
    let mut used = 0;
    for (p, &k) in points.iter().zip(keep) {
        if !k {
            continue;
        }
        used += 1;
        let (_, w) = grid.weights(p[0], p[1]);
        for (a, &(ia, wa)) in w.iter().enumerate() {
            b[ia] += wa * p[2];
            for &(ib, wb) in &w[a..] {
                g.add(ia, ib, wa * wb);
            }
        }
        zz += p[2] * p[2];
    }
    Normal { g, b, zz, n: used }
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

/// RSS of coefficients c: zᵀz − 2cᵀb + cᵀGc.
fn rss(nrm: &Normal, c: &[f64]) -> f64 {
    let gc = nrm.g.mul(c);
    let cgc: f64 = c.iter().zip(&gc).map(|(a, b)| a * b).sum();
    let cb: f64 = c.iter().zip(&nrm.b).map(|(a, b)| a * b).sum();
    (nrm.zz - 2.0 * cb + cgc).max(0.0)
}

struct Solver {
    pen: Stencil,
    wbar: f64,
    factorizations: usize,
}

impl Solver {
    fn solve(&mut self, nrm: &Normal, lambda: f64) -> Result<Vec<f64>, FitError> {
        self.factorizations += 1;
        nrm.g
            .solve_with(&self.pen, lambda * self.wbar, &nrm.b)
            .ok_or(FitError::Singular)
    }
}

/// Fits a map to `points` (m).
pub fn fit(points: &[[f64; 3]], opts: &FitOptions) -> Result<(SplineMap, FitReport), FitError> {
    let finite = |p: &&[f64; 3]| p.iter().all(|v| v.is_finite());
    let [x_min, x_max, y_min, y_max] = match opts.extent {
        Some(e) => e,
        None => {
            let mut e = [
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ];
            for p in points.iter().filter(finite) {
                e[0] = e[0].min(p[0]);
                e[1] = e[1].max(p[0]);
                e[2] = e[2].min(p[1]);
                e[3] = e[3].max(p[1]);
            }
            e
        }
    };
    let n_finite = points.iter().filter(finite).count();
    let inside: Vec<[f64; 3]> = points
        .iter()
        .filter(finite)
        .filter(|p| p[0] >= x_min && p[0] <= x_max && p[1] >= y_min && p[1] <= y_max)
        .copied()
        .collect();
    if inside.len() < 16 {
        return Err(FitError::TooFewPoints(inside.len()));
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
            let spacing = (wx * wy / inside.len() as f64).sqrt();
            (2.0 * spacing).max(wx.max(wy) / MAX_DEFAULT_CELLS as f64)
        }
    };
    let grid = Grid {
        x0: x_min,
        y0: y_min,
        h,
        // At least 4 cells a side, so the 25 slots of a row are distinct.
        nx: ((wx / h).ceil() as usize).max(4),
        ny: ((wy / h).ceil() as usize).max(4),
    };
    if grid.coefficients() > 4_000_000 {
        return Err(FitError::Setting(format!(
            "{} × {} cells at {h} m: too many; use a larger knot spacing",
            grid.nx, grid.ny
        )));
    }
    let mut keep = vec![true; inside.len()];
    let pen = penalty(&grid);
    let mut nrm = assemble(&grid, &inside, &keep);
    let wbar = (0..nrm.g.n).map(|i| nrm.g.diag(i)).sum::<f64>() / nrm.g.n as f64;
    let mut solver = Solver {
        pen,
        wbar: wbar.max(1e-12),
        factorizations: 0,
    };
    // Pilot fits: drop the points beyond max(5σ̂, 5 mm) of the fit made
    // without the points dropped so far, re-admitting those that an outlier
    // had pulled the previous fit towards; until nothing changes (≤ 4 rounds).
    let residual = |c: &[f64], p: &[f64; 3]| {
        let (_, w) = grid.weights(p[0], p[1]);
        p[2] - w.iter().map(|&(i, v)| c[i] * v).sum::<f64>()
    };
    let pilot_lambda = opts.smoothing.unwrap_or(LAMBDA_PILOT);
    let mut outliers = 0;
    for _ in 0..4 {
        let pilot = solver.solve(&nrm, pilot_lambda)?;
        let r: Vec<f64> = inside.iter().map(|p| residual(&pilot, p).abs()).collect();
        let mut kept: Vec<f64> = r
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(r, _)| *r)
            .collect();
        let mid = kept.len() / 2;
        let scale = 1.4826 * *kept.select_nth_unstable_by(mid, f64::total_cmp).1;
        let limit = (5.0 * scale).max(0.005);
        let next: Vec<bool> = r.iter().map(|&r| r <= limit).collect();
        if next == keep {
            break;
        }
        keep = next;
        outliers = keep.iter().filter(|k| !**k).count();
        nrm = assemble(&grid, &inside, &keep);
    }
    let used = nrm.n;
    let data_coefficients = (0..nrm.g.n).filter(|&i| nrm.g.diag(i) > 1e-9).count();
    let (lambda, coef, noise) = match opts.smoothing {
        Some(l) if l.is_finite() && l >= 0.0 => {
            let c = solver.solve(&nrm, l)?;
            let dof = used.saturating_sub(data_coefficients).max(1);
            let noise = (rss(&nrm, &c) / dof as f64).sqrt();
            (l, c, noise)
        }
        Some(l) => return Err(FitError::Setting(format!("smoothing {l}"))),
        None => {
            let c0 = solver.solve(&nrm, LAMBDA_MIN)?;
            let rss0 = rss(&nrm, &c0);
            let enough = used as f64 > 1.5 * data_coefficients as f64;
            let noise = if enough {
                (rss0 / (used - data_coefficients) as f64).sqrt()
            } else {
                0.0
            };
            if noise < NOISELESS_STD {
                (LAMBDA_MIN, c0, noise)
            } else {
                let target = used as f64 * noise * noise;
                let (mut lo, mut hi) = (LAMBDA_MIN.ln(), LAMBDA_MAX.ln());
                let mut best = (LAMBDA_MIN, c0);
                for _ in 0..7 {
                    let mid = 0.5 * (lo + hi);
                    let c = solver.solve(&nrm, mid.exp())?;
                    if rss(&nrm, &c) <= target {
                        lo = mid;
                        best = (mid.exp(), c);
                    } else {
                        hi = mid;
                    }
                }
                (best.0, best.1, noise)
            }
        }
    };
    let cells = grid.nx * grid.ny;
    let mut support = vec![0u32; cells];
    let mut residual_ss = vec![0f32; cells];
    let mut total_ss = 0.0;
    for (p, _) in inside.iter().zip(&keep).filter(|(_, k)| **k) {
        let (cell, _) = grid.weights(p[0], p[1]);
        let r = residual(&coef, p);
        support[cell] += 1;
        residual_ss[cell] += (r * r) as f32;
        total_ss += r * r;
    }
    let report = FitReport {
        points: points.len(),
        outside: n_finite - inside.len(),
        outliers,
        knot_spacing: h,
        cells: [grid.nx, grid.ny],
        smoothing: lambda,
        noise_std: noise,
        residual_rms: (total_ss / used.max(1) as f64).sqrt(),
        cells_with_data: support.iter().filter(|&&n| n > 0).count(),
        factorizations: solver.factorizations,
    };
    Ok((
        SplineMap {
            x0: grid.x0,
            y0: grid.y0,
            h,
            nx: grid.nx,
            ny: grid.ny,
            coef,
            support,
            residual_ss,
            min_points: opts.min_points,
            smoothing: lambda,
            noise_std: noise,
        },
        report,
    ))
}

const MAGIC: &[u8; 8] = b"ROLLOMAP";
const VERSION: u32 = 1;

/// Why a map file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum MapFileError {
    /// I/O.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause (in the message, not chained: it would print twice).
        cause: std::io::Error,
    },
    /// The content is wrong at a byte.
    #[error("{path}: byte {offset}: {message}")]
    Bad {
        /// The file.
        path: PathBuf,
        /// Byte offset.
        offset: usize,
        /// What is wrong.
        message: String,
    },
}

impl SplineMap {
    /// Writes the map in its binary form (`.rmap`: little endian, loads
    /// with one read and no parsing).
    pub fn save(&self, path: &Path) -> Result<(), MapFileError> {
        let mut b = Vec::with_capacity(80 + self.coef.len() * 8 + self.support.len() * 8);
        b.extend_from_slice(MAGIC);
        b.extend(VERSION.to_le_bytes());
        b.extend(self.min_points.to_le_bytes());
        for v in [self.x0, self.y0, self.h] {
            b.extend(v.to_le_bytes());
        }
        b.extend((self.nx as u64).to_le_bytes());
        b.extend((self.ny as u64).to_le_bytes());
        b.extend(self.smoothing.to_le_bytes());
        b.extend(self.noise_std.to_le_bytes());
        for c in &self.coef {
            b.extend(c.to_le_bytes());
        }
        for s in &self.support {
            b.extend(s.to_le_bytes());
        }
        for r in &self.residual_ss {
            b.extend(r.to_le_bytes());
        }
        std::fs::write(path, b).map_err(|cause| MapFileError::Io {
            path: path.to_path_buf(),
            cause,
        })
    }

    /// Reads a map written by [`SplineMap::save`]; errors name the byte.
    pub fn load(path: &Path) -> Result<Self, MapFileError> {
        let b = std::fs::read(path).map_err(|cause| MapFileError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::from_bytes(path, &b)
    }

    /// Parses arbitrary bytes as a map and asks an accepted one for jets
    /// inside and outside: an error or a value, never a panic. The body of
    /// the `map` fuzz target (`fuzz/`) and of its regression test.
    #[doc(hidden)]
    pub fn exercise(data: &[u8]) {
        if let Ok(m) = Self::from_bytes(Path::new("f.rmap"), data) {
            let [x0, x1, y0, y1] = m.extent();
            let _ = m.jet(0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let _ = m.jet(x1 + 1.0, y1 + 1.0);
        }
    }

    /// Parses the bytes of a map file (`path` is named in the errors).
    pub fn from_bytes(path: &Path, b: &[u8]) -> Result<Self, MapFileError> {
        let bad = |offset: usize, message: String| MapFileError::Bad {
            path: path.to_path_buf(),
            offset,
            message,
        };
        let take = |at: usize, n: usize| -> Result<&[u8], MapFileError> {
            b.get(at..at + n)
                .ok_or_else(|| bad(b.len(), format!("the file ends; {n} more bytes expected")))
        };
        if take(0, 8)? != MAGIC {
            return Err(bad(0, "not a rollo map (magic `ROLLOMAP`)".into()));
        }
        let u32_at = |at| take(at, 4).map(|s| u32::from_le_bytes(s.try_into().expect("4")));
        let u64_at = |at| take(at, 8).map(|s| u64::from_le_bytes(s.try_into().expect("8")));
        let f64_at = |at| take(at, 8).map(|s| f64::from_le_bytes(s.try_into().expect("8")));
        let version = u32_at(8)?;
        if version != VERSION {
            return Err(bad(
                8,
                format!("version {version}, this build reads {VERSION}"),
            ));
        }
        let min_points = u32_at(12)?;
        let (x0, y0, h) = (f64_at(16)?, f64_at(24)?, f64_at(32)?);
        let (nx, ny) = (u64_at(40)? as usize, u64_at(48)? as usize);
        let (smoothing, noise_std) = (f64_at(56)?, f64_at(64)?);
        if !(x0.is_finite() && y0.is_finite() && h.is_finite() && h > 0.0) {
            return Err(bad(
                16,
                format!("grid origin ({x0}, {y0}) m, spacing {h} m"),
            ));
        }
        if nx == 0 || ny == 0 || nx > 100_000 || ny > 100_000 {
            return Err(bad(40, format!("{nx} × {ny} cells")));
        }
        let nc = (nx + 3) * (ny + 3);
        let cells = nx * ny;
        let start = 72;
        let end = start + nc * 8 + cells * 8;
        if b.len() != end {
            return Err(bad(
                b.len().min(end),
                format!("{} bytes, a {nx} × {ny} map has {end}", b.len()),
            ));
        }
        let coef: Vec<f64> = b[start..start + nc * 8]
            .chunks_exact(8)
            .map(|s| f64::from_le_bytes(s.try_into().expect("8")))
            .collect();
        if let Some(k) = coef.iter().position(|c| !c.is_finite()) {
            return Err(bad(start + 8 * k, format!("coefficient {k} is not finite")));
        }
        let s0 = start + nc * 8;
        let support = b[s0..s0 + cells * 4]
            .chunks_exact(4)
            .map(|s| u32::from_le_bytes(s.try_into().expect("4")))
            .collect();
        let residual_ss = b[s0 + cells * 4..end]
            .chunks_exact(4)
            .map(|s| f32::from_le_bytes(s.try_into().expect("4")))
            .collect();
        Ok(Self {
            x0,
            y0,
            h,
            nx,
            ny,
            coef,
            support,
            residual_ss,
            min_points,
            smoothing,
            noise_std,
        })
    }
}
