//! Where the ball is surely above rapier's heightfield: the highest vertex per block of cells.

/// The highest heightfield vertex of each block of k × k grid cells, world
/// heights: the heightfield's surface over a block (piecewise linear between its vertices) lies
/// at or below it, so a ball whose lowest point is above the blocks under it cannot touch the
/// surface — a bound on the heightfield itself, not on the smooth terrain it samples.
#[derive(Debug)]
pub(super) struct HeightBlocks {
    /// Smallest x and y of the grid, metres.
    min_m: [f64; 2],
    cell_m: f64,
    /// Grid cells per side.
    cells: usize,
    /// Grid cells per side of a block (k).
    block_cells: usize,
    /// Blocks per side.
    per_side: usize,
    /// Highest vertex per block, row-major by y.
    top_m: Vec<f32>,
}

impl HeightBlocks {
    /// The blocks of the grid `heights` (n × n nodes, row-major by y, from `min_m` = (x, y)),
    /// each about as wide as a ball of radius `radius_m` (a ball's neighbourhood then spans a few
    /// blocks: a tight bound, a short lookup).
    pub(super) fn new(
        heights: &[f32],
        n: usize,
        min_m: [f64; 2],
        cell_m: f64,
        radius_m: f64,
    ) -> Self {
        let cells = n.saturating_sub(1).max(1);
        let block_cells = ((radius_m / cell_m).floor() as usize).clamp(1, 64);
        let per_side = cells.div_ceil(block_cells);
        // Block b spans the vertices b·k ..= b·k + k (clamped to the grid): a vertex on a block's
        // edge belongs to both blocks beside it. First the highest vertex per row and block
        // column, then per block row.
        let last = n.saturating_sub(1);
        let span = |b: usize| (b * block_cells).min(last)..=((b + 1) * block_cells).min(last);
        let mut row_tops = vec![f32::NEG_INFINITY; n * per_side];
        for row in 0..n {
            let heights = &heights[row * n..(row + 1) * n];
            for bc in 0..per_side {
                row_tops[row * per_side + bc] = heights[span(bc)]
                    .iter()
                    .copied()
                    .fold(f32::NEG_INFINITY, f32::max);
            }
        }
        let mut top_m = vec![f32::NEG_INFINITY; per_side * per_side];
        for br in 0..per_side {
            for row in span(br) {
                for bc in 0..per_side {
                    let t = &mut top_m[br * per_side + bc];
                    *t = t.max(row_tops[row * per_side + bc]);
                }
            }
        }
        Self {
            min_m,
            cell_m,
            cells,
            block_cells,
            per_side,
            top_m,
        }
    }

    /// The highest surface point over the square [x0, x1] × [y0, y1] (world metres), bounded
    /// from above; parts outside the grid add nothing.
    pub(super) fn top_over(&self, x0: f64, x1: f64, y0: f64, y1: f64) -> f64 {
        let block = |v: f64, min_m: f64| {
            let cell = ((v - min_m) / self.cell_m).floor();
            (cell.clamp(0.0, (self.cells - 1) as f64) as usize) / self.block_cells
        };
        let [xm, ym] = self.min_m;
        let (c0, c1) = (block(x0, xm), block(x1, xm));
        let (r0, r1) = (block(y0, ym), block(y1, ym));
        let mut top = f32::NEG_INFINITY;
        for r in r0..=r1 {
            for c in c0..=c1 {
                top = top.max(self.top_m[r * self.per_side + c]);
            }
        }
        f64::from(top)
    }
}

#[cfg(test)]
mod tests {
    use super::HeightBlocks;
    use rand::{RngExt, SeedableRng};

    /// The heightfield's surface at (x, y): the plane of its cell's triangle, bounded above by the
    /// cell's highest vertex (the bound every block must keep).
    fn cell_top(h: &[f32], n: usize, min_m: [f64; 2], cell_m: f64, x: f64, y: f64) -> f32 {
        let c = (((x - min_m[0]) / cell_m).floor() as usize).min(n - 2);
        let r = (((y - min_m[1]) / cell_m).floor() as usize).min(n - 2);
        [(r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1)]
            .iter()
            .map(|&(r, c)| h[r * n + c])
            .fold(f32::NEG_INFINITY, f32::max)
    }

    #[test]
    fn blocks_bound_the_surface_under_any_square_and_no_more_than_it_needs() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (n, min_m, cell_m) = (37, [-3.0, -2.0], 0.25);
        let h: Vec<f32> = (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let side = cell_m * (n - 1) as f64;
        for radius_m in [0.0, 0.3, 0.6, 2.5] {
            let b = HeightBlocks::new(&h, n, min_m, cell_m, radius_m);
            for _ in 0..2000 {
                let x0 = min_m[0] - 0.5 + rng.random_range(0.0..side + 1.0);
                let y0 = min_m[1] - 0.5 + rng.random_range(0.0..side + 1.0);
                let (w, d) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
                let top = b.top_over(x0, x0 + w, y0, y0 + d);
                // Every point of the square that is over the grid lies at or below the bound.
                let mut highest = f32::NEG_INFINITY;
                for i in 0..=8 {
                    for j in 0..=8 {
                        let x = x0 + w * f64::from(i) / 8.0;
                        let y = y0 + d * f64::from(j) / 8.0;
                        let inside = (min_m[0]..=min_m[0] + side).contains(&x)
                            && (min_m[1]..=min_m[1] + side).contains(&y);
                        if inside {
                            highest = highest.max(cell_top(&h, n, min_m, cell_m, x, y));
                        }
                    }
                }
                assert!(
                    f64::from(highest) <= top,
                    "radius {radius_m}: square at ({x0}, {y0}) {w} × {d}: surface up to {highest}, bound {top}"
                );
            }
        }
        // One cell a block (a ball narrower than a cell): the bound over a point is its cell's
        // highest vertex exactly, not a neighbour's.
        let b = HeightBlocks::new(&h, n, min_m, cell_m, 0.1);
        for _ in 0..500 {
            let x = min_m[0] + rng.random_range(0.0..side);
            let y = min_m[1] + rng.random_range(0.0..side);
            let want = cell_top(&h, n, min_m, cell_m, x, y);
            let got = b.top_over(x, x, y, y);
            assert_eq!(
                got.to_bits(),
                f64::from(want).to_bits(),
                "at ({x}, {y}): {got} against {want}"
            );
        }
    }
}
