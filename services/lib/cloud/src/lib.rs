//! Terrain from point clouds: reading clouds ([`read`]) and surveys
//! ([`survey`]: LAS/LAZ, GeoTIFF), fitting the
//! smoothing spline map the terrain-map server serves ([`spline`]), and the
//! two tools around them: sampling a cloud from an analytic terrain and
//! checking a map against one.

pub mod cloud;
pub mod map;
pub mod read;
pub mod spline;
pub mod survey;
pub mod tiles;

use rollo_model::noise::Gaussian;
use rollo_model::terrain::{Terrain, TerrainError};

/// How to sample a cloud from a terrain.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleOptions {
    /// Mean point spacing (m): one point per cell of this size, at a random
    /// position inside it.
    pub spacing: f64,
    /// [x_min, x_max, y_min, y_max] (m).
    pub extent: [f64; 4],
    /// Height noise, standard deviation (m).
    pub noise_std: f64,
    /// Holes: (x, y, radius) (m) with no points.
    pub holes: Vec<[f64; 3]>,
    /// Fraction of points made outliers (height off by ±`outlier_offset`).
    pub outlier_fraction: f64,
    /// Height offset of an outlier (m).
    pub outlier_offset: f64,
    /// Fraction of points written twice.
    pub duplicate_fraction: f64,
    /// Seed of the positions and noise.
    pub seed: u64,
}

/// Samples `terrain`: jittered positions, noisy heights, holes, outliers and
/// duplicates, in random order (an unordered cloud).
pub fn sample<T: Terrain>(terrain: &T, o: &SampleOptions) -> Result<Vec<[f64; 3]>, TerrainError> {
    let mut rng = Gaussian::new(o.seed, 1.0);
    let [x0, x1, y0, y1] = o.extent;
    let nx = ((x1 - x0) / o.spacing).round().max(1.0) as usize;
    let ny = ((y1 - y0) / o.spacing).round().max(1.0) as usize;
    let (dx, dy) = ((x1 - x0) / nx as f64, (y1 - y0) / ny as f64);
    let mut out = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let x = x0 + (i as f64 + rng.uniform()) * dx;
            let y = y0 + (j as f64 + rng.uniform()) * dy;
            if o.holes.iter().any(|h| (x - h[0]).hypot(y - h[1]) < h[2]) {
                continue;
            }
            let mut z = terrain.jet(x, y)?.h + o.noise_std * rng.sample();
            if rng.uniform() < o.outlier_fraction {
                z += if rng.uniform() < 0.5 { 1.0 } else { -1.0 } * o.outlier_offset;
            }
            out.push([x, y, z]);
            if rng.uniform() < o.duplicate_fraction {
                out.push([x, y, z]);
            }
        }
    }
    for k in (1..out.len()).rev() {
        let m = ((rng.uniform() * (k + 1) as f64) as usize).min(k);
        out.swap(k, m);
    }
    Ok(out)
}

/// Max and RMS of one quantity's error.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ErrorStats {
    /// Largest error.
    pub max: f64,
    /// RMS error.
    pub rms: f64,
}

/// A map against the truth on held-out points.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CheckReport {
    /// Points compared.
    pub points: usize,
    /// Points where the map has no data.
    pub no_data: usize,
    /// Height error (m).
    pub height: ErrorStats,
    /// Gradient error |∇h − ∇ĥ| (dimensionless).
    pub gradient: ErrorStats,
    /// Hessian error, Frobenius norm (1/m).
    pub hessian: ErrorStats,
    /// Third-derivative error, Euclidean norm of the four (1/m²).
    pub third: ErrorStats,
    /// Mean of the map's height σ over the points (m).
    pub mean_height_std: f64,
}

/// Compares `map` with `truth` at `n` random points in `extent` (held out:
/// drawn with a seed of their own), leaving out the margin `inset` (m) from
/// the extent's edges where a fit has data on one side only.
pub fn check<M: Terrain, T: Terrain>(
    map: &M,
    truth: &T,
    extent: [f64; 4],
    inset: f64,
    n: usize,
    seed: u64,
) -> Result<CheckReport, TerrainError> {
    let mut rng = Gaussian::new(seed ^ 0x5EED_C4EC, 1.0);
    let [x0, x1, y0, y1] = extent;
    let (mut sq, mut mx) = ([0.0f64; 4], [0.0f64; 4]);
    let mut r = CheckReport::default();
    let mut std_sum = 0.0;
    for _ in 0..n {
        let x = x0 + inset + rng.uniform() * (x1 - x0 - 2.0 * inset);
        let y = y0 + inset + rng.uniform() * (y1 - y0 - 2.0 * inset);
        let m = match map.jet(x, y) {
            Ok(j) => j,
            Err(TerrainError::NoData { .. }) => {
                r.no_data += 1;
                continue;
            }
            Err(e) => return Err(e),
        };
        let t = truth.jet(x, y)?;
        let e = [
            (m.h - t.h).abs(),
            (m.hx - t.hx).hypot(m.hy - t.hy),
            ((m.hxx - t.hxx).powi(2) + 2.0 * (m.hxy - t.hxy).powi(2) + (m.hyy - t.hyy).powi(2))
                .sqrt(),
            ((m.hxxx - t.hxxx).powi(2)
                + (m.hxxy - t.hxxy).powi(2)
                + (m.hxyy - t.hxyy).powi(2)
                + (m.hyyy - t.hyyy).powi(2))
            .sqrt(),
        ];
        for k in 0..4 {
            sq[k] += e[k] * e[k];
            mx[k] = mx[k].max(e[k]);
        }
        std_sum += map.height_std(x, y);
        r.points += 1;
    }
    let stats = |k: usize| ErrorStats {
        max: mx[k],
        rms: (sq[k] / r.points.max(1) as f64).sqrt(),
    };
    r.height = stats(0);
    r.gradient = stats(1);
    r.hessian = stats(2);
    r.third = stats(3);
    r.mean_height_std = std_sum / r.points.max(1) as f64;
    Ok(r)
}
