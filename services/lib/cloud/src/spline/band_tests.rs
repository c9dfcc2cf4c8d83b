//! Unit tests of the banded solver.

use super::*;

/// A random symmetric positive-definite stencil matrix on a grid.
fn matrix(nx: usize, ny: usize, seed: u64) -> (Stencil, Stencil) {
    let stride = nx + 3;
    let n = stride * (ny + 3);
    let mut a = Stencil::new(n, stride);
    let mut state = seed;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    // Sums of outer products of 4 × 4 patches (a normal matrix).
    for _ in 0..(3 * n) {
        let (ci, cj) = ((rnd() * nx as f64) as usize, (rnd() * ny as f64) as usize);
        let w: Vec<(usize, f64)> = (0..16)
            .map(|q| ((cj + q / 4) * stride + ci + q % 4, rnd() - 0.3))
            .collect();
        for (x, &(ia, wa)) in w.iter().enumerate() {
            for &(ib, wb) in &w[x..] {
                a.add(ia, ib, wa * wb);
            }
        }
    }
    let mut pen = Stencil::new(n, stride);
    for i in 0..n {
        pen.add(i, i, 1.0);
    }
    (a, pen)
}

/// The dense Cholesky solve of (a + λ pen) x = b, the reference.
fn dense_solve(a: &Stencil, pen: &Stencil, lambda: f64, b: &[f64]) -> Vec<f64> {
    let n = a.n;
    let mut m = vec![0.0; n * n];
    for (j, col) in (0..n).map(|j| {
        let mut e = vec![0.0; n];
        e[j] = 1.0;
        (j, a.mul_with(pen, lambda, &e))
    }) {
        for i in 0..n {
            m[i * n + j] = col[i];
        }
    }
    for k in 0..n {
        let d = m[k * n + k].sqrt();
        for i in k..n {
            m[i * n + k] /= d;
        }
        for j in k + 1..n {
            for i in j..n {
                m[i * n + j] -= m[i * n + k] * m[j * n + k];
            }
        }
    }
    let mut y = b.to_vec();
    for i in 0..n {
        for k in 0..i {
            y[i] -= m[i * n + k] * y[k];
        }
        y[i] /= m[i * n + i];
    }
    for i in (0..n).rev() {
        for k in i + 1..n {
            y[i] -= m[k * n + i] * y[k];
        }
        y[i] /= m[i * n + i];
    }
    y
}

#[test]
fn the_blocked_band_factor_solves_as_a_dense_cholesky() {
    // Grids whose band (3 · stride + 4) is shorter and longer than a
    // block, whose rows are no multiple of the tiles, and long enough
    // for the update to be split between threads.
    for (nx, ny, seed) in [(2, 2, 1), (5, 3, 2), (9, 7, 3), (40, 6, 4), (13, 30, 5)] {
        let (a, pen) = matrix(nx, ny, seed);
        let b: Vec<f64> = (0..a.n).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
        let x = a.solve_with(&pen, 0.1, &b).expect("positive definite");
        let want = dense_solve(&a, &pen, 0.1, &b);
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = x
            .iter()
            .zip(&want)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(err <= 1e-10 * scale, "{nx} × {ny}: {err:e} of {scale:e}");
    }
}

/// `cargo test --release -p rollo-cloud factor_speed -- --ignored
/// --nocapture`: a tiled fit's tile (64 + 2 · 24 cells a side).
#[test]
#[ignore = "a timing, not a test"]
fn factor_speed() {
    let (a, pen) = matrix(112, 112, 3);
    let w = 3 * (112 + 3) + 4;
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let f = a.factor_with(&pen, 0.1, 1).unwrap();
        let s = t.elapsed().as_secs_f64();
        let fma = a.n as f64 * (w * w) as f64 / 2.0;
        let b: Vec<f64> = (0..a.n).map(|i| (i as f64 * 0.37).sin()).collect();
        let t = std::time::Instant::now();
        for _ in 0..10 {
            std::hint::black_box(f.solve(&b));
        }
        let solve = t.elapsed().as_secs_f64() / 10.0;
        println!(
            "n {} w {w}: factor {s:.3} s, {:.2} GFMA/s; solve {:.2} ms",
            a.n,
            fma / s / 1e9,
            solve * 1e3
        );
        drop(f);
    }
}

#[test]
fn refinement_on_a_nearby_factor_reaches_the_direct_solution() {
    let (a, pen) = matrix(20, 20, 9);
    let b: Vec<f64> = (0..a.n).map(|i| (i as f64 * 0.37).sin()).collect();
    let f = a.factor_with(&pen, 0.1, 1).unwrap();
    // The matrix with a few patches' products taken out (points dropped).
    let (mut a2, _) = matrix(20, 20, 9);
    for i in [30, 200, 333] {
        a2.add(i, i, -0.2 * a2.diag(i));
        a2.add(i, i + 1, 0.05);
    }
    let direct = a2.solve_with(&pen, 0.1, &b).unwrap();
    let (x, it) = refine(&a2, &pen, 0.1, &b, &f, 1e-13, 40).unwrap();
    assert!(it > 0 && it < 20, "{it} iterations");
    let err = x
        .iter()
        .zip(&direct)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(err < 1e-10, "{err:e}");
}
