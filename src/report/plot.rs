//! The report's figures, PNG and SVG each: the learning curves like the paper's Figure 1b (mean grid
//! reward against episode per arm with a ±2 sd band over worlds and the oracle line; below it, the
//! mean regret on a log scale), the regret against the learner's CPU-seconds (`compute`), and the
//! per-grid-target regret maps (`regret_map`). Through plotters; the PNG's text uses the DejaVu Sans font embedded from `assets/`,
//! so no system font library is needed.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Curve, mean, sd};

static FONT: Once = Once::new();

fn register_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../assets/DejaVuSans.ttf"),
        );
    });
}

/// One colour per arm (the ten of the registry's arms before any repeats).
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// A plot that could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The drawing backend failed.
    #[error("drawing the plot: {message}")]
    Draw {
        /// The backend's message.
        message: String,
    },
    /// A file could not be made or renamed.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    curves: &[Curve],
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::Draw {
        message: e.to_string(),
    };
    root.fill(&WHITE).map_err(err)?;
    let (top, bottom) = root.split_vertically(480);
    let max_ep = curves
        .iter()
        .flat_map(|c| c.episodes.last().copied())
        .max()
        .unwrap_or(10) as f64;
    let lows = curves
        .iter()
        .flat_map(|c| c.rewards.iter().map(|r| mean(r) - 2.0 * sd(r)));
    let y_min = lows.fold(-1.0_f64, f64::min).max(-8.0);
    let oracle = curves
        .first()
        .map(|c| mean(&c.oracle))
        .filter(|o| o.is_finite());
    let y_max = oracle.unwrap_or(0.0).max(0.0) + 0.1;
    let mut chart = ChartBuilder::on(&top)
        .caption("Mean grid reward (±2 sd over worlds)", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..max_ep, y_min..y_max)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc("reward")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (i, c) in curves.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let pts: Vec<(f64, f64)> = c
            .episodes
            .iter()
            .zip(&c.rewards)
            .map(|(e, r)| (*e as f64, mean(r)))
            .collect();
        let mut band: Vec<(f64, f64)> = c
            .episodes
            .iter()
            .zip(&c.rewards)
            .map(|(e, r)| (*e as f64, (mean(r) + 2.0 * sd(r)).min(y_max)))
            .collect();
        band.extend(
            c.episodes
                .iter()
                .zip(&c.rewards)
                .rev()
                .map(|(e, r)| (*e as f64, (mean(r) - 2.0 * sd(r)).max(y_min))),
        );
        chart
            .draw_series(std::iter::once(Polygon::new(band, colour.mix(0.15))))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
            .map_err(err)?
            .label(c.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    if let Some(o) = oracle {
        chart
            .draw_series(LineSeries::new(
                vec![(0.0, o), (max_ep, o)],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?
            .label(format!("oracle ({o:.3})"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;

    let regrets: Vec<f64> = curves
        .iter()
        .flat_map(|c| c.regrets.iter().map(|r| mean(r)))
        .filter(|r| r.is_finite() && *r > 0.0)
        .collect();
    if regrets.is_empty() {
        return Ok(());
    }
    let lo = regrets
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .max(1e-4)
        * 0.8;
    let hi = regrets.iter().copied().fold(0.0, f64::max) * 1.25;
    let mut chart = ChartBuilder::on(&bottom)
        .caption(
            "Mean regret (oracle − achieved), log scale",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..max_ep, (lo..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("episode")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_desc("regret")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (i, c) in curves.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let pts: Vec<(f64, f64)> = c
            .episodes
            .iter()
            .zip(&c.regrets)
            .map(|(e, r)| (*e as f64, mean(r)))
            .filter(|(_, r)| r.is_finite() && *r > 0.0)
            .collect();
        chart
            .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
            .map_err(err)?;
    }
    for (threshold, label) in [(0.1, "0.1"), (0.05, "0.05")] {
        if threshold > lo && threshold < hi {
            chart
                .draw_series(LineSeries::new(
                    vec![(0.0, threshold), (max_ep, threshold)],
                    BLACK.mix(0.4),
                ))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    label,
                    (max_ep * 0.01, threshold * 1.05),
                    ("sans-serif", 12),
                )))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}

/// Draws one figure into `out/NAME.png` and `out/NAME.svg`, each to a temporary name first, then
/// renamed: a file that exists is complete.
fn write_figure(
    out: &Path,
    name: &str,
    size: (u32, u32),
    draw_png: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), PlotError>,
    draw_svg: impl FnOnce(DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), PlotError>,
) -> Result<(), PlotError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| PlotError::Io { path, source }
    };
    let png = out.join(format!("{name}.png"));
    let svg = out.join(format!("{name}.svg"));
    let png_tmp = out.join(format!("{name}.png.tmp.png"));
    let svg_tmp = out.join(format!("{name}.svg.tmp.svg"));
    draw_png(BitMapBackend::new(&png_tmp, size).into_drawing_area())?;
    draw_svg(SVGBackend::new(&svg_tmp, size).into_drawing_area())?;
    std::fs::rename(&png_tmp, &png).map_err(io(&png))?;
    std::fs::rename(&svg_tmp, &svg).map_err(io(&svg))
}

/// Writes `curves`, `compute` (when the runs carry CPU times) and `regret_map` (when they carry
/// an oracle), each as PNG and SVG, into `out`.
pub fn write_plots(curves: &[Curve], out: &Path) -> Result<(), PlotError> {
    register_font();
    std::fs::create_dir_all(out).map_err(|source| PlotError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    write_figure(
        out,
        "curves",
        (1100, 960),
        |a| draw(a, curves),
        |a| draw(a, curves),
    )?;
    if curves.iter().any(|c| !super::compute::points(c).is_empty()) {
        write_figure(
            out,
            "compute",
            (1100, 620),
            |a| draw_compute(a, curves),
            |a| draw_compute(a, curves),
        )?;
    }
    let maps = maps(curves);
    if !maps.is_empty() {
        let cols = maps.len().min(4);
        let rows = maps.len().div_ceil(cols);
        let size = (300 * cols as u32 + 90, 330 * rows as u32 + 60);
        write_figure(
            out,
            "regret_map",
            size,
            |a| draw_maps(a, &maps),
            |a| draw_maps(a, &maps),
        )?;
    }
    Ok(())
}

/// Mean regret against the learner's mean CPU-seconds, both on log scales, one line per arm.
fn draw_compute<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    curves: &[Curve],
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::Draw {
        message: e.to_string(),
    };
    root.fill(&WHITE).map_err(err)?;
    // (colour index, curve, its (CPU-s, regret) points).
    type Line<'a> = (usize, &'a Curve, Vec<(f64, f64)>);
    let lines: Vec<Line<'_>> = curves
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let p: Vec<(f64, f64)> = super::compute::points(c)
                .into_iter()
                .filter(|(cpu, r)| *cpu > 0.0 && *r > 0.0)
                .collect();
            (i, c, p)
        })
        .filter(|(_, _, p)| !p.is_empty())
        .collect();
    let all = || lines.iter().flat_map(|(_, _, p)| p.iter().copied());
    let x_lo = all().map(|p| p.0).fold(f64::INFINITY, f64::min) * 0.8;
    let x_hi = all().map(|p| p.0).fold(0.0, f64::max) * 1.25;
    let y_lo = all().map(|p| p.1).fold(f64::INFINITY, f64::min).max(1e-4) * 0.8;
    let y_hi = all().map(|p| p.1).fold(0.0, f64::max) * 1.25;
    if !(x_lo < x_hi && y_lo < y_hi) {
        return root.present().map_err(err);
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Mean regret against the learner's CPU-seconds per run (log–log)",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((x_lo..x_hi).log_scale(), (y_lo..y_hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("learner CPU-seconds (choices, observations, greedy searches; mean over worlds)")
        .y_desc("regret")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (i, c, p) in &lines {
        let colour = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(p.clone(), colour.stroke_width(2)))
            .map_err(err)?
            .label(c.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(p.iter().map(|&q| Circle::new(q, 2, colour.filled())))
            .map_err(err)?;
    }
    for threshold in [0.1, 0.05] {
        if threshold > y_lo && threshold < y_hi {
            chart
                .draw_series(LineSeries::new(
                    vec![(x_lo, threshold), (x_hi, threshold)],
                    BLACK.mix(0.4),
                ))
                .map_err(err)?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)
}

/// One panel of the regret maps: its title and each grid target's (x, y, regret).
type Map = (String, Vec<(f64, f64, f64)>);

/// The arms' maps (those with an oracle) and the flat-ground reference's.
fn maps(curves: &[Curve]) -> Vec<Map> {
    let mut out: Vec<Map> = curves
        .iter()
        .filter(|c| !c.target_regret.is_empty())
        .map(|c| {
            (
                c.label.clone(),
                c.target_regret
                    .iter()
                    .map(|t| (t.x_m, t.y_m, t.regret))
                    .collect(),
            )
        })
        .collect();
    if let Some(c) = curves.iter().find(|c| {
        !c.target_regret.is_empty() && c.target_regret.iter().all(|t| t.flat_ground.is_finite())
    }) {
        out.push((
            "flat-ground physics, no learning".to_string(),
            c.target_regret
                .iter()
                .map(|t| (t.x_m, t.y_m, t.flat_ground))
                .collect(),
        ));
    }
    out
}

/// The coordinate of the cell centred at tick `v` (an integer), or nothing between cells.
fn centre_label(coords: &[f64], v: f64) -> String {
    let i = v.round();
    if (v - i).abs() > 1e-6 || i < 0.0 {
        return String::new();
    }
    coords
        .get(i as usize)
        .map_or(String::new(), |c| format!("{c:.1}"))
}

/// The regret maps: per panel the grid's targets as cells (x across, y up), coloured by the log of
/// the mean regret on one scale shared by all panels (viridis, bright = large), each cell's value
/// written in it.
fn draw_maps<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    maps: &[Map],
) -> Result<(), PlotError> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| PlotError::Draw {
        message: e.to_string(),
    };
    root.fill(&WHITE).map_err(err)?;
    let values = || maps.iter().flat_map(|(_, m)| m.iter().map(|t| t.2));
    let lo = values()
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min)
        .max(1e-4);
    let hi = values().fold(0.0, f64::max).max(lo * 10.0);
    let (lo_l, hi_l) = (lo.log10(), hi.log10());
    let (title_area, body) = root.split_vertically(40);
    title_area
        .titled(
            &format!(
                "Mean regret per grid target at the last checkpoint (log colour scale {lo:.3} – {hi:.2}; x across, y up)"
            ),
            ("sans-serif", 18),
        )
        .map_err(err)?;
    let cols = maps.len().clamp(1, 4);
    let rows = maps.len().div_ceil(cols);
    let panels = body.split_evenly((rows, cols));
    for ((title, cells), panel) in maps.iter().zip(panels) {
        let mut xs: Vec<f64> = cells.iter().map(|t| t.0).collect();
        let mut ys: Vec<f64> = cells.iter().map(|t| t.1).collect();
        for v in [&mut xs, &mut ys] {
            v.sort_by(f64::total_cmp);
            v.dedup();
        }
        let (nx, ny) = (xs.len().max(1), ys.len().max(1));
        let mut chart = ChartBuilder::on(&panel)
            .caption(title, ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(24)
            .y_label_area_size(34)
            .build_cartesian_2d(-0.5..nx as f64 - 0.5, -0.5..ny as f64 - 0.5)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(nx.min(8))
            .y_labels(ny.min(8))
            .x_label_formatter(&|v| centre_label(&xs, *v))
            .y_label_formatter(&|v| centre_label(&ys, *v))
            .label_style(("sans-serif", 11))
            .draw()
            .map_err(err)?;
        for &(x, y, r) in cells {
            let (Some(i), Some(j)) = (
                xs.iter().position(|v| v.to_bits() == x.to_bits()),
                ys.iter().position(|v| v.to_bits() == y.to_bits()),
            ) else {
                continue;
            };
            let t = if r > 0.0 {
                (r.log10() - lo_l) / (hi_l - lo_l)
            } else {
                0.0
            };
            let [cr, cg, cb] = crate::viewer::colormap::viridis(t);
            let (i, j) = (i as f64, j as f64);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(i - 0.5, j - 0.5), (i + 0.5, j + 0.5)],
                    RGBColor(cr, cg, cb).filled(),
                )))
                .map_err(err)?;
            let ink = if t > 0.6 { BLACK } else { WHITE };
            let label = if r < 0.1 {
                format!("{r:.3}")
            } else if r < 1.0 {
                format!("{r:.2}")
            } else if r < 10.0 {
                format!("{r:.1}")
            } else {
                format!("{r:.0}")
            };
            chart
                .draw_series(std::iter::once(Text::new(
                    label,
                    (i - 0.44, j + 0.12),
                    ("sans-serif", 10).into_font().color(&ink),
                )))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}
