//! The banded symmetric positive-definite algebra of the fit: the 25-slot
//! stencil matrices on the coefficient grid (the normal matrix and the
//! penalty) and their blocked, vectorized banded Cholesky solve.

/// A symmetric matrix on the coefficient grid whose entries couple only
/// coefficients at most 3 apart in x and y (a cubic B-spline's normal
/// matrix, and the second-difference penalty): 25 upper-triangle slots per
/// row, offsets (dx, dy) with dy = 0, dx = 0..=3, or dy = 1..=3, dx = −3..=3.
pub(super) struct Stencil {
    pub(super) n: usize,
    stride: usize,
    pub(super) v: Vec<f64>,
}

pub(super) const SLOTS: usize = 25;

impl Stencil {
    pub(super) fn new(n: usize, stride: usize) -> Self {
        Self {
            n,
            stride,
            v: vec![0.0; n * SLOTS],
        }
    }

    /// The row stride of the coefficient grid.
    pub(super) fn stride(&self) -> usize {
        self.stride
    }

    /// The slot of j relative to i (j ≥ i, within 3 in x and y).
    #[inline]
    pub(super) fn slot(&self, i: usize, j: usize) -> usize {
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
    pub(super) fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        let s = self.slot(i, j);
        self.v[i * SLOTS + s] += v;
    }

    pub(super) fn diag(&self, i: usize) -> f64 {
        self.v[i * SLOTS]
    }

    /// y = A x.
    pub(super) fn mul(&self, x: &[f64]) -> Vec<f64> {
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
    #[cfg(test)]
    pub(super) fn solve_with(&self, pen: &Stencil, lambda: f64, b: &[f64]) -> Option<Vec<f64>> {
        Some(self.factor_with(pen, lambda, 2)?.solve(b))
    }

    /// The banded Cholesky factor of self + lambda · pen, on up to
    /// `threads` threads; `None` if not positive definite.
    pub(super) fn factor_with(&self, pen: &Stencil, lambda: f64, threads: usize) -> Option<Factor> {
        let n = self.n;
        let w = 3 * self.stride + 4;
        let st = w + PAD;
        let mut u = vec![0.0; n * st];
        for i in 0..n {
            for s in 0..SLOTS {
                let d = self.offset(s);
                if i + d < n {
                    u[i * st + d] = self.v[i * SLOTS + s] + lambda * pen.v[i * SLOTS + s];
                }
            }
        }
        factor(&mut u, n, w, threads).then_some(Factor { u, n, w })
    }

    /// y = (self + lambda · pen) x.
    pub(super) fn mul_with(&self, pen: &Stencil, lambda: f64, x: &[f64]) -> Vec<f64> {
        let mut y = self.mul(x);
        for (y, p) in y.iter_mut().zip(pen.mul(x)) {
            *y += lambda * p;
        }
        y
    }
}

/// U of A = UᵀU, banded (half-bandwidth `w`, row i's entries at
/// `i · (w + PAD)`).
pub(super) struct Factor {
    u: Vec<f64>,
    n: usize,
    w: usize,
}

impl Factor {
    /// A⁻¹ b.
    pub(super) fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut y = b.to_vec();
        #[cfg(target_arch = "x86_64")]
        if has_fma() {
            // SAFETY: the processor has AVX2 and FMA (detected), all that
            // calling a function compiled for them needs.
            #[allow(unsafe_code)]
            unsafe {
                self.solve_fma(&mut y)
            };
            return y;
        }
        self.solve_body(&mut y);
        y
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn solve_fma(&self, y: &mut [f64]) {
        self.solve_body(y);
    }

    /// Uᵀ y = b, then U c = y, in place. Each row's update is a slice
    /// operation the compiler vectorizes: the forward sweep an axpy on the
    /// rows below, the backward a dot product in [`LANES`] independent
    /// sums (one running sum was a chain of dependent adds, ~4 cycles
    /// each, and the solves took as long as the factorizations).
    #[inline(always)]
    fn solve_body(&self, y: &mut [f64]) {
        let (u, n, w) = (&self.u, self.n, self.w);
        let st = w + PAD;
        for k in 0..n {
            let top = (n - k).min(w);
            let row = &u[k * st..k * st + top];
            let yk = y[k] / row[0];
            y[k] = yk;
            for (v, &a) in y[k + 1..k + top].iter_mut().zip(&row[1..]) {
                *v -= a * yk;
            }
        }
        for k in (0..n).rev() {
            let top = (n - k).min(w);
            let row = &u[k * st + 1..k * st + top];
            let s = y[k] - dot(row, &y[k + 1..k + top]);
            y[k] = s / u[k * st];
        }
    }
}

/// Independent sums of a dot product.
const LANES: usize = 8;

/// Σ a·b in [`LANES`] running sums.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..LANES {
            acc[l] += x[l] * y[l];
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// Whether the processor has AVX2 and FMA (detected once, then cached by
/// the standard library).
#[cfg(target_arch = "x86_64")]
fn has_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Solves (a + lambda · pen) x = b by conjugate gradients preconditioned
/// with `m`, the factor of a nearby matrix (the same λ, a few points more
/// or fewer: a low-rank change, so a few iterations). The solution and
/// the iterations, or `None` when the relative residual is not below
/// `tol` within `max_iterations`.
pub(super) fn refine(
    a: &Stencil,
    pen: &Stencil,
    lambda: f64,
    b: &[f64],
    m: &Factor,
    tol: f64,
    max_iterations: usize,
) -> Option<(Vec<f64>, usize)> {
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    let limit = tol * dot(b, b).sqrt();
    let mut x = m.solve(b);
    let mut r: Vec<f64> = b
        .iter()
        .zip(a.mul_with(pen, lambda, &x))
        .map(|(b, ax)| b - ax)
        .collect();
    if dot(&r, &r).sqrt() <= limit {
        return Some((x, 0));
    }
    let mut z = m.solve(&r);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    for it in 1..=max_iterations {
        let q = a.mul_with(pen, lambda, &p);
        let pq = dot(&p, &q);
        if pq.is_nan() || pq <= 0.0 {
            return None;
        }
        let alpha = rz / pq;
        for ((x, r), (p, q)) in x.iter_mut().zip(r.iter_mut()).zip(p.iter().zip(&q)) {
            *x += alpha * p;
            *r -= alpha * q;
        }
        if dot(&r, &r).sqrt() <= limit {
            return Some((x, it));
        }
        z = m.solve(&r);
        let rz1 = dot(&r, &z);
        let beta = rz1 / rz;
        rz = rz1;
        for (p, z) in p.iter_mut().zip(&z) {
            *p = z + beta * *p;
        }
    }
    None
}

/// Pivots per block of the factorization.
const NB: usize = 24;

/// Zeros past each row's band (at least [`NB`] + [`COLS`]): the block
/// update reads a pivot row up to that far past its band and writes a row
/// up to [`COLS`] past it, and finds zeros there, so its inner loops need
/// no bounds.
const PAD: usize = NB + 2 * COLS;

/// Rows and columns of the block update's register tile.
const ROWS: usize = 4;
const COLS: usize = 8;

/// Factors the band in place: `u` holds row i's entries A(i, i + d), d <
/// `w`, at `i · s + d` (s = w + [`PAD`], the padding zero); on return U of
/// A = UᵀU, stored the same way. False if not positive definite.
///
/// Blocked by [`NB`] pivots: a block's pivots update their own rows at
/// once, then the rows below them that they reach (C −= Pᵀ P, P the
/// block's rows), as a matrix product in register tiles of [`ROWS`] ×
/// [`COLS`]: each tile's sums stay in registers over the block's pivots,
/// two loads and four broadcasts for eight multiply-adds (the row-at-a-time
/// update it replaces loaded and stored each row once per four pivots, and
/// ran at a tenth of the processor's rate). The rows are independent:
/// split between the processor's cores (the fit is an offline tool, not a
/// process of the set). With AVX2 and FMA when the processor has them
/// (detected once), else the compiler's baseline.
fn factor(u: &mut [f64], n: usize, w: usize, threads: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    if has_fma() {
        // SAFETY: the processor has AVX2 and FMA (detected), all that
        // calling a function compiled for them needs.
        #[allow(unsafe_code)]
        return unsafe { factor_fma(u, n, w, threads) };
    }
    factor_body(u, n, w, threads, false)
}

/// [`factor`] compiled for AVX2 and FMA (the pivots' own rows' updates
/// and the packing; the block update is dispatched on its own, as it runs
/// on other threads too).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn factor_fma(u: &mut [f64], n: usize, w: usize, threads: usize) -> bool {
    factor_body(u, n, w, threads, true)
}

#[inline(always)]
fn factor_body(u: &mut [f64], n: usize, w: usize, threads: usize, fma: bool) -> bool {
    let s = w + PAD;
    debug_assert_eq!(u.len(), n * s);
    let threads = threads.clamp(1, 8);
    let mut panel = vec![0.0; 2 * strips(w) * NB * COLS];
    let mut k0 = 0;
    while k0 < n {
        let k1 = (k0 + NB).min(n);
        for k in k0..k1 {
            let pivot = u[k * s];
            if pivot.is_nan() || pivot <= 0.0 || !pivot.is_finite() {
                return false;
            }
            let r = pivot.sqrt();
            let top = (n - k).min(w);
            u[k * s] = r;
            for d in 1..top {
                u[k * s + d] /= r;
            }
            let (head, tail) = u.split_at_mut((k + 1) * s);
            let uk = &head[k * s..k * s + top];
            for i in k + 1..k1.min(k + top) {
                let di = i - k;
                let row = &mut tail[(i - k - 1) * s..(i - k - 1) * s + (top - di)];
                for (x, &v) in row.iter_mut().zip(&uk[di..top]) {
                    *x -= uk[di] * v;
                }
            }
        }
        // The rows past the block that its pivots reach, split by core
        // when there are enough of them to pay for a thread.
        let (head, tail) = u.split_at_mut(k1 * s);
        let last = (k1 - 1 + w).min(n);
        let rows = last.saturating_sub(k1);
        let block = Block { k0, k1, w, s };
        pack(&block, head, n, &mut panel);
        let (head, panel) = (&*head, &panel[..]);
        if threads > 1 && rows >= 128 {
            // A row's work falls off about linearly past the block (fewer
            // pivots reach it, over shorter spans): equal shares of that
            // triangle end at rows · (1 − √(1 − m/t)), in whole tiles.
            std::thread::scope(|sc| {
                let mut rest = &mut tail[..rows * s];
                let mut done = 0;
                for m in 1..=threads {
                    let end = if m == threads {
                        rows
                    } else {
                        let f = 1.0 - (1.0 - m as f64 / threads as f64).sqrt();
                        (((rows as f64 * f) as usize).next_multiple_of(ROWS)).clamp(done, rows)
                    };
                    let (mine, others) = std::mem::take(&mut rest).split_at_mut((end - done) * s);
                    rest = others;
                    let first = k1 + done;
                    sc.spawn(move || trailing(fma, &block, head, panel, mine, first));
                    done = end;
                }
            });
        } else {
            trailing(fma, &block, head, panel, &mut tail[..rows * s], k1);
        }
        k0 = k1;
    }
    true
}

/// One block of pivots, k0..k1, of a band of half-bandwidth `w` stored
/// with row stride `s`.
#[derive(Clone, Copy)]
struct Block {
    k0: usize,
    k1: usize,
    w: usize,
    s: usize,
}

/// Rows `first..` (`rows`, `s` each) less the products of the block's
/// pivot rows (in `head`, and packed in `panel`).
fn trailing(fma: bool, b: &Block, head: &[f64], panel: &[f64], rows: &mut [f64], first: usize) {
    #[cfg(target_arch = "x86_64")]
    if fma {
        // SAFETY: `fma` is true only when the processor has AVX2 and FMA,
        // all that calling a function compiled for them needs.
        #[allow(unsafe_code)]
        unsafe {
            trailing_fma(b, head, panel, rows, first)
        };
        return;
    }
    let _ = fma;
    trailing_body::<false>(b, head, panel, rows, first);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn trailing_fma(b: &Block, head: &[f64], panel: &[f64], rows: &mut [f64], first: usize) {
    trailing_body::<true>(b, head, panel, rows, first);
}

/// Strips of [`COLS`] columns a panel of the block holds: the columns past
/// the block its pivots reach (fewer than `w`), and one more.
fn strips(w: usize) -> usize {
    w.div_ceil(COLS) + 1
}

/// Where a panel's strips start: the first column of the tiles of the
/// row groups that start [`ROWS`]·p rows past the block (p = 0, 1), so a
/// group's tiles are whole strips.
fn origin(k1: usize, p: usize) -> usize {
    k1 + ROWS - 1 + p * ROWS
}

/// Packs the block's pivot rows' entries in the columns past it as two
/// panels ([`origin`]) of strips of [`COLS`] columns, each strip the
/// block's [`NB`] pivots one after another: panel p's
/// `[(m·NB + k − k0)·COLS + c]` is U(k, origin(p) + m·COLS + c), zero past
/// a pivot's band or the matrix. The block update then reads its operands
/// in order from a few kilobytes, where the pivot rows themselves are a
/// row stride (3 kB) apart.
fn pack(b: &Block, head: &[f64], n: usize, panel: &mut [f64]) {
    let &Block { k0, k1, w, s } = b;
    let len = strips(w) * NB * COLS;
    for (p, panel) in panel.chunks_exact_mut(len).enumerate() {
        let o = origin(k1, p);
        for m in 0..strips(w) {
            for kk in 0..NB {
                let k = k0 + kk;
                let out = &mut panel[(m * NB + kk) * COLS..(m * NB + kk + 1) * COLS];
                for (c, v) in out.iter_mut().enumerate() {
                    let col = o + m * COLS + c;
                    *v = if k < k1 && col < n && col - k < w {
                        head[k * s + col - k]
                    } else {
                        0.0
                    };
                }
            }
        }
    }
}

/// The block update of the rows, [`ROWS`] at a time; `FUSED`: with fused
/// multiply-adds (only where the processor has them: elsewhere `mul_add`
/// is a slow library call).
///
/// Row i's entry at column j (offset j − i) less Σ_k U(k, i) U(k, j) over
/// the block's pivots k. U(k, c) is at `head[k·s + c − k]`, zero when
/// c − k is past the band (the padding), and so in the panels ([`pack`]),
/// so a pivot that does not reach a row or a column adds nothing, and the
/// tiles' columns may run past a row's band into its padding, which stays
/// zero. A group's first [`ROWS`] columns (the triangle left of its tiles)
/// are summed one at a time from `head`, its tiles from its panel's
/// strips.
#[inline(always)]
fn trailing_body<const FUSED: bool>(
    b: &Block,
    head: &[f64],
    panel: &[f64],
    rows: &mut [f64],
    first: usize,
) {
    let &Block { k0, k1, w, s } = b;
    let len = strips(w) * NB * COLS;
    let n_rows = rows.len() / s;
    let mut r0 = 0;
    while r0 < n_rows {
        let nr = (n_rows - r0).min(ROWS);
        let i0 = first + r0;
        // Pivots that reach row i0 (the later rows are reached by the same
        // or later pivots).
        let ka = k0.max((i0 + 1).saturating_sub(w));
        // The rows' own entries U(k, i), for broadcasting.
        let mut a = [[0.0f64; NB]; ROWS];
        for (r, a_r) in a.iter_mut().enumerate().take(nr) {
            for k in ka..k1 {
                a_r[k - k0] = head[k * s + i0 + r - k];
            }
        }
        // The triangle left of the tiles' first column i0 + ROWS − 1: row
        // i0 + r's columns i0 + r .. i0 + ROWS − 1, one at a time.
        let j0 = i0 + ROWS - 1;
        for r in 0..nr {
            let i = i0 + r;
            for j in i..j0 {
                let mut sum = 0.0;
                for k in ka..k1 {
                    sum += a[r][k - k0] * head[k * s + j - k];
                }
                rows[(r0 + r) * s + j - i] -= sum;
            }
        }
        // The tiles: the strips of the group's panel from column j0 that
        // the last row's band reaches.
        let p = ((i0 - k1) / ROWS) % 2;
        let panel = &panel[p * len..(p + 1) * len];
        let m0 = (j0 - origin(k1, p)) / COLS;
        let j_end = i0 + nr - 1 + w;
        for m in m0..strips(w) {
            let j = origin(k1, p) + m * COLS;
            if j >= j_end {
                break;
            }
            // Pivots whose band reaches column j (a later column reaches
            // only later ones; those short of the tile's last column read
            // zeros there).
            let kb = ka.max((j + 1).saturating_sub(w));
            if kb >= k1 {
                break;
            }
            // All ROWS rows' sums (a missing last row's are zeros, and not
            // stored): fixed loops the compiler keeps in registers.
            let mut acc = [[0.0f64; COLS]; ROWS];
            let strip = &panel[m * NB * COLS..(m + 1) * NB * COLS];
            for k in kb..k1 {
                let kk = k - k0;
                let pk: &[f64; COLS] = strip[kk * COLS..(kk + 1) * COLS].try_into().expect("COLS");
                for (acc_r, a_r) in acc.iter_mut().zip(&a) {
                    let ar = a_r[kk];
                    for c in 0..COLS {
                        acc_r[c] = if FUSED {
                            ar.mul_add(pk[c], acc_r[c])
                        } else {
                            acc_r[c] + ar * pk[c]
                        };
                    }
                }
            }
            for (r, acc_r) in acc.iter().enumerate().take(nr) {
                let at = (r0 + r) * s + (j - (i0 + r));
                let out: &mut [f64; COLS] = (&mut rows[at..at + COLS]).try_into().expect("COLS");
                for c in 0..COLS {
                    out[c] -= acc_r[c];
                }
            }
        }
        r0 += nr;
    }
}

#[cfg(test)]
#[path = "band_tests.rs"]
mod tests;
