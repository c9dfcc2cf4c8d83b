//! The normal equations of the fit and their solution: the per-cell sums
//! (G = BᵀB, b = Bᵀz, zᵀz), the RSS of a coefficient grid, and the solver
//! that factors G + λ w̄ P or refines on the factor it kept.

use super::FitError;
use super::band::{Factor, SLOTS, Stencil, refine};
use super::fit::Grid;

/// RSS of coefficients c: zᵀz − 2cᵀb + cᵀGc.
pub(super) fn rss(nrm: &Normal, c: &[f64]) -> f64 {
    let gc = nrm.g.mul(c);
    let cgc: f64 = c.iter().zip(&gc).map(|(a, b)| a * b).sum();
    let cb: f64 = c.iter().zip(&nrm.b).map(|(a, b)| a * b).sum();
    (nrm.zz - 2.0 * cb + cgc).max(0.0)
}

pub(super) struct Solver {
    pub(super) pen: Stencil,
    pub(super) wbar: f64,
    pub(super) factorizations: usize,
    /// Conjugate-gradient iterations made on the last factor instead.
    pub(super) refinements: usize,
    /// The last factor and its λ·w̄, while [`Self::keep`]: a next solve at
    /// the same λ (the pilot rounds', after a few points were dropped or
    /// taken back) refines with it rather than factoring again.
    pub(super) last: Option<(f64, Factor)>,
    /// Whether to keep the last factor (in the pilot rounds; after them λ
    /// changes with every solve, and a fit's factors held side by side, as
    /// the probe tiles' are, would multiply the memory).
    pub(super) keep: bool,
    /// Threads a factorization may use.
    pub(super) threads: usize,
}

/// Relative residual a refined solve reaches (a direct solve's is about
/// 10⁻¹⁵ of the data here).
const REFINE_TOL: f64 = 1e-13;

/// Conjugate-gradient iterations tried before factoring after all.
const REFINE_ITERATIONS: usize = 40;

impl Solver {
    pub(super) fn new(pen: Stencil, wbar: f64, threads: usize) -> Self {
        Self {
            pen,
            wbar,
            factorizations: 0,
            refinements: 0,
            last: None,
            keep: true,
            threads,
        }
    }

    /// Stops keeping factors, and drops the last.
    pub(super) fn release(&mut self) {
        self.keep = false;
        self.last = None;
    }

    pub(super) fn solve(&mut self, nrm: &Normal, lambda: f64) -> Result<Vec<f64>, FitError> {
        let l = lambda * self.wbar;
        if let Some((l0, f)) = &self.last
            && *l0 == l
            && let Some((c, it)) = refine(
                &nrm.g,
                &self.pen,
                l,
                &nrm.b,
                f,
                REFINE_TOL,
                REFINE_ITERATIONS,
            )
        {
            self.refinements += it;
            return Ok(c);
        }
        // The old factor goes before the new is made: two would double the
        // fit's peak memory.
        self.last = None;
        self.factorizations += 1;
        let f = nrm
            .g
            .factor_with(&self.pen, l, self.threads)
            .ok_or(FitError::Singular)?;
        let c = f.solve(&nrm.b);
        if self.keep {
            self.last = Some((l, f));
        }
        Ok(c)
    }
}

/// Normal equations of the data: G = BᵀB, b = Bᵀz, zᵀz.
pub(super) struct Normal {
    pub(super) g: Stencil,
    pub(super) b: Vec<f64>,
    pub(super) zz: f64,
    pub(super) n: usize,
}

impl Normal {
    pub(super) fn new(grid: &Grid) -> Self {
        let n = grid.coefficients();
        Self {
            g: Stencil::new(n, grid.stride()),
            b: vec![0.0; n],
            zz: 0.0,
            n: 0,
        }
    }

    /// Adds a point (local coordinates) with its 16 basis weights.
    #[inline]
    pub(super) fn add(&mut self, slots: &PatchSlots, z: f64, w: &[(usize, f64); 16]) {
        self.n += 1;
        self.accumulate(slots, z, w, 1.0);
    }

    /// Takes out a point added before.
    pub(super) fn remove(&mut self, slots: &PatchSlots, z: f64, w: &[(usize, f64); 16]) {
        self.n -= 1;
        self.accumulate(slots, z, w, -1.0);
    }

    #[inline]
    pub(super) fn accumulate(
        &mut self,
        slots: &PatchSlots,
        z: f64,
        w: &[(usize, f64); 16],
        sign: f64,
    ) {
        self.zz += sign * z * z;
        for (a, &(ia, wa)) in w.iter().enumerate() {
            let wa = sign * wa;
            self.b[ia] += wa * z;
            let row = &mut self.g.v[ia * SLOTS..(ia + 1) * SLOTS];
            for (b, &(_, wb)) in w.iter().enumerate().skip(a) {
                row[usize::from(slots.0[a][b])] += wa * wb;
            }
        }
    }
}

/// The stencil slot of each pair (a ≤ b) of a point's 16 coefficients: the
/// offsets between them are the same for every point of a grid.
pub(super) struct PatchSlots(pub(super) [[u8; 16]; 16]);

impl PatchSlots {
    pub(super) fn new(grid: &Grid) -> Self {
        let st = Stencil::new(0, grid.stride());
        let idx = |k: usize| (k / 4) * grid.stride() + k % 4;
        let mut s = [[0u8; 16]; 16];
        for (a, row) in s.iter_mut().enumerate() {
            for (b, v) in row.iter_mut().enumerate().skip(a) {
                *v = st.slot(idx(a), idx(b)) as u8;
            }
        }
        Self(s)
    }
}

/// The normal equations' sums over a run of points in one cell, added to
/// the stencil once per run: a point's 136 products added into the
/// stencil one point after another, each waiting on the stores of the one
/// before, took most of a fit's time; here they are a dense 16 × 16 sum
/// the compiler vectorizes, in registers and L1.
pub(super) struct CellRun {
    pub(super) cell: usize,
    /// The cell's first coefficient (its 16 are fixed offsets from it).
    pub(super) first: usize,
    pub(super) n: usize,
    pub(super) zz: f64,
    pub(super) b: [f64; 16],
    pub(super) g: [[f64; 16]; 16],
}

impl CellRun {
    pub(super) fn new() -> Self {
        Self {
            cell: usize::MAX,
            first: 0,
            n: 0,
            zz: 0.0,
            b: [0.0; 16],
            g: [[0.0; 16]; 16],
        }
    }

    #[inline]
    pub(super) fn add(&mut self, z: f64, w: &[(usize, f64); 16]) {
        let wv: [f64; 16] = std::array::from_fn(|a| w[a].1);
        self.n += 1;
        self.zz += z * z;
        for (a, &wa) in wv.iter().enumerate() {
            self.b[a] += wa * z;
            for (g, &wb) in self.g[a].iter_mut().zip(&wv) {
                *g += wa * wb;
            }
        }
    }

    /// Adds the run's sums to `nrm` and starts afresh.
    pub(super) fn flush(&mut self, nrm: &mut Normal, slots: &PatchSlots) {
        if self.n == 0 {
            return;
        }
        let stride = nrm.g.stride();
        let index = |a: usize| self.first + (a / 4) * stride + a % 4;
        nrm.n += self.n;
        nrm.zz += self.zz;
        for a in 0..16 {
            let ia = index(a);
            nrm.b[ia] += self.b[a];
            let row = &mut nrm.g.v[ia * SLOTS..(ia + 1) * SLOTS];
            for b in a..16 {
                row[usize::from(slots.0[a][b])] += self.g[a][b];
            }
        }
        *self = Self::new();
    }
}
