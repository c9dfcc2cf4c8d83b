//! SVG pictures of a run: the terrain with the path (the paper's Fig 3/4,
//! top) and the error components over time (Fig 3/4, bottom).

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::prelude::*;
use rollo_model::control::Law;
use rollo_model::simulation::{Sample, Scenario};
use rollo_model::terrain::Terrain;

fn err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> anyhow::Error + '_ {
    move |e| anyhow!("drawing {}: {e}", path.display())
}

/// The reference path (x, y) of a trajectory law over the run, if any.
fn reference_path(scenario: &Scenario) -> Option<Vec<(f64, f64)>> {
    match &scenario.law {
        Law::Trajectory { reference, .. } => Some(
            (0..=1000)
                .map(|i| {
                    let t = scenario.duration * i as f64 / 1000.0;
                    let th = reference.at(t).theta;
                    (th.x, th.y)
                })
                .collect(),
        ),
        Law::AngularVelocity { .. } => None,
    }
}

/// terrain.svg: a 3D view of the terrain with the actual (red) and reference
/// (blue) paths, and a top view coloured by height.
pub fn terrain_with_path(path: &Path, scenario: &Scenario, samples: &[Sample]) -> Result<()> {
    let e = err(path);
    let reference = reference_path(scenario);
    let mut pts: Vec<(f64, f64)> = samples.iter().map(|s| (s.contact.x, s.contact.y)).collect();
    if let Some(r) = &reference {
        pts.extend(r.iter().copied());
    }
    let (mut x0, mut x1, mut y0, mut y1) = pts.iter().fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), p| (a.min(p.0), b.max(p.0), c.min(p.1), d.max(p.1)),
    );
    let pad = 0.15 * (x1 - x0).max(y1 - y0).max(0.5);
    x0 -= pad;
    x1 += pad;
    y0 -= pad;
    y1 += pad;
    let height = |x: f64, y: f64| scenario.terrain.jet(x, y).map(|j| j.h).unwrap_or(f64::NAN);
    let n = 48;
    let grid: Vec<f64> = (0..=n).map(|i| i as f64 / n as f64).collect();
    let (mut h0, mut h1) = (f64::INFINITY, f64::NEG_INFINITY);
    for &u in &grid {
        for &v in &grid {
            let h = height(x0 + u * (x1 - x0), y0 + v * (y1 - y0));
            if h.is_finite() {
                h0 = h0.min(h);
                h1 = h1.max(h);
            }
        }
    }
    if h1 - h0 < 1e-6 {
        h0 -= 0.5;
        h1 += 0.5;
    }

    let root = SVGBackend::new(path, (1400, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (left, right) = root.split_horizontally(760);
    let title = if reference.is_some() {
        format!(
            "{}: terrain and contact path (red: actual, blue: reference)",
            scenario.name
        )
    } else {
        format!("{}: terrain and contact path", scenario.name)
    };
    root.titled(&title, ("sans-serif", 20)).map_err(&e)?;

    let mut chart = ChartBuilder::on(&left)
        .margin(30)
        .build_cartesian_3d(x0..x1, h0..h1, y0..y1)
        .map_err(&e)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.6;
        p.yaw = 0.7;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .light_grid_style(BLACK.mix(0.1))
        .max_light_lines(3)
        .x_formatter(&|v| format!("x {v:.1}"))
        .z_formatter(&|v| format!("y {v:.1}"))
        .draw()
        .map_err(&e)?;
    let xs: Vec<f64> = grid.iter().map(|u| x0 + u * (x1 - x0)).collect();
    let ys: Vec<f64> = grid.iter().map(|v| y0 + v * (y1 - y0)).collect();
    chart
        .draw_series(
            SurfaceSeries::xoz(xs.iter().copied(), ys.iter().copied(), &height).style_func(
                &|h: &f64| {
                    let f = ((h - h0) / (h1 - h0)).clamp(0.0, 1.0);
                    ViridisRGB::get_color(f).mix(0.45).filled()
                },
            ),
        )
        .map_err(&e)?;
    let lift = 0.01 * (h1 - h0);
    chart
        .draw_series(LineSeries::new(
            samples
                .iter()
                .map(|s| (s.contact.x, s.contact.z + lift, s.contact.y)),
            RED.stroke_width(3),
        ))
        .map_err(&e)?;
    if let Some(r) = &reference {
        chart
            .draw_series(LineSeries::new(
                r.iter().map(|&(x, y)| (x, height(x, y) + lift, y)),
                BLUE.stroke_width(1),
            ))
            .map_err(&e)?;
    }

    let mut top = ChartBuilder::on(&right)
        .margin(30)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(&e)?;
    top.configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .disable_mesh()
        .draw()
        .map_err(&e)?;
    let m = 60;
    let (dx, dy) = ((x1 - x0) / m as f64, (y1 - y0) / m as f64);
    top.draw_series(
        (0..m)
            .flat_map(|i| (0..m).map(move |j| (i, j)))
            .map(|(i, j)| {
                let (xa, ya) = (x0 + i as f64 * dx, y0 + j as f64 * dy);
                let h = height(xa + 0.5 * dx, ya + 0.5 * dy);
                let f = ((h - h0) / (h1 - h0)).clamp(0.0, 1.0);
                Rectangle::new(
                    [(xa, ya), (xa + dx, ya + dy)],
                    ViridisRGB::get_color(f).mix(0.6).filled(),
                )
            }),
    )
    .map_err(&e)?;
    top.draw_series(LineSeries::new(
        samples.iter().map(|s| (s.contact.x, s.contact.y)),
        RED.stroke_width(3),
    ))
    .map_err(&e)?;
    if let Some(r) = &reference {
        top.draw_series(LineSeries::new(r.iter().copied(), BLUE.stroke_width(1)))
            .map_err(&e)?;
    }
    if let Some(s) = samples.first() {
        top.draw_series(std::iter::once(Circle::new(
            (s.contact.x, s.contact.y),
            5,
            BLACK.filled(),
        )))
        .map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

/// errors.svg: the error components against time.
pub fn errors(path: &Path, scenario: &Scenario, samples: &[Sample]) -> Result<()> {
    let e = err(path);
    let (names, unit) = match scenario.law {
        Law::AngularVelocity { .. } => (["e_x = ω_dx − ω_x", "e_y", "e_z"], "rad/s"),
        Law::Trajectory { .. } => (["e_x = x_d − x_C (m)", "e_y (m)", "e_ψ (rad)"], "m, rad"),
    };
    let t1 = samples.last().map_or(1.0, |s| s.t.max(1e-3));
    let (lo, hi) = samples.iter().fold((0.0f64, 0.0f64), |(a, b), s| {
        (a.min(s.error.min()), b.max(s.error.max()))
    });
    let span = (hi - lo).max(1e-9);
    let root = SVGBackend::new(path, (1000, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{}: tracking error ({unit})", scenario.name),
            ("sans-serif", 20),
        )
        .margin(20)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t1, (lo - 0.05 * span)..(hi + 0.05 * span))
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(format!("error ({unit})"))
        .draw()
        .map_err(&e)?;
    let colours = [RED, GREEN, BLUE];
    for k in 0..3 {
        let c = colours[k];
        chart
            .draw_series(LineSeries::new(
                samples.iter().map(|s| (s.t, s.error[k])),
                c.stroke_width(2),
            ))
            .map_err(&e)?
            .label(names[k])
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()
        .map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

/// The scene the live view sends (`rollo_scene::Scene`) as a picture: the
/// terrain mesh (wireframe, coloured by height), the reference (blue) and
/// actual (red) paths, the sphere as three great circles of its body frame
/// (so its orientation shows), the contact point and the arrows.
pub fn scene_svg(
    path: &Path,
    title: &str,
    scene: &rollo_scene::Scene,
    bounds: rollo_scene::Bounds,
) -> Result<()> {
    use nalgebra::Vector3;
    let e = err(path);
    let rgb = |c: rollo_scene::Rgba| {
        RGBColor(
            (c.0[0] * 255.0) as u8,
            (c.0[1] * 255.0) as u8,
            (c.0[2] * 255.0) as u8,
        )
    };
    let mut zs: Vec<f64> = scene
        .terrain
        .iter()
        .flat_map(|m| m.vertices.iter().map(|v| v[2]))
        .chain(scene.balls.iter().map(|b| b.centre[2] + b.radius))
        .chain(scene.arrows.iter().flat_map(|a| [a.from[2], a.to[2]]))
        .collect();
    zs.retain(|z| z.is_finite());
    let (z0, z1) = zs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &z| {
            (a.min(z), b.max(z))
        });
    let (z0, z1) = if z1 - z0 < 1e-6 {
        (z0 - 0.5, z0 + 0.5)
    } else {
        (z0, z1)
    };
    let root = SVGBackend::new(path, (1000, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(&e)?;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .build_cartesian_3d(bounds.x[0]..bounds.x[1], z0..z1, bounds.y[0]..bounds.y[1])
        .map_err(&e)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.55;
        p.yaw = 0.75;
        p.scale = 0.9;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .light_grid_style(BLACK.mix(0.05))
        .max_light_lines(3)
        .x_formatter(&|v| format!("x {v:.1}"))
        .z_formatter(&|v| format!("y {v:.1}"))
        .draw()
        .map_err(&e)?;
    // World (x, y, z up) to the chart's (x, height, y).
    let at = |p: [f64; 3]| (p[0], p[2], p[1]);
    if let Some(m) = &scene.terrain
        && let Some(n) = m.grid
    {
        // The grid's rows and columns: a light picture of the same mesh.
        let wire = RGBColor(110, 140, 110).mix(0.45);
        for k in 0..n {
            let row: Vec<_> = (0..n).map(|i| at(m.vertices[k * n + i])).collect();
            let col: Vec<_> = (0..n).map(|j| at(m.vertices[j * n + k])).collect();
            chart
                .draw_series([PathElement::new(row, wire), PathElement::new(col, wire)])
                .map_err(&e)?;
        }
    } else if let Some(m) = &scene.terrain {
        for t in &m.triangles {
            let c = m.colors[t[0] as usize];
            let pts: Vec<_> = t
                .iter()
                .chain(std::iter::once(&t[0]))
                .map(|&i| at(m.vertices[i as usize]))
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(pts, rgb(c).mix(0.35))))
                .map_err(&e)?;
        }
    }
    for l in &scene.lines {
        chart
            .draw_series(LineSeries::new(
                l.points.iter().map(|&p| at(p)),
                rgb(l.color).stroke_width(3),
            ))
            .map_err(&e)?;
    }
    for b in &scene.balls {
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            b.orientation[0],
            b.orientation[1],
            b.orientation[2],
            b.orientation[3],
        ));
        let c = Vector3::from(b.centre);
        // Three great circles: the body's yz, zx and xy planes.
        for (u, v) in [(1, 2), (2, 0), (0, 1)] {
            let pts: Vec<_> = (0..=48)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / 48.0;
                    let local = Vector3::ith(u, a.cos()) + Vector3::ith(v, a.sin());
                    let p = c + q * local * b.radius;
                    at([p.x, p.y, p.z])
                })
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    pts,
                    rgb(b.color).stroke_width(2),
                )))
                .map_err(&e)?;
        }
    }
    for a in &scene.arrows {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![at(a.from), at(a.to)],
                rgb(a.color).stroke_width(3),
            )))
            .map_err(&e)?;
        chart
            .draw_series(std::iter::once(Circle::new(
                at(a.to),
                3,
                rgb(a.color).filled(),
            )))
            .map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

/// The label of the percentile axis at x = 1/(1 − p), as people write
/// percentiles: `50%`, `99%`, `99.9%`, `99.99%` — as many decimals as the
/// nines need, never a floating-point tail (`99.99900000000001%`).
pub fn percentile_label(x: f64) -> String {
    let p = 100.0 * (1.0 - 1.0 / x);
    let decimals = (x.log10() - 1e-9).ceil().max(2.0) as usize - 2;
    let s = format!("{p:.decimals$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    format!("{s}%")
}

/// latency.svg: latency against percentile, the HdrHistogram convention:
/// x is 1/(1 − p) on a log scale (labelled as percentiles), y is µs on a log
/// scale, with the period drawn as the budget line.
pub fn latency_percentiles(
    path: &Path,
    title: &str,
    series: &[(&str, &rollo_runtime::histogram::Latency)],
    budget_us: f64,
) -> Result<()> {
    let e = err(path);
    let curves: Vec<(&str, Vec<(f64, f64)>)> = series
        .iter()
        .map(|(name, h)| (*name, h.percentile_curve()))
        .collect();
    let ymax = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| p.1))
        .fold(budget_us, f64::max)
        * 1.5;
    let ymin = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| p.1))
        .fold(f64::INFINITY, f64::min)
        .clamp(0.1, budget_us)
        * 0.7;
    let root = SVGBackend::new(path, (1000, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(20)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((1.0f64..1e6f64).log_scale(), (ymin..ymax).log_scale())
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .y_desc("latency (µs)")
        .x_label_formatter(&|x| percentile_label(*x))
        .draw()
        .map_err(&e)?;
    let colours = [
        RED,
        BLUE,
        GREEN,
        MAGENTA,
        BLACK,
        CYAN,
        RGBColor(255, 140, 0),
        RGBColor(128, 0, 128),
    ];
    for (i, (name, c)) in curves.iter().enumerate() {
        let col = colours[i % colours.len()];
        chart
            .draw_series(LineSeries::new(c.iter().copied(), col.stroke_width(2)))
            .map_err(&e)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    chart
        .draw_series(LineSeries::new(
            [(1.0, budget_us), (1e6, budget_us)],
            BLACK.mix(0.5).stroke_width(1),
        ))
        .map_err(&e)?
        .label(format!("period {budget_us} µs"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.5)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()
        .map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::percentile_label;

    #[test]
    fn percentiles_are_labelled_as_people_write_them() {
        for (x, label) in [
            (1.0, "0%"),
            (2.0, "50%"),
            (10.0, "90%"),
            (20.0, "95%"),
            (100.0, "99%"),
            (200.0, "99.5%"),
            (1000.0, "99.9%"),
            (2000.0, "99.95%"),
            (1e4, "99.99%"),
            (1e5, "99.999%"),
            (1e6, "99.9999%"),
        ] {
            assert_eq!(percentile_label(x), label, "x = {x}");
        }
    }
}
