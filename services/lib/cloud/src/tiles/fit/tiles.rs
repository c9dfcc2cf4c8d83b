//! The tiles of a tiled fit over its grid: each tile's plan with its
//! margin, its points read from the buckets, its fit, and the probe tiles'
//! smoothing.

use super::*;

/// The tiles of a map over its grid: each one's plan, points and fit.
pub(super) struct Tiles<'a> {
    pub(super) opts: &'a TiledFitOptions,
    pub(super) plan0: &'a Plan,
    pub(super) buckets: &'a Buckets,
    pub(super) scratch: &'a Path,
    /// The probes' (each factorization on all the cores).
    pub(super) tuning: Tuning,
    /// The other tiles' (side by side, one core each).
    pub(super) tile_tuning: Tuning,
}

impl Tiles<'_> {
    /// Tile t's plan with the margin of `tiling`.
    pub(super) fn plan(
        &self,
        tiling: &Tiling,
        t: usize,
        n: usize,
        smoothing: Option<f64>,
    ) -> (FitOptions, Plan) {
        let (grid, plan0) = (self.plan0.grid, self.plan0);
        let [ox, oy, _] = plan0.origin;
        let h = grid.h;
        let s = tiling.extended(t);
        let tile_grid = Grid {
            x0: grid.x0 + s.i0 as f64 * h,
            y0: grid.y0 + s.j0 as f64 * h,
            h,
            nx: s.i1 - s.i0,
            ny: s.j1 - s.j0,
        };
        let extent = [
            ox + tile_grid.x0,
            ox + tile_grid.x0 + tile_grid.nx as f64 * h,
            oy + tile_grid.y0,
            oy + tile_grid.y0 + tile_grid.ny as f64 * h,
        ];
        let tile_opts = FitOptions {
            smoothing,
            extent: Some(extent),
            ..self.opts.fit
        };
        let plan = Plan {
            crs: None,
            given: n,
            finite: n,
            inside: n,
            extent,
            z_range: plan0.z_range,
            origin: plan0.origin,
            grid: tile_grid,
        };
        (tile_opts, plan)
    }

    /// Tile t's points within its stretch with the margin of `tiling` (the
    /// bucket holds those of the widest margin).
    pub(super) fn read(&self, tiling: &Tiling, t: usize) -> Result<Vec<[f64; 3]>, FitError> {
        let [ox, oy, _] = self.plan0.origin;
        let (_, plan) = self.plan(tiling, t, 0, None);
        let [x0, x1, y0, y1] = plan.extent;
        // In cell order: a fit's sums are then made a cell at a time, and
        // its passes read the coefficients in order.
        let g = plan.grid;
        let cell = |p: &[f64; 3]| {
            (p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1).then(|| {
                let i = (((p[0] - ox - g.x0) / g.h).max(0.0) as usize).min(g.nx - 1);
                let j = (((p[1] - oy - g.y0) / g.h).max(0.0) as usize).min(g.ny - 1);
                j * g.nx + i
            })
        };
        self.buckets
            .read_by_cell(t, g.nx * g.ny, cell)
            .map_err(|e| {
                FitError::Setting(format!(
                    "reading the point buckets in {}: {e}",
                    self.scratch.display()
                ))
            })
    }

    /// Tile t fitted with `smoothing`; `None` with too few points or a
    /// singular system.
    pub(super) fn fit(
        &self,
        tiling: &Tiling,
        t: usize,
        smoothing: f64,
    ) -> Result<Option<TileFit>, FitError> {
        let points = self.read(tiling, t)?;
        if points.len() < 16 {
            return Ok(None);
        }
        let (tile_opts, plan) = self.plan(tiling, t, points.len(), Some(smoothing));
        let mut stream = InMemory {
            points: &points,
            crs: None,
            name: PathBuf::from("tile"),
        };
        match fit_planned(&mut stream, &tile_opts, &plan, &self.tile_tuning) {
            Ok((map, report)) => Ok(Some(TileFit { map, report })),
            Err(FitError::Singular) => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// λ and the noise by the discrepancy principle over the probe tiles
    /// of `probing` at once, and the probes fitted with it.
    pub(super) fn probe_smoothing(
        &self,
        probing: &Tiling,
        probes: &[usize],
    ) -> Result<(f64, f64, ProbeFits), FitError> {
        let points: Vec<Vec<[f64; 3]>> = probes
            .iter()
            .map(|&t| self.read(probing, t))
            .collect::<Result<_, _>>()?;
        let mut streams: Vec<InMemory> = points
            .iter()
            .map(|p| InMemory {
                points: p,
                crs: None,
                name: PathBuf::from("tile"),
            })
            .collect();
        let mut prepared = Vec::with_capacity(probes.len());
        for ((&t, stream), p) in probes.iter().zip(streams.iter_mut()).zip(&points) {
            let (tile_opts, plan) = self.plan(probing, t, p.len(), None);
            prepared.push(Prepared::new(stream, &tile_opts, &plan, &self.tuning)?);
        }
        // Each probe counts the points of its own cells only: there its
        // surface is the whole map's (at its margins' free edges it is
        // not, and it would fit the noise there).
        let own: Vec<[[usize; 4]; 2]> = probes.iter().map(|&t| probing.own(t)).collect();
        let (mut c0, mut rss0, mut dof, mut used) = (Vec::new(), 0.0, 0usize, 0usize);
        for (p, [cells, coefs]) in prepared.iter_mut().zip(&own) {
            let (c, _) = p.solve(crate::spline::LAMBDA_MIN)?;
            let (r, n, owned) = p.rss_in(&c, *cells, *coefs)?;
            c0.push(c);
            if n as f64 > 1.5 * owned as f64 {
                rss0 += r;
                dof += n - owned;
            }
            used += n;
        }
        let noise = if dof > 0 {
            (rss0 / dof as f64).sqrt()
        } else {
            0.0
        };
        let (cs, lambda) = if noise < crate::spline::NOISELESS_STD {
            (c0, crate::spline::LAMBDA_MIN)
        } else {
            let mut refs: Vec<&mut Prepared> = prepared.iter_mut().collect();
            discrepancy(&mut refs, used as f64 * noise * noise, c0, Some(&own))?
        };
        let mut fits = Vec::with_capacity(probes.len());
        for ((p, c), &t) in prepared.into_iter().zip(cs).zip(probes) {
            let (map, report) = p.finish(c, lambda, noise)?;
            fits.push((t, TileFit { map, report }));
        }
        Ok((lambda, noise, fits))
    }
}
