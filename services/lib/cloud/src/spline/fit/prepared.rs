//! A fit prepared: its normal equations assembled and its outliers found
//! in pilot rounds, then solved for any λ and finished into a map.

use super::*;

/// A fit with its normal equations made and its outliers found: it can be
/// solved for any λ, then finished into a map.
pub(crate) struct Prepared<'a> {
    plan: Plan,
    min_points: u32,
    pts: Points<'a>,
    keep: Keep,
    /// Whether `keep` keeps each point, in the order of the passes (for a
    /// fit that kept its points' residuals: the last passes then need not
    /// evaluate the pilot).
    kept: Option<Vec<bool>>,
    nrm: Normal,
    solver: Solver,
    /// Points kept.
    pub used: usize,
    /// Coefficients with data.
    pub data_coefficients: usize,
}

impl<'a> Prepared<'a> {
    /// Assembles the normal equations and makes the pilot rounds.
    pub(crate) fn new(
        src: &'a mut dyn PointStream,
        opts: &FitOptions,
        plan: &Plan,
        tuning: &Tuning,
    ) -> Result<Self, FitError> {
        let grid = plan.grid;
        let mut pts = Points {
            src,
            origin: plan.origin,
            extent: plan.extent,
            passes: 1 + usize::from(opts.extent.is_some()),
        };
        let slots = PatchSlots::new(&grid);
        let pen = penalty(&grid);
        let mut keep = Keep::All;
        let mut nrm = assemble(&grid, &slots, &mut pts, &keep)?;
        let wbar = (0..nrm.g.n).map(|i| nrm.g.diag(i)).sum::<f64>() / nrm.g.n as f64;
        let threads = tuning
            .factor_threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |t| t.get()));
        let mut solver = Solver::new(pen, tuning.wbar.unwrap_or(wbar).max(1e-12), threads);
        // Pilot fits: drop the points beyond max(5σ̂, 5 mm) of the fit made
        // without the points dropped so far, re-admitting those that an
        // outlier had pulled the previous fit towards; until nothing changes
        // (≤ 4 rounds). σ̂ = 1.4826 · the median |r| of the points kept,
        // from a histogram (one pass), then the next round's normal
        // equations and the points whose keeping changed (another pass).
        let pilot_lambda = tuning.pilot.or(opts.smoothing).unwrap_or(LAMBDA_PILOT);
        // A fit of a few million points (a tile) keeps each point's
        // residual against the pilot and whether it is kept, so the pass
        // that finds the changes evaluates the basis only at the points
        // that change (the same expressions as `Keep::keeps`, so the same
        // decisions).
        let mut cache = (plan.inside <= RESIDUAL_CACHE_POINTS).then(|| PointCache {
            residual: Vec::with_capacity(plan.inside),
            kept: vec![true; plan.inside],
        });
        for _ in 0..4 {
            let pilot = solver.solve(&nrm, pilot_lambda)?;
            let mut hist = AbsHistogram::new();
            if let Some(c) = &mut cache {
                c.residual.clear();
            }
            let mut k = 0usize;
            pts.each(&mut |p| {
                let (_, w) = grid.weights(p[0], p[1]);
                let r = p[2] - value(&pilot, &w);
                let kept = match &mut cache {
                    Some(c) if k < c.kept.len() => {
                        c.residual.push(r);
                        c.kept[k]
                    }
                    _ => keep.keeps(p[2], &w),
                };
                k += 1;
                if kept {
                    hist.add(r);
                }
            })?;
            let limit = (5.0 * 1.4826 * hist.median()).max(0.005);
            let next = Keep::Within { pilot, limit };
            // The next round's normal equations: these, less the points
            // dropped, plus those taken back (a few, against every point's
            // 136 products for a new sum).
            let mut changed = 0usize;
            let mut k = 0usize;
            pts.each(&mut |p| {
                let (now, before, w) = match &mut cache {
                    Some(c) if k < c.residual.len() && k < c.kept.len() => {
                        let now = c.residual[k].abs() <= limit;
                        let before = c.kept[k];
                        c.kept[k] = now;
                        if now == before {
                            k += 1;
                            return;
                        }
                        (now, before, grid.weights(p[0], p[1]).1)
                    }
                    _ => {
                        let (_, w) = grid.weights(p[0], p[1]);
                        (next.keeps(p[2], &w), keep.keeps(p[2], &w), w)
                    }
                };
                k += 1;
                if now != before {
                    changed += 1;
                    if now {
                        nrm.add(&slots, p[2], &w);
                    } else {
                        nrm.remove(&slots, p[2], &w);
                    }
                }
            })?;
            if changed == 0 {
                break;
            }
            keep = next;
        }
        solver.release();
        let used = nrm.n;
        let data_coefficients = (0..nrm.g.n).filter(|&i| nrm.g.diag(i) > 1e-9).count();
        Ok(Self {
            plan: plan.clone(),
            min_points: opts.min_points,
            pts,
            kept: cache.map(|c| c.kept),
            keep,
            nrm,
            solver,
            used,
            data_coefficients,
        })
    }

    /// The coefficients for λ and their RSS (m²).
    pub(crate) fn solve(&mut self, lambda: f64) -> Result<(Vec<f64>, f64), FitError> {
        let c = self.solver.solve(&self.nrm, lambda)?;
        let r = rss(&self.nrm, &c);
        Ok((c, r))
    }

    /// The RSS (m²) and the number of the points kept in local cells
    /// `cells` ([i0, i1) × [j0, j1)) for coefficients `c` (one pass), and
    /// how many of the local coefficients `coefs` (the same form) have data.
    pub(crate) fn rss_in(
        &mut self,
        c: &[f64],
        cells: [usize; 4],
        coefs: [usize; 4],
    ) -> Result<(f64, usize, usize), FitError> {
        let [i0, i1, j0, j1] = cells;
        let grid = self.plan.grid;
        let (mut r2, mut n) = (0.0, 0usize);
        let (keep, kept) = (&self.keep, self.kept.as_deref());
        let mut k = 0usize;
        self.pts.each(&mut |p| {
            let (cell, w) = grid.weights(p[0], p[1]);
            let (i, j) = (cell % grid.nx, cell / grid.nx);
            let at = k;
            k += 1;
            if (i0..i1).contains(&i) && (j0..j1).contains(&j) && keep.keeps_at(kept, at, p[2], &w) {
                let r = p[2] - value(c, &w);
                r2 += r * r;
                n += 1;
            }
        })?;
        let stride = grid.stride();
        let [a0, a1, b0, b1] = coefs;
        let owned = (b0..b1)
            .flat_map(|j| (a0..a1).map(move |i| j * stride + i))
            .filter(|&k| self.nrm.g.diag(k) > 1e-9)
            .count();
        Ok((r2, n, owned))
    }

    /// The noise estimate σ̂ (m) from the least-smoothed fit's RSS (0 when
    /// there are too few points past the coefficients to tell).
    pub(crate) fn noise_from(&self, rss0: f64) -> f64 {
        if self.used as f64 > 1.5 * self.data_coefficients as f64 {
            (rss0 / (self.used - self.data_coefficients) as f64).sqrt()
        } else {
            0.0
        }
    }

    /// The map of coefficients `coef` (a last pass for the support and
    /// residuals).
    pub(crate) fn finish(
        mut self,
        coef: Vec<f64>,
        lambda: f64,
        noise: f64,
    ) -> Result<(SplineMap, FitReport), FitError> {
        let Plan {
            crs,
            given,
            finite,
            inside,
            origin,
            grid,
            ..
        } = self.plan.clone();
        let cells = grid.nx * grid.ny;
        let mut support = vec![0u32; cells];
        let mut residual_ss = vec![0f64; cells];
        let mut total_ss = 0.0;
        let (keep, kept) = (&self.keep, self.kept.as_deref());
        let mut k = 0usize;
        self.pts.each(&mut |p| {
            let (cell, w) = grid.weights(p[0], p[1]);
            let keeps = keep.keeps_at(kept, k, p[2], &w);
            k += 1;
            if keeps {
                let r = p[2] - value(&coef, &w);
                support[cell] += 1;
                residual_ss[cell] += r * r;
                total_ss += r * r;
            }
        })?;
        let residual_ss = residual_ss.into_iter().map(|v| v as f32).collect();
        let report = FitReport {
            points: given,
            outside: finite - inside,
            outliers: inside - self.used,
            knot_spacing: grid.h,
            cells: [grid.nx, grid.ny],
            smoothing: lambda,
            noise_std: noise,
            residual_rms: (total_ss / self.used.max(1) as f64).sqrt(),
            cells_with_data: support.iter().filter(|&&n| n > 0).count(),
            factorizations: self.solver.factorizations,
            refinements: self.solver.refinements,
            passes: self.pts.passes,
        };
        Ok((
            SplineMap {
                origin,
                crs,
                x0: grid.x0,
                y0: grid.y0,
                h: grid.h,
                nx: grid.nx,
                ny: grid.ny,
                coef,
                support,
                residual_ss,
                min_points: self.min_points,
                smoothing: lambda,
                noise_std: noise,
            },
            report,
        ))
    }
}
