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
//!
//! **Frames.** A map is fitted and served in its local frame: the source's
//! coordinates (a survey's projected CRS, x ≈ 500 000 m) less the map's
//! [`SplineMap::origin`], which the map keeps with the source's CRS. For a
//! cloud already in the robot's inertial frame (PLY, PCD, XYZ) the origin
//! is 0 and the two frames are one.
//!
//! **Streaming.** [`fit_stream`] reads its points in passes over a
//! [`PointStream`] (a survey file): the normal equations are per-point
//! sums, the outlier rounds' residual scale a histogram, so the memory
//! grows with the cells, not the points.

mod band;
pub(crate) mod file;
pub(crate) mod fit;
mod normal;

pub use file::{MAX_CRS_BYTES, MapFileError};
pub use fit::{fit, fit_stream};

use rollo_model::terrain::{Jet, Terrain, TerrainError};

use crate::cloud::ReadError;
#[cfg(doc)]
use crate::survey::PointStream;

/// The smallest relative smoothing (near interpolation).
pub const LAMBDA_MIN: f64 = 1e-6;
pub(crate) const LAMBDA_MAX: f64 = 1e4;
/// Smoothing of the pilot fit that finds the outliers.
pub(crate) const LAMBDA_PILOT: f64 = 1e-2;
/// Below this noise estimate (m) a cloud is taken as noiseless.
pub(crate) const NOISELESS_STD: f64 = 1e-4;
/// Most cells per axis chosen by default (the banded solve grows as n_x⁴).
pub const MAX_DEFAULT_CELLS: usize = 200;

/// A fitted map: a cubic B-spline surface with its data support, in its
/// local frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SplineMap {
    /// Where the map's local frame has its origin, in the source's
    /// coordinates [x, y, z] (m; e.g. UTM easting, northing, height).
    pub origin: [f64; 3],
    /// The source's CRS (OGC WKT or `EPSG:{code}`), if it said.
    pub crs: Option<String>,
    /// x of the grid's corner (m, local).
    pub x0: f64,
    /// y of the grid's corner (m, local).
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
    /// [x_min, x_max, y_min, y_max] (m, the source's coordinates); default
    /// the cloud's bounding box.
    pub extent: Option<[f64; 4]>,
    /// The local frame's origin in the source's coordinates (m); default 0
    /// for a cloud that has no CRS and small coordinates, else the extent's
    /// lower corner rounded down to the metre, at height 0.
    pub origin: Option<[f64; 3]>,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            knot_spacing: None,
            smoothing: None,
            min_points: 6,
            extent: None,
            origin: None,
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
    /// Conjugate-gradient iterations made on an earlier factor instead of
    /// factoring again (a pilot round that dropped a few points).
    pub refinements: usize,
    /// Passes over the points.
    pub passes: usize,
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
    /// The points could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
}

/// The four cubic B-spline values at t ∈ [0, 1] (the first row of
/// [`basis`], without its derivatives).
#[inline]
pub(crate) fn basis_values(t: f64) -> [f64; 4] {
    let (t2, t3) = (t * t, t * t * t);
    let s = 1.0 - t;
    [
        s * s * s / 6.0,
        (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
        (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
        t3 / 6.0,
    ]
}

/// The uniform cubic B-spline basis and its derivatives at t ∈ [0, 1].
pub(crate) fn basis(t: f64) -> [[f64; 4]; 4] {
    let t2 = t * t;
    let s = 1.0 - t;
    [
        basis_values(t),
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
        locate(self.x0, self.y0, self.h, self.nx, self.ny, x, y)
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

    /// The frame the map serves, in words: its origin in the source's
    /// coordinates and the source's CRS.
    pub fn frame(&self) -> String {
        frame_words(self.origin, self.crs.as_deref())
    }

    /// The extent [x_min, x_max, y_min, y_max] (m, local).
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
        Ok(patch_jet(&self.coef, self.stride(), i, j, tu, tv, self.h))
    }

    fn height_std(&self, x: f64, y: f64) -> f64 {
        let Some((i, j, _, _)) = self.locate(x, y) else {
            return f64::INFINITY;
        };
        let (n, ss) = self.neighbourhood(i, j);
        local_height_std(n, ss)
    }
}

/// The cell (i, j) of local (x, y) on a grid of `nx` × `ny` cells of `h`
/// from (x0, y0), and the offsets in it; `None` outside.
#[inline]
pub(crate) fn locate(
    x0: f64,
    y0: f64,
    h: f64,
    nx: usize,
    ny: usize,
    x: f64,
    y: f64,
) -> Option<(usize, usize, f64, f64)> {
    let u = (x - x0) / h;
    let v = (y - y0) / h;
    // The fit may leave the extent up to 1e-6 of a cell past the grid.
    let eps = 1e-6;
    if !(u >= -eps && v >= -eps && u <= nx as f64 + eps && v <= ny as f64 + eps) {
        return None;
    }
    let i = (u.floor().max(0.0) as usize).min(nx - 1);
    let j = (v.floor().max(0.0) as usize).min(ny - 1);
    Some((
        i,
        j,
        (u - i as f64).clamp(0.0, 1.0),
        (v - j as f64).clamp(0.0, 1.0),
    ))
}

/// A map's frame in words: its origin in the source's coordinates and the
/// source's CRS.
pub(crate) fn frame_words(origin: [f64; 3], crs: Option<&str>) -> String {
    let [x, y, z] = origin;
    let name = match crs {
        None => "no CRS given".to_string(),
        Some(c) if c.starts_with("EPSG:") => c.to_string(),
        Some(wkt) => crs_name(wkt),
    };
    if origin == [0.0; 3] && crs.is_none() {
        "the source's own coordinates (origin 0, no CRS given)".into()
    } else {
        format!("local: origin x {x:.3} m, y {y:.3} m, z {z:.3} m in {name}")
    }
}

/// The jet of the cubic B-spline at offsets (tu, tv) ∈ [0, 1]² of the cell
/// whose 4 × 4 coefficients start at `coef[j · stride + i]` (x fastest),
/// knot spacing `h` (m): the one evaluation both map kinds use.
#[inline]
pub(crate) fn patch_jet(
    coef: &[f64],
    stride: usize,
    i: usize,
    j: usize,
    tu: f64,
    tv: f64,
    h: f64,
) -> Jet {
    let bu = basis(tu);
    let bv = basis(tv);
    // d[a][b] = Σ c ∂ᵃ_u ∂ᵇ_v for a + b ≤ 3.
    let mut d = [[0.0; 4]; 4];
    for (jy, row) in (0..4).map(|jy| (jy, (j + jy) * stride + i)) {
        let c = &coef[row..row + 4];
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
    let (h1, h2, h3) = (1.0 / h, 1.0 / (h * h), 1.0 / h.powi(3));
    Jet {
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
    }
}

/// The local standard error of the height from the points `n` and squared
/// residuals `ss` (m²) of the 3 × 3 cells around (see the module docs).
pub(crate) fn local_height_std(n: u32, ss: f64) -> f64 {
    if n == 0 {
        return f64::INFINITY;
    }
    let n = f64::from(n);
    (ss / n * (16.0 / n).min(1.0)).sqrt()
}

/// A WKT's name and authority code (`PROJCRS["WGS 84 / UTM zone 11N", …
/// ID["EPSG",32611]]` → `WGS 84 / UTM zone 11N (EPSG:32611)`), or its first
/// 60 characters.
pub fn crs_name(wkt: &str) -> String {
    let name = wkt
        .split_once('"')
        .and_then(|(_, rest)| rest.split_once('"'))
        .map(|(n, _)| n.to_string());
    // The last authority of the WKT is the CRS's own (WKT2 ID[...], WKT1
    // AUTHORITY[...]).
    let code = ["ID[\"EPSG\",", "AUTHORITY[\"EPSG\",\""]
        .iter()
        .filter_map(|k| wkt.rfind(k).map(|i| &wkt[i + k.len()..]))
        .filter_map(|rest| {
            let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
            (!digits.is_empty()).then_some(digits)
        })
        .next();
    match (name, code) {
        (Some(n), Some(c)) => format!("{n} (EPSG:{c})"),
        (Some(n), None) => n,
        _ => wkt.chars().take(60).collect(),
    }
}
