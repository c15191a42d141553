//! The static part of a recording: axes, terrain mesh, cannon, target square, evaluation grid,
//! the run's configuration.

use re_sdk::RecordingStream;
use re_sdk_types::archetypes::{
    Asset3D, LineStrips3D, Mesh3D, Points3D, SeriesLines, SeriesPoints, TextDocument,
    ViewCoordinates,
};
use re_sdk_types::components::MediaType;

use super::{TERRAIN_MESH_CELL_M, colormap, paths};
use crate::experiment::RunConfig;
use crate::task::TargetContext;
use crate::world::World;

/// The cannon's carriage and wheels (origin at the barrel pivot, Z up).
const CANNON_BASE_OBJ: &[u8] = include_bytes!("../../assets/cannon-base.obj");
/// The cannon's barrel (origin at the pivot, along +x).
const CANNON_BARREL_OBJ: &[u8] = include_bytes!("../../assets/cannon-barrel.obj");

/// Colours used throughout.
pub(super) mod colour {
    /// The episode's target.
    pub const TARGET: [u8; 3] = [230, 57, 70];
    /// Flown trajectories.
    pub const TRAJECTORY: [u8; 3] = [255, 159, 28];
    /// The training shot's impact point (pink: apart from the viridis yellow of well-hit
    /// evaluation targets).
    pub const IMPACT: [u8; 3] = [255, 80, 200];
    /// The evaluation shots' impact points (cyan).
    pub const EVAL_IMPACT: [u8; 3] = [0, 200, 255];
    /// The noise-free intended flight.
    pub const INTENDED: [u8; 3] = [120, 170, 255];
    /// Grid points and the target square.
    pub const GRID: [u8; 3] = [200, 200, 200];
    /// The segments from the evaluation targets to where their greedy shots landed.
    pub const MISS: [u8; 3] = [235, 235, 235];
    /// The ring that marks the cannon.
    pub const CANNON_MARK: [u8; 3] = [255, 255, 255];
    /// Cannon.
    pub const CANNON: [u8; 3] = [60, 60, 70];
    /// Chosen θ on posterior images.
    pub const CHOSEN: [u8; 3] = [255, 255, 255];
    /// Impact points a learner predicted for its greedy shots, and the segments to the actual ones.
    pub const PREDICTED: [u8; 3] = [180, 90, 255];
}

/// A point `lift_m` above the ground at (x, y), as the viewer's f32.
pub(super) fn on_ground(world: &World, x: f64, y: f64, lift_m: f64) -> [f32; 3] {
    [
        x as f32,
        y as f32,
        (world.terrain.height(x, y) + lift_m) as f32,
    ]
}

/// A target on the ground.
pub(super) fn target_point(world: &World, t: &TargetContext) -> [f32; 3] {
    on_ground(world, t.x_m, t.y_m, 0.02)
}

/// A world-frame point as f32.
pub(super) fn f32x3(p: [f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

/// The vertex coordinates of the terrain mesh along one axis: every `fine_m` over `inner`
/// (widened by [`super::TERRAIN_MESH_MARGIN_M`]), about every `coarse_m` from there to the
/// terrain's edges at ±`half`.
pub(super) fn mesh_axis(
    inner: crate::task::Interval,
    half: f64,
    fine_m: f64,
    coarse_m: f64,
) -> Vec<f64> {
    let lo = (inner.min - super::TERRAIN_MESH_MARGIN_M).max(-half);
    let hi = (inner.max + super::TERRAIN_MESH_MARGIN_M).min(half);
    let mut out = Vec::new();
    let mut segment = |a: f64, b: f64, cell: f64, last: bool| {
        if b <= a {
            return;
        }
        let n = (((b - a) / cell).ceil() as usize).max(1);
        let end = if last { n + 1 } else { n };
        out.extend((0..end).map(|k| a + (b - a) * k as f64 / n as f64));
    };
    segment(-half, lo, coarse_m, false);
    segment(lo, hi, fine_m, hi >= half);
    segment(hi, half, coarse_m, true);
    out
}

/// The terrain mesh over the whole terrain (every impact lands on it, and a shot that leaves it
/// ends at its edge): vertices every `cell_m` over the target square and its margin, every
/// [`super::TERRAIN_MESH_OUTER_CELL_M`] beyond, coloured by height, with normals from the exact
/// gradient.
pub(super) fn terrain_mesh(world: &World, cell_m: f64) -> Mesh3D {
    let half = world.terrain.half_extent_m();
    let outer = super::TERRAIN_MESH_OUTER_CELL_M;
    let xs = mesh_axis(world.targets.x_m, half, cell_m, outer);
    let ys = mesh_axis(world.targets.y_m, half, cell_m, outer);
    let (nx, ny) = (xs.len(), ys.len());
    let mut heights = Vec::with_capacity(nx * ny);
    let mut positions = Vec::with_capacity(nx * ny);
    let mut normals = Vec::with_capacity(nx * ny);
    for &y in &ys {
        for &x in &xs {
            let jet = world.terrain.jet(x, y);
            let [gx, gy] = jet.gradient;
            let n = (gx * gx + gy * gy + 1.0).sqrt();
            heights.push(jet.height_m);
            positions.push([x as f32, y as f32, jet.height_m as f32]);
            normals.push([(-gx / n) as f32, (-gy / n) as f32, (1.0 / n) as f32]);
        }
    }
    let [lo, hi] = colormap::value_range(&heights);
    let colours = heights
        .iter()
        .map(|&z| colormap::terrain(colormap::unit(z, lo, hi)));
    let mut triangles = Vec::with_capacity(2 * (nx - 1) * (ny - 1));
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let a = (j * nx + i) as u32;
            let b = a + 1;
            let c = a + nx as u32;
            let d = c + 1;
            triangles.push([a, b, d]);
            triangles.push([a, d, c]);
        }
    }
    Mesh3D::new(positions)
        .with_vertex_normals(normals)
        .with_vertex_colors(colours)
        .with_triangle_indices(triangles)
}

/// Radius of the rings around the evaluation targets, metres.
pub(super) const EVAL_RING_M: f64 = 0.25;

/// Radius of the ring that marks the cannon, metres (the cannon itself is 0.3 m long).
const CANNON_MARK_RADIUS_M: f64 = 0.6;

/// A closed ring of radius `r_m` around (x, y), `lift_m` above the ground.
pub(super) fn ring(world: &World, x: f64, y: f64, r_m: f64, lift_m: f64) -> Vec<[f32; 3]> {
    const SEGMENTS: usize = 24;
    (0..=SEGMENTS)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / SEGMENTS as f64;
            on_ground(world, x + r_m * a.cos(), y + r_m * a.sin(), lift_m)
        })
        .collect()
}

/// A polyline cut into dashes of `dash_m` with gaps of `gap_m` (by arc length, at the points it
/// has).
pub(super) fn dashed(line: &[[f32; 3]], dash_m: f32, gap_m: f32) -> Vec<Vec<[f32; 3]>> {
    let mut out = Vec::new();
    let mut current = Vec::new();
    let (mut along, mut drawing) = (0.0f32, true);
    for (k, p) in line.iter().enumerate() {
        if k > 0 {
            let q = line[k - 1];
            along += ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
        }
        if drawing {
            current.push(*p);
        }
        let limit = if drawing { dash_m } else { gap_m };
        if along >= limit {
            along = 0.0;
            if drawing && current.len() > 1 {
                out.push(std::mem::take(&mut current));
            }
            current.clear();
            drawing = !drawing;
            if drawing {
                current.push(*p);
            }
        }
    }
    if drawing && current.len() > 1 {
        out.push(current);
    }
    out
}

/// A closed polyline around the target square, following the ground.
fn target_square(world: &World) -> Vec<[f32; 3]> {
    let (x, y) = (world.targets.x_m, world.targets.y_m);
    let corners = [
        (x.min, y.min),
        (x.max, y.min),
        (x.max, y.max),
        (x.min, y.max),
        (x.min, y.min),
    ];
    let mut out = Vec::new();
    for w in corners.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        let steps = 64;
        for s in 0..steps {
            let f = s as f64 / steps as f64;
            out.push(on_ground(
                world,
                x0 + f * (x1 - x0),
                y0 + f * (y1 - y0),
                0.03,
            ));
        }
    }
    out.push(out[0]);
    out
}

/// The run's configuration and the scene's key, as markdown (short lines: it sits in a tab).
fn info(world: &World, config: &RunConfig, grid: &super::PosteriorGrid, every: usize) -> String {
    let images = if every == 0 {
        "none".to_string()
    } else {
        format!("every {every} episodes, {}×{} px", grid.width, grid.height)
    };
    let checkpoints = match config.eval_every {
        0 => "no checkpoints".to_string(),
        n => format!("checkpoints every {n} and after the last"),
    };
    format!(
        "**{}** (seed {}) · **{}** ({}) · {}\n\n\
         {} episodes ({} random first) · {} on {}×{} targets · posterior images: {}\n\n\
         **Key**: white ring, cannon · red ring, target · orange, flight · dashed blue, \
         noise-free flight · pink, impact · rings by reward (−2 to 0), grid targets · cyan, \
         their greedy impacts · white lines, misses · violet, predicted impacts.\n",
        world.name,
        config.world_seed,
        config.method.as_str(),
        config.settings.name(),
        config.physics.name(),
        config.episodes,
        config.initial,
        checkpoints,
        config.grid,
        config.grid,
        images,
    )
}

/// Logs everything static.
pub(super) fn log_static(
    rec: &RecordingStream,
    world: &World,
    config: &RunConfig,
    options: &super::RecordOptions,
) -> re_sdk::RecordingStreamResult<()> {
    rec.log_static(paths::WORLD, &ViewCoordinates::RIGHT_HAND_Z_UP())?;
    rec.log_static(paths::TERRAIN, &terrain_mesh(world, TERRAIN_MESH_CELL_M))?;
    rec.log_static(
        paths::CANNON_BASE,
        &Asset3D::from_file_contents(CANNON_BASE_OBJ.to_vec(), Some(MediaType::obj()))
            .with_albedo_factor(colour::CANNON),
    )?;
    rec.log_static(
        paths::BARREL_MODEL,
        &Asset3D::from_file_contents(CANNON_BARREL_OBJ.to_vec(), Some(MediaType::obj()))
            .with_albedo_factor(colour::CANNON),
    )?;
    rec.log_static(
        paths::TARGET_SQUARE,
        &LineStrips3D::new([target_square(world)])
            .with_colors([colour::GRID])
            .with_radii([0.02]),
    )?;
    let grid: Vec<[f32; 3]> = world
        .target_grid(config.grid)
        .iter()
        .map(|t| target_point(world, t))
        .collect();
    rec.log_static(
        paths::TARGET_GRID,
        &Points3D::new(grid)
            .with_colors([colour::GRID])
            .with_radii([0.08]),
    )?;
    let [cx, cy, _] = world.ball_start_in_world();
    rec.log_static(
        paths::CANNON_MARK,
        &LineStrips3D::new([ring(world, cx, cy, CANNON_MARK_RADIUS_M, 0.03)])
            .with_colors([colour::CANNON_MARK])
            .with_radii([0.025]),
    )?;
    // The label floats above the cannon rather than over it.
    rec.log_static(
        paths::CANNON_MARK,
        &Points3D::new([on_ground(world, cx, cy, 1.2)])
            .with_colors([colour::CANNON_MARK])
            .with_radii([0.01])
            .with_labels(["cannon"])
            .with_show_labels(true),
    )?;
    rec.log_static(
        paths::INFO,
        &TextDocument::new(info(world, config, &options.grid, options.posterior_every))
            .with_media_type(MediaType::markdown()),
    )?;
    for (path, name, rgb) in [
        (paths::GRID_REWARD, "mean grid reward", [80u8, 180, 255]),
        (paths::REGRET, "mean regret", [255, 120, 80]),
        (paths::ORACLE_REWARD, "oracle", [180, 180, 180]),
    ] {
        rec.log_static(
            path,
            &SeriesLines::new()
                .with_names([name])
                .with_colors([rgb])
                .with_widths([2.0]),
        )?;
    }
    rec.log_static(
        paths::TRAINING_REWARD,
        &SeriesPoints::new()
            .with_names(["training reward"])
            .with_colors([colour::TRAJECTORY])
            .with_marker_sizes([2.0]),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::colour;
    use crate::viewer::colormap::viridis;

    fn dist(a: [u8; 3], b: [u8; 3]) -> f64 {
        a.iter()
            .zip(&b)
            .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// The mesh axis is strictly increasing, spans the terrain, and is fine over the target
    /// interval and its margin, coarse beyond.
    #[test]
    fn mesh_axis_is_fine_inside_and_coarse_outside() {
        let inner = crate::task::Interval {
            min: -11.0,
            max: 11.0,
        };
        let xs = super::mesh_axis(inner, 30.0, 0.25, 1.0);
        assert_eq!(xs.first(), Some(&-30.0));
        assert_eq!(xs.last(), Some(&30.0));
        for w in xs.windows(2) {
            let (a, b) = (w[0], w[1]);
            assert!(b > a, "{a} {b}");
            let inside = a >= -14.0 - 1e-9 && b <= 14.0 + 1e-9;
            let step = if inside { 0.25 } else { 1.0 };
            assert!((b - a - step).abs() < 1e-9, "{a} to {b}");
        }
        // A target interval reaching the edge: no repeated vertex there.
        let edge = crate::task::Interval {
            min: -29.0,
            max: 29.0,
        };
        let xs = super::mesh_axis(edge, 30.0, 0.25, 1.0);
        assert!(xs.windows(2).all(|w| w[1] > w[0]));
        assert_eq!((xs[0], xs[xs.len() - 1]), (-30.0, 30.0));
    }

    /// Dashes alternate with gaps along the line: a straight line of 10 unit steps, dashes of 2
    /// and gaps of 1, gives dashes from 0 to 2, 3 to 5 and 6 to 8, and 9 to 10.
    #[test]
    fn dashes_alternate_with_gaps() {
        let line: Vec<[f32; 3]> = (0..=10).map(|k| [k as f32, 0.0, 0.0]).collect();
        let d = super::dashed(&line, 2.0, 1.0);
        let ends: Vec<(f32, f32)> = d.iter().map(|s| (s[0][0], s[s.len() - 1][0])).collect();
        assert_eq!(ends, vec![(0.0, 2.0), (3.0, 5.0), (6.0, 8.0), (9.0, 10.0)]);
    }

    /// The scene's point and line colours are told apart from each other and from every colour
    /// the evaluation targets take (viridis of their reward).
    #[test]
    fn scene_colours_are_distinct() {
        let named = [
            ("target", colour::TARGET),
            ("trajectory", colour::TRAJECTORY),
            ("impact", colour::IMPACT),
            ("eval impact", colour::EVAL_IMPACT),
            ("intended", colour::INTENDED),
            ("predicted", colour::PREDICTED),
        ];
        for (i, (a, ca)) in named.iter().enumerate() {
            for (b, cb) in &named[i + 1..] {
                assert!(dist(*ca, *cb) > 70.0, "{a} and {b}: {}", dist(*ca, *cb));
            }
            for k in 0..=100 {
                let v = viridis(f64::from(k) / 100.0);
                assert!(
                    dist(*ca, v) > 60.0,
                    "{a} against viridis {k} %: {}",
                    dist(*ca, v)
                );
            }
        }
    }
}
