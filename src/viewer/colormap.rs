//! Colour maps for the viewer's images and points: viridis for values (perceptually uniform,
//! readable in grey), and an earthy ramp for terrain heights. Both are piecewise-linear through
//! control points; the viridis points are the published map sampled at ninths.

/// Viridis at t = 0, 1/8, …, 1.
const VIRIDIS: [[f64; 3]; 9] = [
    [68.0, 1.0, 84.0],
    [71.0, 44.0, 122.0],
    [59.0, 81.0, 139.0],
    [44.0, 113.0, 142.0],
    [33.0, 144.0, 141.0],
    [39.0, 173.0, 129.0],
    [92.0, 200.0, 99.0],
    [170.0, 220.0, 50.0],
    [253.0, 231.0, 37.0],
];

/// Terrain from low to high: green lowland, olive, brown, light rock.
const TERRAIN: [[f64; 3]; 4] = [
    [84.0, 130.0, 53.0],
    [150.0, 150.0, 70.0],
    [140.0, 100.0, 60.0],
    [220.0, 210.0, 200.0],
];

fn ramp(points: &[[f64; 3]], t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let s = t * (points.len() - 1) as f64;
    let k = (s.floor() as usize).min(points.len() - 2);
    let f = s - k as f64;
    let mut out = [0u8; 3];
    for (c, o) in out.iter_mut().enumerate() {
        *o = (points[k][c] + f * (points[k + 1][c] - points[k][c]))
            .round()
            .clamp(0.0, 255.0) as u8;
    }
    out
}

/// Viridis at `t` in [0, 1] (clamped; NaN maps to 0).
pub fn viridis(t: f64) -> [u8; 3] {
    ramp(&VIRIDIS, t)
}

/// The terrain ramp at `t` in [0, 1] (clamped).
pub fn terrain(t: f64) -> [u8; 3] {
    ramp(&TERRAIN, t)
}

/// `v` mapped from `[lo, hi]` to [0, 1] (0.5 when the range is empty).
pub fn unit(v: f64, lo: f64, hi: f64) -> f64 {
    if hi > lo { (v - lo) / (hi - lo) } else { 0.5 }
}

/// The range an image of `values` is coloured over: their finite min and max.
pub fn value_range(values: &[f64]) -> [f64; 2] {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if lo <= hi { [lo, hi] } else { [0.0, 0.0] }
}

/// The RGB8 pixels of `values` coloured with viridis over `range`.
pub fn viridis_image(values: &[f64], range: [f64; 2]) -> Vec<u8> {
    values
        .iter()
        .flat_map(|&v| viridis(unit(v, range[0], range[1])))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_clamping() {
        assert_eq!(viridis(0.0), [68, 1, 84]);
        assert_eq!(viridis(1.0), [253, 231, 37]);
        assert_eq!(viridis(-3.0), viridis(0.0));
        assert_eq!(viridis(7.0), viridis(1.0));
        assert_eq!(viridis(f64::NAN), viridis(0.0));
        assert_eq!(viridis(0.5), [33, 144, 141]);
        let [lo, hi] = value_range(&[f64::NAN, 2.0, -1.0]);
        assert!((lo + 1.0).abs() < 1e-15 && (hi - 2.0).abs() < 1e-15);
        assert!((unit(0.0, -1.0, 1.0) - 0.5).abs() < 1e-15);
    }
}
