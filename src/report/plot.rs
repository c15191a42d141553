//! The learning-curve figure, like the paper's Figure 1b: mean grid reward against episode per arm
//! with a ±2 sd band over worlds and the oracle line; below it, the mean regret on a log scale.
//! PNG and SVG through plotters; the PNG's text uses the DejaVu Sans font embedded from `assets/`,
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

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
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

/// Writes `curves.png` and `curves.svg` into `out`.
pub fn write_plots(curves: &[Curve], out: &Path) -> Result<(), PlotError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| PlotError::Io { path, source }
    };
    register_font();
    std::fs::create_dir_all(out).map_err(io(out))?;
    let size = (1100, 960);
    let png = out.join("curves.png");
    let svg = out.join("curves.svg");
    // Draw to temporary names, then rename: a file that exists is complete.
    let png_tmp = out.join("curves.png.tmp.png");
    let svg_tmp = out.join("curves.svg.tmp.svg");
    draw(
        BitMapBackend::new(&png_tmp, size).into_drawing_area(),
        curves,
    )?;
    draw(SVGBackend::new(&svg_tmp, size).into_drawing_area(), curves)?;
    std::fs::rename(&png_tmp, &png).map_err(io(&png))?;
    std::fs::rename(&svg_tmp, &svg).map_err(io(&svg))
}
