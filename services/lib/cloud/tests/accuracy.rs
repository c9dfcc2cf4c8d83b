//! Jets of maps fitted to clouds sampled from the paper's crater and bowl,
//! against the analytic jets, within derived tolerances.
//!
//! **Approximation (bias) bound.** For a cubic spline on uniform knots of
//! spacing h, the error of the k-th derivative is at most
//! C_k h^{4−k} max|f⁗| with C₀ = 5/384, C₁ = 1/24, C₂ = 3/8, C₃ = 1 (Hall &
//! Meyer 1976, interpolation). For the tensor product we allow the factor 3
//! of a projector of norm ≤ 2 applied after the 1-D error, and the norms of
//! the vector quantities √2 (gradient), 2 (Hessian, Frobenius with the mixed
//! term twice) and 2 (the four third derivatives). For a Gaussian bump
//! A e^{o − r²/w²}, max|f⁗| = 12 |A| e^o / w⁴ (on the centre line).
//!
//! **Noise bound (RMS).** Unsmoothed least squares with p coefficients and N
//! points leaves the fitted values with mean variance σ² p/N, hence
//! coefficients with σ_c² = σ² (p/N)/S̄₀², S̄₀ = ∫Σb_i² = 151/315 the 1-D
//! basis energy. The k-th derivatives then have RMS at most σ_c/h^k times
//! √(Σ over the components of S_a S_b), S_k = max_t Σ_i (b_i^{(k)})²: S₀ = ½,
//! S₁ = 13/16, S₂ = 6, S₃ = 20. Smoothing only lowers that variance; its bias
//! is bounded by the discrepancy principle (the fit stays within the noise of
//! the data), which we do not credit separately: the noisy tolerance is the
//! bias bound plus the noise bound.
//!
//! The uncertainty the map reports must not be overconfident: the RMS height
//! error stays below the mean σ_h it claims.

use rollo_cloud::spline::{FitOptions, SplineMap, fit};
use rollo_cloud::{CheckReport, SampleOptions, check, sample};
use rollo_model::terrain::{AnalyticTerrain, Terrain, TerrainError};

const C: [f64; 4] = [5.0 / 384.0, 1.0 / 24.0, 3.0 / 8.0, 1.0];
const NORM: [f64; 4] = [1.0, std::f64::consts::SQRT_2, 2.0, 2.0];
const S: [f64; 4] = [0.5, 13.0 / 16.0, 6.0, 20.0];
const S0_MEAN: f64 = 151.0 / 315.0;

fn options(spacing: f64, extent: [f64; 4], noise: f64) -> SampleOptions {
    SampleOptions {
        spacing,
        extent,
        noise_std: noise,
        holes: vec![],
        outlier_fraction: 0.0,
        outlier_offset: 0.0,
        duplicate_fraction: 0.0,
        seed: 1,
    }
}

/// √(Σ_{a+b=k} S_a S_b · multiplicity): the component sums of the k-th derivatives.
fn component_energy(k: usize) -> f64 {
    match k {
        0 => S[0] * S[0],
        1 => 2.0 * S[1] * S[0],
        2 => 2.0 * S[2] * S[0] + 2.0 * S[1] * S[1],
        _ => 2.0 * S[3] * S[0] + 2.0 * S[2] * S[1],
    }
    .sqrt()
}

struct Case {
    name: &'static str,
    terrain: AnalyticTerrain,
    extent: [f64; 4],
    m4: f64,
}

fn cases() -> [Case; 2] {
    [
        Case {
            name: "crater",
            terrain: AnalyticTerrain::paper_crater(),
            extent: [-2.0, 2.0, -2.0, 2.0],
            m4: 12.0 * 1.0f64.exp(),
        },
        Case {
            name: "bowl",
            terrain: AnalyticTerrain::paper_bowl(),
            extent: [-6.5, 6.5, -6.5, 7.5],
            m4: 12.0 * 6.0 * 0.1f64.exp() / 1e4,
        },
    ]
}

fn fit_and_check(case: &Case, spacing: f64, noise: f64) -> (SplineMap, CheckReport, usize) {
    let pts = sample(&case.terrain, &options(spacing, case.extent, noise)).unwrap();
    let (map, _) = fit(&pts, &FitOptions::default()).unwrap();
    let r = check(&map, &case.terrain, case.extent, 0.3, 20_000, 9).unwrap();
    (map, r, pts.len())
}

#[test]
fn jets_of_fitted_maps_agree_with_the_analytic_jets() {
    for case in cases() {
        for spacing in [0.05, 0.1] {
            for noise in [0.0, 0.002] {
                let (map, r, n) = fit_and_check(&case, spacing, noise);
                assert_eq!(
                    r.no_data, 0,
                    "{}: a dense cloud has data everywhere",
                    case.name
                );
                let h = map.h;
                let bias = |k: usize| 3.0 * NORM[k] * C[k] * h.powi(4 - k as i32) * case.m4;
                let p = ((map.nx + 3) * (map.ny + 3)) as f64;
                let sigma_c = noise * (p / n as f64).sqrt() / S0_MEAN;
                let spread = |k: usize| sigma_c * component_energy(k) / h.powi(k as i32);
                let got = [r.height, r.gradient, r.hessian, r.third];
                for (k, e) in got.iter().enumerate() {
                    let label = ["height", "gradient", "Hessian", "third"][k];
                    if noise == 0.0 {
                        assert!(
                            e.max <= bias(k),
                            "{} {spacing} m noiseless: {label} max error {:.3e} > bound {:.3e}",
                            case.name,
                            e.max,
                            bias(k)
                        );
                    } else {
                        let tol = bias(k) + spread(k);
                        assert!(
                            e.rms <= tol,
                            "{} {spacing} m, 2 mm noise: {label} rms error {:.3e} > bound {:.3e}",
                            case.name,
                            e.rms,
                            tol
                        );
                    }
                }
                if noise > 0.0 {
                    assert!(
                        r.height.rms <= r.mean_height_std,
                        "{}: height rms {:.2e} above the claimed σ_h {:.2e}",
                        case.name,
                        r.height.rms,
                        r.mean_height_std
                    );
                    assert!(
                        (map.noise_std / noise - 1.0).abs() < 0.1,
                        "{}: noise estimate {:.3e} for {noise}",
                        case.name,
                        map.noise_std
                    );
                }
            }
        }
    }
}

/// The jet is the derivative of the map's own height (checked by central
/// differences of h, the test's oracle only) and the Hessian is continuous
/// across a knot line, where the third derivatives may jump.
#[test]
fn the_jet_is_the_surfaces_own_derivative_and_c2_across_knots() {
    let case = &cases()[0];
    let (map, _, _) = fit_and_check(case, 0.05, 0.0);
    let d = 1e-5;
    for &(x, y) in &[(0.33, -0.41), (-0.72, 0.15), (1.05, 0.9)] {
        let j = map.jet(x, y).unwrap();
        let h = |x: f64, y: f64| map.jet(x, y).unwrap();
        let fx = (h(x + d, y).h - h(x - d, y).h) / (2.0 * d);
        let fy = (h(x, y + d).h - h(x, y - d).h) / (2.0 * d);
        let fxx = (h(x + d, y).hx - h(x - d, y).hx) / (2.0 * d);
        let fxy = (h(x, y + d).hx - h(x, y - d).hx) / (2.0 * d);
        let fxxx = (h(x + d, y).hxx - h(x - d, y).hxx) / (2.0 * d);
        for (a, b) in [
            (j.hx, fx),
            (j.hy, fy),
            (j.hxx, fxx),
            (j.hxy, fxy),
            (j.hxxx, fxxx),
        ] {
            assert!(
                (a - b).abs() < 1e-6 * (1.0 + a.abs()),
                "{a} vs {b} at ({x}, {y})"
            );
        }
    }
    // A knot line x = x0 + 12 h: value, gradient and Hessian match from both sides.
    let xk = map.x0 + 12.0 * map.h;
    let (l, r) = (
        map.jet(xk - 1e-12, 0.2).unwrap(),
        map.jet(xk + 1e-12, 0.2).unwrap(),
    );
    for (a, b) in [
        (l.h, r.h),
        (l.hx, r.hx),
        (l.hxx, r.hxx),
        (l.hxy, r.hxy),
        (l.hyy, r.hyy),
    ] {
        assert!((a - b).abs() < 1e-8, "C² across the knot: {a} vs {b}");
    }
}

/// Holes have no data (and say so), outliers are found and do not spoil
/// the fit, duplicates change nothing that matters.
#[test]
fn holes_are_no_data_and_outliers_are_dropped() {
    let case = &cases()[0];
    let clean = sample(&case.terrain, &options(0.05, case.extent, 0.002)).unwrap();
    let (clean_map, _) = fit(&clean, &FitOptions::default()).unwrap();
    let clean_check = check(&clean_map, &case.terrain, case.extent, 0.3, 20_000, 9).unwrap();

    let mut o = options(0.05, case.extent, 0.002);
    o.holes = vec![[0.5, 0.5, 0.4]];
    o.outlier_fraction = 0.01;
    o.outlier_offset = 0.5;
    o.duplicate_fraction = 0.1;
    let dirty = sample(&case.terrain, &o).unwrap();
    let (map, rep) = fit(&dirty, &FitOptions::default()).unwrap();
    let expected = (clean.len() as f64 * 0.01) as usize;
    assert!(
        rep.outliers >= expected / 2 && rep.outliers <= 2 * expected + 10,
        "{} outliers found, about {expected} planted",
        rep.outliers
    );
    match map.jet(0.5, 0.5) {
        Err(TerrainError::NoData { points, .. }) => assert!(points < map.min_points),
        other => panic!("the hole's centre has data: {other:?}"),
    }
    assert!(map.jet(-1.0, -1.0).is_ok());
    let r = check(&map, &case.terrain, case.extent, 0.3, 20_000, 9).unwrap();
    assert!(
        r.no_data > 0 && r.no_data < r.points / 10,
        "{} no-data points",
        r.no_data
    );
    assert!(
        r.height.rms < 1.5 * clean_check.height.rms
            && r.hessian.rms < 1.5 * clean_check.hessian.rms,
        "with outliers, holes and duplicates: height {:.2e} / Hessian {:.2e}, clean {:.2e} / {:.2e}",
        r.height.rms,
        r.hessian.rms,
        clean_check.height.rms,
        clean_check.hessian.rms
    );
}

/// A saved map loads to the same surface; a damaged one is refused with
/// the byte named.
#[test]
fn maps_round_trip_and_damage_is_named() {
    let case = &cases()[0];
    let (map, _, _) = fit_and_check(case, 0.1, 0.0);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.rmap");
    map.save(&p).unwrap();
    assert_eq!(SplineMap::load(&p).unwrap(), map);
    let mut b = std::fs::read(&p).unwrap();
    b.truncate(b.len() - 3);
    std::fs::write(&p, &b).unwrap();
    let e = SplineMap::load(&p).unwrap_err().to_string();
    assert!(e.contains("m.rmap: byte") && e.contains("bytes, a"), "{e}");
    b[0] = b'X';
    std::fs::write(&p, &b).unwrap();
    let e = SplineMap::load(&p).unwrap_err().to_string();
    assert!(e.contains("byte 0: not a rollo map"), "{e}");
}
