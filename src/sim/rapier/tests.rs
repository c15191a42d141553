//! The heightfield rapier flies over, against the smooth terrain it stands for: exact at the
//! nodes, and between them within the bound [`Terrain::worst_resolved_hill`] states — which is
//! what decides when a world is noted as one the two backends cannot agree on.

use rapier3d::prelude::SharedShape;

use super::{heightfield_and_blocks, to_rapier};
use crate::world::terrain::{Hill, Terrain};

/// The heightfield's surface height under ground point (x, y): the height of the triangle of
/// rapier's heightfield (its own cell lookup and triangles) whose ground projection holds the
/// point, linearly interpolated.
fn surface(shape: &SharedShape, x: f64, y: f64) -> f64 {
    let hf = shape.as_heightfield().expect("a heightfield");
    let p = to_rapier([x, y, 0.0]);
    let (i, j) = hf
        .cell_at_point(p)
        .unwrap_or_else(|| panic!("({x}, {y}) is off the heightfield"));
    let (a, b) = hf.triangles_at(i, j);
    // Ground (rapier X, Z) in f64; barycentric weights of the point in each triangle, the one
    // it lies in taken (on a shared edge either, up to f32 round-off of the coordinates).
    let (px, pz) = (f64::from(p.x), f64::from(p.z));
    let mut best: Option<(f64, f64)> = None;
    for t in [a, b].into_iter().flatten() {
        let v = [t.a, t.b, t.c].map(|v| (f64::from(v.x), f64::from(v.z), f64::from(v.y)));
        let det = (v[1].0 - v[0].0) * (v[2].1 - v[0].1) - (v[2].0 - v[0].0) * (v[1].1 - v[0].1);
        let l1 = ((px - v[0].0) * (v[2].1 - v[0].1) - (v[2].0 - v[0].0) * (pz - v[0].1)) / det;
        let l2 = ((v[1].0 - v[0].0) * (pz - v[0].1) - (px - v[0].0) * (v[1].1 - v[0].1)) / det;
        let l0 = 1.0 - l1 - l2;
        let inside = l0.min(l1).min(l2);
        if best.is_none_or(|(b, _)| inside > b) {
            best = Some((inside, l0 * v[0].2 + l1 * v[1].2 + l2 * v[2].2));
        }
    }
    let (inside, height) = best.unwrap_or_else(|| panic!("cell ({i}, {j}) has no triangles"));
    assert!(
        inside > -1e-4,
        "({x}, {y}) is outside cell ({i}, {j}): {inside}"
    );
    height
}

/// Over the nodes and over a lattice ten times finer (cell centres, where a triangle's
/// hypotenuse has its midpoint, included) in the square of half side `around_m` about (cx, cy):
/// the largest gap between the heightfield and the smooth terrain at the nodes, and between them.
fn gaps(terrain: &Terrain, cx: f64, cy: f64, around_m: f64) -> (f64, f64) {
    let (shape, _, _) = heightfield_and_blocks(terrain, 0.02);
    let grid = terrain.grid();
    let fine = grid.cell_m / 10.0;
    let index = |v: f64, min: f64| ((v - min) / fine).round() as i64;
    let (i0, i1) = (
        index(cx - around_m, grid.x_min_m),
        index(cx + around_m, grid.x_min_m),
    );
    let (j0, j1) = (
        index(cy - around_m, grid.y_min_m),
        index(cy + around_m, grid.y_min_m),
    );
    let (mut at_nodes, mut between) = (0.0_f64, 0.0_f64);
    for i in i0..=i1 {
        for j in j0..=j1 {
            let (x, y) = (
                grid.x_min_m + i as f64 * fine,
                grid.y_min_m + j as f64 * fine,
            );
            let gap = (surface(&shape, x, y) - terrain.height(x, y)).abs();
            if i % 10 == 0 && j % 10 == 0 {
                at_nodes = at_nodes.max(gap);
            } else {
                between = between.max(gap);
            }
        }
    }
    (at_nodes, between)
}

#[test]
fn the_heightfield_follows_a_resolved_hill_as_closely_as_the_bound_says() {
    // The paper's sharpest hill (0.5 m, spread 0.5 m²), off the grid's nodes and diagonals, so
    // that a transposed, mirrored or shifted heightfield would be metres-scale wrong here.
    let hill = Hill {
        x_m: 0.512,
        y_m: -0.337,
        height_m: 0.5,
        spread_m2: 0.5,
    };
    let terrain = Terrain::new(vec![hill], 2.0, 0.05);
    let (k, bound) = terrain.worst_resolved_hill().expect("one hill");
    assert_eq!(k, 0);
    assert!(
        (bound - 0.5 * 0.05 * 0.05 / (2.0 * 0.5)).abs() < 1e-15,
        "{bound}"
    );
    let (at_nodes, between) = gaps(&terrain, hill.x_m, hill.y_m, 0.3);
    // The nodes carry the terrain's heights, rounded to f32 (≈ 3e-8 m at 0.5 m).
    assert!(at_nodes < 1e-6, "{at_nodes} m at the nodes");
    // Near the peak the hill is nearly quadratic, and linear interpolation of a quadratic of
    // curvature M misses it by M·R²/2 at the hypotenuse's midpoint in every triangle: the bound
    // is reached there (to the quartic term, 1 − O(cell²/spread)) and never passed.
    assert!(
        between <= bound + 1e-6,
        "{between} m against the bound {bound}"
    );
    assert!(
        between >= 0.95 * bound,
        "{between} m: the bound {bound} is loose"
    );
}

#[test]
fn a_hill_narrower_than_a_cell_is_missed_by_a_large_part_of_its_height() {
    // A 50 m spike of spread 0.001 m² (about 3 cm wide) at a cell's centre: its nodes are
    // 3.5 cm away, so the heightfield holds e^−1.25 of it there; the bound is its height.
    let grid_centre = -2.0 + 40.5 * 0.05;
    let hill = Hill {
        x_m: grid_centre,
        y_m: grid_centre,
        height_m: 50.0,
        spread_m2: 0.001,
    };
    let terrain = Terrain::new(vec![hill], 2.0, 0.05);
    let (_, bound) = terrain.worst_resolved_hill().expect("one hill");
    assert!((bound - 50.0).abs() < 1e-12, "{bound}");
    let (at_nodes, between) = gaps(&terrain, hill.x_m, hill.y_m, 0.1);
    assert!(at_nodes < 1e-4, "{at_nodes} m at the nodes");
    assert!(between <= bound, "{between} m");
    assert!(
        between >= 0.6 * bound,
        "{between} m: the spike is not missed"
    );
}
