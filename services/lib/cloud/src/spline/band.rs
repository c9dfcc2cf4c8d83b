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
    pub(super) fn solve_with(&self, pen: &Stencil, lambda: f64, b: &[f64]) -> Option<Vec<f64>> {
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
        if !factor(&mut u, n, w) {
            return None;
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

/// Factors the band in place (U of A = UᵀU, rows contiguous, half-bandwidth
/// `w`); false if not positive definite.
///
/// Blocked by [`NB`] pivots: a block's pivots update their own rows at
/// once, then the rows below them that they reach, each row once per block
/// while it is in L1 and the block's rows in L2 (the unblocked update swept
/// the whole w × w band triangle from memory for every pivot). Those rows
/// are independent: split between the processor's cores (the fit is an
/// offline tool, not a process of the set). The row updates run with AVX2
/// and FMA when the processor has them (detected once), else the
/// compiler's baseline.
fn factor(u: &mut [f64], n: usize, w: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    let fma =
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    let fma = false;
    let threads = std::thread::available_parallelism()
        .map_or(1, |t| t.get())
        .min(8);
    let mut k0 = 0;
    while k0 < n {
        let k1 = (k0 + NB).min(n);
        for k in k0..k1 {
            let pivot = u[k * w];
            if pivot.is_nan() || pivot <= 0.0 || !pivot.is_finite() {
                return false;
            }
            let r = pivot.sqrt();
            let top = (n - k).min(w);
            u[k * w] = r;
            for d in 1..top {
                u[k * w + d] /= r;
            }
            let (head, tail) = u.split_at_mut((k + 1) * w);
            let uk = &head[k * w..k * w + top];
            for i in k + 1..k1.min(k + top) {
                let di = i - k;
                let row = &mut tail[(i - k - 1) * w..(i - k - 1) * w + (top - di)];
                for (x, &v) in row.iter_mut().zip(&uk[di..top]) {
                    *x -= uk[di] * v;
                }
            }
        }
        // The rows past the block that its pivots reach, split by core
        // when there are enough of them to pay for a thread.
        let (head, tail) = u.split_at_mut(k1 * w);
        let last = (k1 - 1 + w).min(n);
        let rows = last.saturating_sub(k1);
        let head = &*head;
        if threads > 1 && rows >= 128 {
            // A row's work falls off about linearly past the block (fewer
            // pivots reach it, over shorter spans): equal shares of that
            // triangle end at rows · (1 − √(1 − m/t)).
            std::thread::scope(|sc| {
                let mut rest = &mut tail[..rows * w];
                let mut done = 0;
                for m in 1..=threads {
                    let end = if m == threads {
                        rows
                    } else {
                        let f = 1.0 - (1.0 - m as f64 / threads as f64).sqrt();
                        ((rows as f64 * f).round() as usize).clamp(done, rows)
                    };
                    let (mine, others) = std::mem::take(&mut rest).split_at_mut((end - done) * w);
                    rest = others;
                    let start = k1 + done;
                    sc.spawn(move || trailing(fma, head, mine, start, k0, k1, n, w));
                    done = end;
                }
            });
        } else {
            trailing(fma, head, &mut tail[..rows * w], k1, k0, k1, n, w);
        }
        k0 = k1;
    }
    true
}

/// Pivots per block of the factorization.
const NB: usize = 24;

/// Rows `first..` (`rows`, contiguous, `w` each) less the products of the
/// block's pivots `k0..k1` (their rows in `head`).
#[allow(clippy::too_many_arguments)]
fn trailing(
    fma: bool,
    head: &[f64],
    rows: &mut [f64],
    first: usize,
    k0: usize,
    k1: usize,
    n: usize,
    w: usize,
) {
    #[cfg(target_arch = "x86_64")]
    if fma {
        // SAFETY: `fma` is true only when the processor has AVX2 and FMA,
        // all that calling a function compiled for them needs.
        #[allow(unsafe_code)]
        unsafe {
            trailing_fma(head, rows, first, k0, k1, n, w)
        };
        return;
    }
    let _ = fma;
    trailing_body::<false>(head, rows, first, k0, k1, n, w);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn trailing_fma(
    head: &[f64],
    rows: &mut [f64],
    first: usize,
    k0: usize,
    k1: usize,
    n: usize,
    w: usize,
) {
    trailing_body::<true>(head, rows, first, k0, k1, n, w);
}

/// The row updates; `FUSED`: with fused multiply-adds (only where the
/// processor has them: elsewhere `mul_add` is a slow library call).
#[inline(always)]
fn trailing_body<const FUSED: bool>(
    head: &[f64],
    rows: &mut [f64],
    first: usize,
    k0: usize,
    k1: usize,
    n: usize,
    w: usize,
) {
    let reach = |k: usize| (n - k).min(w);
    for (r, row_i) in rows.chunks_exact_mut(w).enumerate() {
        let i = first + r;
        // Row i's entries from column i on, less U(k, i) U(k, ·) for the
        // block's pivots k that reach it: four pivots at a time (one load
        // and store of the row per four products), then singly.
        let mut k = k0.max((i + 1).saturating_sub(w));
        while k < k1 {
            if k + 4 <= k1 && (0..4).all(|q| i - (k + q) < reach(k + q)) {
                let part = |q: usize| {
                    let r = &head[(k + q) * w + (i - k - q)..(k + q) * w + reach(k + q)];
                    (r[0], r)
                };
                let (p0, p1, p2, p3) = (part(0), part(1), part(2), part(3));
                let common = p0.1.len().min(p1.1.len()).min(p2.1.len()).min(p3.1.len());
                axpy4_inline::<FUSED>(
                    &mut row_i[..common],
                    [-p0.0, -p1.0, -p2.0, -p3.0],
                    [
                        &p0.1[..common],
                        &p1.1[..common],
                        &p2.1[..common],
                        &p3.1[..common],
                    ],
                );
                for (f, r) in [p0, p1, p2, p3] {
                    axpy_inline::<FUSED>(&mut row_i[common..r.len()], -f, &r[common..]);
                }
                k += 4;
                continue;
            }
            let top = reach(k);
            let di = i - k;
            if di < top {
                let uk = &head[k * w..k * w + top];
                axpy_inline::<FUSED>(&mut row_i[..top - di], -uk[di], &uk[di..top]);
            }
            k += 1;
        }
    }
}

/// y += a x (inlined into each compilation of the row updates).
#[inline(always)]
fn axpy_inline<const FUSED: bool>(y: &mut [f64], a: f64, x: &[f64]) {
    for (y, &x) in y.iter_mut().zip(x) {
        *y = if FUSED { a.mul_add(x, *y) } else { *y + a * x };
    }
}

/// y += a₀x₀ + a₁x₁ + a₂x₂ + a₃x₃ (the slices of one length).
#[inline(always)]
fn axpy4_inline<const FUSED: bool>(y: &mut [f64], a: [f64; 4], x: [&[f64]; 4]) {
    let n = y.len();
    let (x0, x1, x2, x3) = (&x[0][..n], &x[1][..n], &x[2][..n], &x[3][..n]);
    for j in 0..n {
        y[j] = if FUSED {
            // Two chains of two, so the latency of one does not wait on
            // the other.
            let p = a[1].mul_add(x1[j], a[0] * x0[j]);
            let q = a[3].mul_add(x3[j], a[2].mul_add(x2[j], y[j]));
            p + q
        } else {
            y[j] + (a[0] * x0[j] + a[1] * x1[j]) + (a[2] * x2[j] + a[3] * x3[j])
        };
    }
}
