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
        .x_label_formatter(&|x| {
            let p = 100.0 * (1.0 - 1.0 / x);
            if p < 99.0 {
                format!("{p:.0}%")
            } else {
                format!("{p}%")
            }
        })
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
