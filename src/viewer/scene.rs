//! The static part of a recording: axes, terrain mesh, cannon, target square, evaluation grid,
//! the run's configuration.

use re_sdk::RecordingStream;
use re_sdk_types::archetypes::{
    Asset3D, LineStrips3D, Mesh3D, Points3D, SeriesLines, SeriesPoints, TextDocument,
    ViewCoordinates,
};
use re_sdk_types::components::MediaType;

use super::{TERRAIN_MESH_CELL_M, TERRAIN_MESH_MARGIN_M, colormap, paths};
use crate::experiment::RunConfig;
use crate::learner::SurfaceSpec;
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

/// The terrain mesh over the target square and `margin_m` around it (within the terrain):
/// vertices on a `cell_m` grid, coloured by height, with normals from the exact gradient.
pub(super) fn terrain_mesh(world: &World, cell_m: f64, margin_m: f64) -> Mesh3D {
    let half = world.terrain.half_extent_m();
    let span = |i: crate::task::Interval| {
        let lo = (i.min - margin_m).max(-half);
        let hi = (i.max + margin_m).min(half);
        let n = (((hi - lo) / cell_m).ceil() as usize).max(1) + 1;
        (lo, (hi - lo) / (n - 1) as f64, n)
    };
    let (x0, dx, nx) = span(world.targets.x_m);
    let (y0, dy, ny) = span(world.targets.y_m);
    let mut heights = Vec::with_capacity(nx * ny);
    let mut positions = Vec::with_capacity(nx * ny);
    let mut normals = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (x0 + i as f64 * dx, y0 + j as f64 * dy);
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

/// The run's configuration as markdown.
fn info(world: &World, config: &RunConfig, grid: &super::PosteriorGrid, every: usize) -> String {
    format!(
        "# fcps run\n\n\
         | | |\n|---|---|\n\
         | world | {} (seed {}) |\n| method | {} ({} settings) |\n| physics | {} |\n\
         | episodes | {} ({} random initial) |\n| checkpoints | every {} episodes, {}×{} grid |\n\
         | posterior images | every {} episodes, {}×{} px (azimuth × elevation) at the chosen speed |\n\n\
         Timelines: `episode`; `sim_time` for the ball of each flight.\n\
         World frame: metres, right-handed, Z up; the cannon at the origin.\n",
        world.name,
        config.world_seed,
        config.method.as_str(),
        config.settings.name(),
        config.physics.name(),
        config.episodes,
        config.initial,
        config.eval_every,
        config.grid,
        config.grid,
        every,
        grid.width,
        grid.height,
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
    rec.log_static(
        paths::TERRAIN,
        &terrain_mesh(world, TERRAIN_MESH_CELL_M, TERRAIN_MESH_MARGIN_M),
    )?;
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

/// The default layout: the 3-D scene and the learning curves on the left; the three posterior
/// images and the run's notes on the right; the `episode` timeline, following the latest data;
/// the blueprint and selection panels folded away (the viewer's menu opens them).
pub(super) fn blueprint(surfaces: &[SurfaceSpec]) -> re_sdk::blueprint::Blueprint {
    use re_sdk::blueprint::components::{PanelState, PlayState};
    use re_sdk::blueprint::{
        Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial2DView,
        Spatial3DView, Tabs, TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
    };
    let posterior = |name: &str, title: &str| -> ContainerLike {
        Spatial2DView::new(title)
            .with_origin(format!("{}/{name}", paths::POSTERIOR))
            .into()
    };
    let curves = TimeSeriesView::new("learning curves: mean grid reward, regret, oracle")
        .with_origin("curves")
        .with_contents([
            format!("/{}", paths::GRID_REWARD),
            format!("/{}", paths::REGRET),
            format!("/{}", paths::ORACLE_REWARD),
        ]);
    let notes = Tabs::new([
        TextDocumentView::new("run").with_origin(paths::INFO).into(),
        TextLogView::new("log").with_origin(paths::LOG).into(),
        TimeSeriesView::new("training reward")
            .with_origin("curves")
            .with_contents([format!("/{}", paths::TRAINING_REWARD)])
            .into(),
    ]);
    Blueprint::new(
        Horizontal::new([
            Vertical::new([
                Spatial3DView::new("scene").with_origin(paths::WORLD).into(),
                curves.into(),
            ])
            .with_row_shares([3.0, 1.4])
            .into(),
            Vertical::new(
                surfaces
                    .iter()
                    .map(|s| posterior(s.name, s.title))
                    .chain([notes.into()]),
            )
            .into(),
        ])
        .with_column_shares([2.0, 1.0]),
    )
    .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
    .with_time_panel(
        TimePanel::new()
            .with_timeline("episode")
            .with_play_state(PlayState::Following),
    )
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
