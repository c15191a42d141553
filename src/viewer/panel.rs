//! What surrounds a posterior image in its 2-D panel: a frame with azimuth (bottom) and elevation
//! (left) ticks in degrees (static), a colour bar (static), and at each snapshot the bar's values
//! and a title naming the axes, the target, the speed and the shots the posterior is conditioned
//! on (the axis names sit in the title: labels are drawn at a fixed screen size, and below or
//! beside the ticks they fall outside a short panel).
//!
//! Everything is in the image's pixel coordinates (x right, y down; the image covers
//! [0, width] × [0, height]), under `posterior/NAME/`.

use re_sdk::RecordingStream;
use re_sdk_types::archetypes::{LineStrips2D, Points2D};

use super::{PosteriorGrid, colormap};
use crate::task::{Interval, LaunchBounds};

/// Text and tick colour.
const INK: [u8; 3] = [210, 210, 210];

/// Tick steps tried, degrees: the first of these at least a quarter of the span is used.
const STEPS_DEG: [f64; 11] = [
    1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.0, 180.0,
];

/// Tick values, degrees, inside an interval given in radians.
pub(super) fn ticks_deg(i: Interval) -> Vec<f64> {
    let (lo, hi) = (i.min.to_degrees(), i.max.to_degrees());
    let step = STEPS_DEG
        .iter()
        .copied()
        .find(|s| *s >= (hi - lo) / 4.0)
        .unwrap_or(180.0);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A value as the colour bar shows it: three significant digits.
pub(super) fn short(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (2 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{v:.digits$}")
}

/// The colour bar's left edge, in pixels right of the image.
fn bar_x(grid: &PosteriorGrid) -> f32 {
    grid.width as f32 + 0.05 * grid.width as f32
}

/// Logs a panel's static parts under `base`: the frame and ticks, their labels, the colour bar.
pub(super) fn log_static(
    rec: &RecordingStream,
    base: &str,
    grid: &PosteriorGrid,
    bounds: &LaunchBounds,
) -> re_sdk::RecordingStreamResult<()> {
    let (w, h) = (grid.width as f32, grid.height as f32);
    let tick = 0.03 * h.max(w / 2.0);
    let (az, el) = (bounds.azimuth_rad, bounds.elevation_rad);
    let x_of = |deg: f64| ((deg.to_radians() - az.min) / (az.max - az.min) * f64::from(w)) as f32;
    let y_of = |deg: f64| ((el.max - deg.to_radians()) / (el.max - el.min) * f64::from(h)) as f32;
    let mut strips = vec![vec![[0.0, 0.0], [w, 0.0], [w, h], [0.0, h], [0.0, 0.0]]];
    let mut at = Vec::new();
    let mut labels = Vec::new();
    for d in ticks_deg(az) {
        let x = x_of(d);
        strips.push(vec![[x, h], [x, h + tick]]);
        at.push([x, h + 2.5 * tick]);
        labels.push(format!("{d:.0}°"));
    }
    for d in ticks_deg(el) {
        let y = y_of(d);
        strips.push(vec![[0.0, y], [-tick, y]]);
        at.push([-3.5 * tick, y]);
        labels.push(format!("{d:.0}°"));
    }
    rec.log_static(
        format!("{base}/axes"),
        &LineStrips2D::new(strips)
            .with_colors([INK])
            .with_radii([0.12]),
    )?;
    rec.log_static(
        format!("{base}/ticks"),
        &Points2D::new(at)
            .with_colors([INK])
            .with_radii([0.01])
            .with_labels(labels)
            .with_show_labels(true),
    )?;
    // The colour bar: one band per image row, the top band the top of the colour range.
    let (x0, x1) = (bar_x(grid), bar_x(grid) + 0.05 * w);
    let rows = grid.height;
    let bands = (0..rows).map(|k| {
        let y = k as f32 + 0.5;
        vec![[x0, y], [x1, y]]
    });
    let colours = (0..rows).map(|k| colormap::viridis(1.0 - (k as f64 + 0.5) / rows as f64));
    rec.log_static(
        format!("{base}/colour_bar"),
        &LineStrips2D::new(bands)
            .with_colors(colours)
            .with_radii([0.5]),
    )
}

/// Logs a snapshot's colour-bar values (`range`: the colours' lo and hi) and the panel's title.
pub(super) fn log_snapshot(
    rec: &RecordingStream,
    base: &str,
    grid: &PosteriorGrid,
    range: [f64; 2],
    title: &str,
) -> re_sdk::RecordingStreamResult<()> {
    let (w, h) = (grid.width as f32, grid.height as f32);
    let x = bar_x(grid) + 0.1 * w;
    let [lo, hi] = range;
    rec.log(
        format!("{base}/scale"),
        &Points2D::new([[x, 0.0], [x, 0.5 * h], [x, h]])
            .with_colors([INK])
            .with_radii([0.01])
            .with_labels([short(hi), short(0.5 * (lo + hi)), short(lo)])
            .with_show_labels(true),
    )?;
    rec.log(
        format!("{base}/title"),
        &Points2D::new([[0.5 * w, -0.2 * h]])
            .with_colors([INK])
            .with_radii([0.01])
            .with_labels([title.to_string()])
            .with_show_labels(true),
    )
}

#[cfg(test)]
mod tests {
    use super::{short, ticks_deg};
    use crate::task::Interval;

    #[test]
    fn ticks_fall_inside_the_bounds_at_round_degrees() {
        let turn = Interval {
            min: 0.0,
            max: std::f64::consts::TAU,
        };
        assert_eq!(ticks_deg(turn), vec![0.0, 90.0, 180.0, 270.0, 360.0]);
        let paper_elevation = Interval {
            min: 0.01,
            max: std::f64::consts::FRAC_PI_2 - 0.2,
        };
        assert_eq!(ticks_deg(paper_elevation), vec![20.0, 40.0, 60.0]);
    }

    #[test]
    fn bar_values_keep_three_significant_digits() {
        assert_eq!(short(-0.0123456), "-0.0123");
        assert_eq!(short(1.23456), "1.23");
        assert_eq!(short(-245.6), "-246");
        assert_eq!(short(0.0), "0");
    }
}
