//! Unit tests of the terrain jets: closed forms against automatic differentiation, the Taylor expansion to third order, domains and shifts.

use super::*;
use num_dual::{DualNum, HyperHyperDual64};

#[test]
fn a_shifted_terrain_is_the_terrain_translated() {
    let bowl = AnalyticTerrain::paper_bowl();
    // The bowl moved to survey coordinates: the map's frame has it at
    // (x + 500 000, y + 4 100 000), 1000 m up; the robot's frame sits
    // at that offset.
    let offset = [500_000.0, 4_100_000.0, 1000.0];
    let moved = Shifted {
        terrain: Shifted {
            terrain: bowl.clone(),
            offset: [-offset[0], -offset[1], -offset[2]],
        },
        offset,
    };
    for (x, y) in [(0.3, -1.2), (2.0, 0.5)] {
        let (a, b) = (bowl.jet(x, y).unwrap(), moved.jet(x, y).unwrap());
        // Equal but for the rounding of x + 500 000 (1e-10 m).
        assert!((a.h - b.h).abs() < 1e-9, "{a:?} {b:?}");
        assert!((a.hxy - b.hxy).abs() < 1e-9 && (a.hxxx - b.hxxx).abs() < 1e-9);
    }
    let plane = Shifted {
        terrain: AnalyticTerrain::Plane { height: 2.0 },
        offset: [1.0, 2.0, 0.5],
    };
    assert_eq!(plane.jet(0.0, 0.0).unwrap().h, 1.5);
    assert!(matches!(
        plane.jet(f64::NAN, 0.0),
        Err(TerrainError::NonFinite { .. })
    ));
}

/// Height of each terrain written once, generically, for the AD oracle.
fn height<D: DualNum<Primitive = f64> + Copy>(t: &AnalyticTerrain, x: D, y: D) -> D {
    match t {
        AnalyticTerrain::Plane { height } => x * 0.0 + *height,
        AnalyticTerrain::InclinedPlane {
            height,
            slope_x,
            slope_y,
        } => x * *slope_x + y * *slope_y + *height,
        AnalyticTerrain::SinusoidalHills {
            amplitude,
            wavelength_x,
            wavelength_y,
            phase_x,
            phase_y,
        } => {
            (x * (TAU / wavelength_x) + *phase_x).sin()
                * (y * (TAU / wavelength_y) + *phase_y).sin()
                * *amplitude
        }
        AnalyticTerrain::GaussianBumps { bumps } => {
            let mut s = x * 0.0;
            for b in bumps {
                let u = x - b.x0;
                let v = y - b.y0;
                s += ((u * u + v * v) / (-b.width * b.width) + b.offset).exp() * b.amplitude;
            }
            s
        }
    }
}

/// One hyper-hyper-dual evaluation: infinitesimal i runs along y where
/// `along_y[i]`, else along x, so eps1eps2eps3 is the matching third partial.
fn ad_partial(t: &AnalyticTerrain, x: f64, y: f64, along_y: [bool; 3]) -> HyperHyperDual64 {
    let sx = |d: bool| if d { 0.0 } else { 1.0 };
    let sy = |d: bool| 1.0 - sx(d);
    let [a, b, c] = along_y;
    let xd = HyperHyperDual64::new(x, sx(a), sx(b), sx(c), 0.0, 0.0, 0.0, 0.0);
    let yd = HyperHyperDual64::new(y, sy(a), sy(b), sy(c), 0.0, 0.0, 0.0, 0.0);
    height(t, xd, yd)
}

fn terrains() -> Vec<AnalyticTerrain> {
    vec![
        AnalyticTerrain::paper_crater(),
        AnalyticTerrain::paper_bowl(),
        AnalyticTerrain::Plane { height: 0.3 },
        AnalyticTerrain::InclinedPlane {
            height: 0.1,
            slope_x: 0.2,
            slope_y: -0.15,
        },
        AnalyticTerrain::SinusoidalHills {
            amplitude: 0.2,
            wavelength_x: 3.0,
            wavelength_y: 4.5,
            phase_x: 0.3,
            phase_y: -0.7,
        },
        AnalyticTerrain::GaussianBumps {
            bumps: vec![
                GaussianBump {
                    amplitude: 0.5,
                    offset: 0.0,
                    width: 1.2,
                    x0: 0.5,
                    y0: -0.3,
                },
                GaussianBump {
                    amplitude: -0.3,
                    offset: 0.2,
                    width: 0.7,
                    x0: -1.0,
                    y0: 0.8,
                },
            ],
        },
    ]
}

#[test]
fn closed_form_jets_match_automatic_differentiation() {
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-11 * (1.0 + b.abs()),
            "{what}: closed form {a} vs AD {b}"
        );
    };
    for t in terrains() {
        for &(x, y) in &[
            (0.0, 0.0),
            (-0.5, -0.5),
            (0.7, -1.3),
            (3.0, 6.0),
            (-2.2, 0.4),
        ] {
            let j = t.jet(x, y).unwrap();
            let (f, t_) = (false, true);
            // xxx: eps1 = eps2 = eps3 = x
            let xxx = ad_partial(&t, x, y, [f, f, f]);
            close(j.h, xxx.re, "h");
            close(j.hx, xxx.eps1, "hx");
            close(j.hxx, xxx.eps1eps2, "hxx");
            close(j.hxxx, xxx.eps1eps2eps3, "hxxx");
            let xxy = ad_partial(&t, x, y, [f, f, t_]);
            close(j.hy, xxy.eps3, "hy");
            close(j.hxy, xxy.eps1eps3, "hxy");
            close(j.hxxy, xxy.eps1eps2eps3, "hxxy");
            let xyy = ad_partial(&t, x, y, [f, t_, t_]);
            close(j.hyy, xyy.eps2eps3, "hyy");
            close(j.hxyy, xyy.eps1eps2eps3, "hxyy");
            let yyy = ad_partial(&t, x, y, [t_, t_, t_]);
            close(j.hyyy, yyy.eps1eps2eps3, "hyyy");
        }
    }
}

#[test]
fn taylor_expansion_is_exact_to_third_order() {
    let t = AnalyticTerrain::paper_crater();
    let j0 = t.jet(0.4, -0.3).unwrap();
    for &s in &[1e-2, 5e-3] {
        let j1 = t.jet(0.4 + s, -0.3 - 0.5 * s).unwrap();
        let p = j0.taylor(s, -0.5 * s);
        // height error is fourth order, gradient third, Hessian second
        assert!((p.h - j1.h).abs() < 10.0 * s.powi(4));
        assert!((p.hx - j1.hx).abs() < 20.0 * s.powi(3));
        assert!((p.hxx - j1.hxx).abs() < 50.0 * s.powi(2));
    }
}

#[test]
fn bounded_terrain_reports_outside_domain() {
    let t = Bounded {
        terrain: AnalyticTerrain::paper_bowl(),
        domain: Domain {
            x_min: -1.0,
            x_max: 1.0,
            y_min: -2.0,
            y_max: 2.0,
        },
    };
    assert!(t.jet(0.5, 1.5).is_ok());
    let err = t.jet(1.5, 0.0).unwrap_err();
    assert!(matches!(err, TerrainError::OutsideDomain { .. }));
    assert!(err.to_string().contains("outside"));
    assert!(matches!(
        AnalyticTerrain::paper_bowl().jet(f64::NAN, 0.0),
        Err(TerrainError::NonFinite { .. })
    ));
}
