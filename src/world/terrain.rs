//! The one terrain type: a smooth sum of Gaussian hills, the world's true surface.
//!
//! Fed by the world spec (its hills and its extent). It feeds the analytic ballistics (exact
//! heights, gradients, Hessians and the closest point of the surface to a ball centre), the rapier
//! backend (a regular grid of exact heights that becomes its heightfield collider, the
//! piecewise-linear approximation of this surface) and, later, the viewer's mesh (the same grid).
//!
//! z(x, y) = Σ_k h_k · exp(−‖(x, y) − c_k‖² / s_k), with the spread s_k used directly (not 2σ²), as the
//! authors write it. World frame: Z up, (x, y) on the ground, metres.

use serde::{Deserialize, Serialize};

use crate::gp::exp::exp_in_place;

/// Hills whose exponentials [`Terrain::each_hill`] computes in one call (a multiple of four; the
/// paper's worlds have ten).
const HILL_BLOCK: usize = 16;

/// One Gaussian hill.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hill {
    /// Centre x, metres.
    pub x_m: f64,
    /// Centre y, metres.
    pub y_m: f64,
    /// Peak height, metres (negative makes a hollow).
    pub height_m: f64,
    /// Spread s in exp(−r²/s), square metres; must be > 0.
    pub spread_m2: f64,
}

/// Height, gradient and Hessian of the surface at one ground point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceJet {
    /// z(x, y), metres.
    pub height_m: f64,
    /// (∂z/∂x, ∂z/∂y), dimensionless.
    pub gradient: [f64; 2],
    /// [[z_xx, z_xy], [z_xy, z_yy]], 1/m.
    pub hessian: [[f64; 2]; 2],
}

/// The closest point of the surface to a point in space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceProjection {
    /// The foot point on the surface, world frame, metres.
    pub foot_in_world: [f64; 3],
    /// Distance from the query point to the foot point, metres; negative below the surface.
    pub signed_distance_m: f64,
    /// Unit surface normal at the foot point, pointing up (out of the ground).
    pub normal: [f64; 3],
}

/// A regular grid of exact surface heights, row-major: `heights[iy * nx + ix]` is the height at
/// (`x_min + ix·cell`, `y_min + iy·cell`).
#[derive(Debug, Clone, PartialEq)]
pub struct HeightGrid {
    /// Smallest x, metres.
    pub x_min_m: f64,
    /// Smallest y, metres.
    pub y_min_m: f64,
    /// Grid spacing in x and y, metres.
    pub cell_m: f64,
    /// Number of samples along x.
    pub nx: usize,
    /// Number of samples along y.
    pub ny: usize,
    /// Heights, metres, row-major by y.
    pub heights_m: Vec<f64>,
}

/// The world's true surface and the square it covers.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    hills: Vec<Hill>,
    inv_spread: Vec<f64>,
    half_extent_m: f64,
    cell_m: f64,
    max_height_m: f64,
    min_height_m: f64,
    max_slope: f64,
    max_curvature: f64,
}

impl Terrain {
    /// A terrain from checked hills over the square [−half_extent, half_extent]², sampled for the
    /// heightfield every `cell_m` (the caller has checked both are positive and that the extent is a
    /// whole number of cells).
    pub fn new(hills: Vec<Hill>, half_extent_m: f64, cell_m: f64) -> Self {
        let inv_spread = hills.iter().map(|h| 1.0 / h.spread_m2).collect();
        // Slope bound: |∇(h·exp(−r²/s))| peaks at r = √(s/2) with value |h|·√(2/(e·s)).
        let max_slope = hills
            .iter()
            .map(|h| h.height_m.abs() * (2.0 / (std::f64::consts::E * h.spread_m2)).sqrt())
            .sum();
        let mut t = Self {
            hills,
            inv_spread,
            half_extent_m,
            cell_m,
            max_height_m: 0.0,
            min_height_m: 0.0,
            max_slope,
            max_curvature: 0.0,
        };
        (t.min_height_m, t.max_height_m) = t.height_bounds();
        t.max_curvature = t
            .hills
            .iter()
            .map(|h| 2.0 * h.height_m.abs() / h.spread_m2)
            .sum();
        t
    }

    /// The hill rapier's heightfield resolves worst, and how far the heightfield can be from it,
    /// metres: the heightfield interpolates linearly over triangles of legs `cell_m`, which is
    /// within M·R²/2 of a surface whose second derivatives are at most M (R = cell_m/√2, the
    /// radius of a triangle's smallest enclosing circle), and hill k alone has M = 2|h|/spread:
    /// |h|·cell²/(2·spread). A hill much narrower than a cell is missed by up to its height; where
    /// this is more than the ball's radius the two backends cannot agree near that hill.
    pub fn worst_resolved_hill(&self) -> Option<(usize, f64)> {
        let c2 = self.cell_m * self.cell_m;
        self.hills
            .iter()
            .map(|h| (h.height_m.abs() * c2 / (2.0 * h.spread_m2)).min(h.height_m.abs()))
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// The hills, as given.
    pub fn hills(&self) -> &[Hill] {
        &self.hills
    }

    /// Half the side of the square the terrain covers, metres (centred on the cannon).
    pub fn half_extent_m(&self) -> f64 {
        self.half_extent_m
    }

    /// Heightfield sample spacing, metres.
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }

    /// An upper bound on the surface height over the whole plane, metres (within a few mm of the max).
    pub fn max_height_m(&self) -> f64 {
        self.max_height_m
    }

    /// A lower bound on the surface height over the whole plane, metres.
    pub fn min_height_m(&self) -> f64 {
        self.min_height_m
    }

    /// An upper bound on the surface's second derivatives, Σ 2|h|/spread (1/m): bounds the
    /// curvature of the ground.
    pub fn max_curvature(&self) -> f64 {
        self.max_curvature
    }

    /// An upper bound on the slope |∇z| anywhere.
    pub fn max_slope(&self) -> f64 {
        self.max_slope
    }

    /// True when (x, y) lies on the covered square (inclusive).
    pub fn covers(&self, x: f64, y: f64) -> bool {
        x.abs() <= self.half_extent_m && y.abs() <= self.half_extent_m
    }

    /// z(x, y), metres.
    pub fn height(&self, x: f64, y: f64) -> f64 {
        // From −0, as `Iterator::sum` starts (a sum of −0 terms stays −0).
        let mut z = -0.0;
        self.each_hill(x, y, |h, _, _, _, e| z += h.height_m * e);
        z
    }

    /// `each(hill, dx, dy, 1/spread, exp(−(dx² + dy²)/spread))` for every hill in order, with
    /// (dx, dy) = (x, y) − the hill's centre: the exponentials [`HILL_BLOCK`] at a time through
    /// [`exp_in_place`] (`f64::exp`'s bits, four to a register), so a sum over the hills is the
    /// one a loop calling `exp` per hill would give.
    fn each_hill(&self, x: f64, y: f64, mut each: impl FnMut(&Hill, f64, f64, f64, f64)) {
        let mut e = [0.0; HILL_BLOCK];
        for (hills, inv_spread) in self
            .hills
            .chunks(HILL_BLOCK)
            .zip(self.inv_spread.chunks(HILL_BLOCK))
        {
            for ((e, h), inv_s) in e.iter_mut().zip(hills).zip(inv_spread) {
                let dx = x - h.x_m;
                let dy = y - h.y_m;
                *e = -(dx * dx + dy * dy) * inv_s;
            }
            // The lanes past the last hill (a whole register's worth is computed) are discarded.
            let used = hills.len().next_multiple_of(4);
            e[hills.len()..used].fill(-1.0);
            exp_in_place(&mut e[..used]);
            for ((e, h), &inv_s) in e.iter().zip(hills).zip(inv_spread) {
                each(h, x - h.x_m, y - h.y_m, inv_s, *e);
            }
        }
    }

    /// Height, gradient and Hessian at (x, y).
    pub fn jet(&self, x: f64, y: f64) -> SurfaceJet {
        let mut j = SurfaceJet {
            height_m: 0.0,
            gradient: [0.0; 2],
            hessian: [[0.0; 2]; 2],
        };
        self.each_hill(x, y, |h, dx, dy, inv_s, e| {
            let z = h.height_m * e;
            let a = -2.0 * inv_s;
            // ∂z/∂x = a·dx·z; ∂²z/∂x² = a·z + a²·dx²·z; ∂²z/∂x∂y = a²·dx·dy·z.
            j.height_m += z;
            j.gradient[0] += a * dx * z;
            j.gradient[1] += a * dy * z;
            j.hessian[0][0] += (a + a * a * dx * dx) * z;
            j.hessian[1][1] += (a + a * a * dy * dy) * z;
            j.hessian[0][1] += a * a * dx * dy * z;
        });
        j.hessian[1][0] = j.hessian[0][1];
        j
    }

    /// The closest surface point to `p` (world frame) by Newton's method on ½‖p − (x, y, z(x, y))‖²,
    /// started at the vertical foot. Accurate to ~1e-12 m for points within a few cm of a surface
    /// whose radius of curvature is far larger (the ball here: 2 cm against hills ≥ 0.25 m).
    pub fn project(&self, p: [f64; 3]) -> SurfaceProjection {
        let (mut x, mut y) = (p[0], p[1]);
        let mut jet = self.jet(x, y);
        for _ in 0..8 {
            let [gx, gy] = jet.gradient;
            let [[hxx, hxy], [_, hyy]] = jet.hessian;
            let dz = p[2] - jet.height_m;
            // Gradient and Hessian of ½‖p − s(x, y)‖² with s = (x, y, z(x, y)).
            let fx = -(p[0] - x) - dz * gx;
            let fy = -(p[1] - y) - dz * gy;
            let axx = 1.0 + gx * gx - dz * hxx;
            let ayy = 1.0 + gy * gy - dz * hyy;
            let axy = gx * gy - dz * hxy;
            let det = axx * ayy - axy * axy;
            if det <= 0.0 || !det.is_finite() {
                break;
            }
            let sx = (ayy * fx - axy * fy) / det;
            let sy = (axx * fy - axy * fx) / det;
            x -= sx;
            y -= sy;
            jet = self.jet(x, y);
            if sx.abs() + sy.abs() < 1e-13 {
                break;
            }
        }
        let [gx, gy] = jet.gradient;
        let norm = (1.0 + gx * gx + gy * gy).sqrt();
        let normal = [-gx / norm, -gy / norm, 1.0 / norm];
        let foot = [x, y, jet.height_m];
        let d = [p[0] - foot[0], p[1] - foot[1], p[2] - foot[2]];
        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let above = d[0] * normal[0] + d[1] * normal[1] + d[2] * normal[2] >= 0.0;
        SurfaceProjection {
            foot_in_world: foot,
            signed_distance_m: if above { dist } else { -dist },
            normal,
        }
    }

    /// The exact heights on the terrain's own grid (spacing `cell_m`, covering the whole square).
    pub fn grid(&self) -> HeightGrid {
        self.grid_with_cell(self.cell_m)
    }

    /// Exact heights on a grid of the given spacing over the whole square.
    ///
    /// Each hill is separable, exp(−(dx² + dy²)/s) = exp(−dx²/s)·exp(−dy²/s), so the grid costs one
    /// multiply-add per hill and node after O(hills·n) exponentials (equal to [`Terrain::height`] to
    /// a few ulps).
    pub fn grid_with_cell(&self, cell_m: f64) -> HeightGrid {
        let n = ((2.0 * self.half_extent_m / cell_m).round() as usize).max(1) + 1;
        let cell = 2.0 * self.half_extent_m / (n - 1) as f64;
        let x_min = -self.half_extent_m;
        let coord = |i: usize| x_min + i as f64 * cell;
        let factors = |centre: f64, inv_s: f64| -> Vec<f64> {
            let mut f: Vec<f64> = (0..n)
                .map(|i| {
                    let d = coord(i) - centre;
                    -d * d * inv_s
                })
                .collect();
            exp_in_place(&mut f);
            f
        };
        let per_hill: Vec<(f64, Vec<f64>, Vec<f64>)> = self
            .hills
            .iter()
            .zip(&self.inv_spread)
            .map(|(h, &inv_s)| (h.height_m, factors(h.x_m, inv_s), factors(h.y_m, inv_s)))
            .collect();
        let mut heights_m = vec![0.0; n * n];
        for (iy, row) in heights_m.chunks_exact_mut(n).enumerate() {
            for (height, fx, fy) in &per_hill {
                let a = height * fy[iy];
                if a == 0.0 {
                    continue;
                }
                for (z, f) in row.iter_mut().zip(fx) {
                    *z += a * f;
                }
            }
        }
        HeightGrid {
            x_min_m: x_min,
            y_min_m: x_min,
            cell_m: cell,
            nx: n,
            ny: n,
            heights_m,
        }
    }

    /// Bounds on z over the plane: extremes on a 0.25 m grid widened by the curvature margin
    /// ½·K·(s/√2)², K = Σ 2|h|/spread bounding the Hessian (at an interior extremum the gradient
    /// vanishes, so a grid node within s/√2 is at most that much lower). Outside the square the
    /// hills decay, so the square's bounds, widened to include 0, hold everywhere.
    fn height_bounds(&self) -> (f64, f64) {
        if self.hills.is_empty() {
            return (0.0, 0.0);
        }
        let spacing = 0.25_f64.min(self.half_extent_m);
        let coarse = self.grid_with_cell(spacing);
        let curvature: f64 = self
            .hills
            .iter()
            .map(|h| 2.0 * h.height_m.abs() / h.spread_m2)
            .sum();
        let margin = 0.5 * curvature * coarse.cell_m * coarse.cell_m / 2.0;
        // Hills centred outside the square can peak beyond it: include their peaks.
        let peaks = self.hills.iter().map(|h| self.height(h.x_m, h.y_m));
        let (lo, hi) = coarse
            .heights_m
            .iter()
            .copied()
            .chain(peaks)
            .fold((0.0_f64, 0.0_f64), |(lo, hi), z| (lo.min(z), hi.max(z)));
        (lo - margin, hi + margin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixed_hills() -> Terrain {
        let hills = [
            (-9.0, 0.0, 0.3, 4.0),
            (-4.0, -5.0, 0.3, 4.0),
            (4.0, 0.0, 0.4, 8.0),
            (9.0, 5.0, 0.2, 16.0),
        ]
        .map(|(x_m, y_m, height_m, spread_m2)| Hill {
            x_m,
            y_m,
            height_m,
            spread_m2,
        });
        Terrain::new(hills.to_vec(), 30.0, 0.05)
    }

    /// The height and jet as a loop calling `f64::exp` per hill computes them.
    fn plain_jet(t: &Terrain, x: f64, y: f64) -> (f64, [f64; 6]) {
        let mut height = -0.0;
        let mut j = [0.0; 6];
        for h in t.hills() {
            let (dx, dy, inv_s) = (x - h.x_m, y - h.y_m, 1.0 / h.spread_m2);
            let z = h.height_m * (-(dx * dx + dy * dy) * inv_s).exp();
            let a = -2.0 * inv_s;
            height += z;
            j[0] += z;
            j[1] += a * dx * z;
            j[2] += a * dy * z;
            j[3] += (a + a * a * dx * dx) * z;
            j[4] += (a + a * a * dy * dy) * z;
            j[5] += a * a * dx * dy * z;
        }
        (height, j)
    }

    /// The blocked exponentials ([`Terrain::each_hill`]) change no bit of a height or a jet: for
    /// 0 to 37 hills (across the block and the register's padding), hollows among them, at points
    /// near and far (exponents from −0 to below −746, where e^x is +0).
    #[test]
    fn heights_and_jets_equal_a_plain_loops_bits() {
        let mut state: u64 = 7;
        let mut uniform = |lo: f64, hi: f64| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
        };
        for n in 0..=37 {
            let hills: Vec<Hill> = (0..n)
                .map(|_| Hill {
                    x_m: uniform(-25.0, 25.0),
                    y_m: uniform(-25.0, 25.0),
                    height_m: uniform(-0.5, 0.5),
                    spread_m2: uniform(0.05, 8.0),
                })
                .collect();
            let t = Terrain::new(hills, 30.0, 0.5);
            for _ in 0..50 {
                let (x, y) = (uniform(-40.0, 40.0), uniform(-40.0, 40.0));
                let (height, want) = plain_jet(&t, x, y);
                let j = t.jet(x, y);
                let got = [
                    j.height_m,
                    j.gradient[0],
                    j.gradient[1],
                    j.hessian[0][0],
                    j.hessian[1][1],
                    j.hessian[0][1],
                ];
                assert_eq!(t.height(x, y).to_bits(), height.to_bits(), "{n} hills");
                assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "{n} hills");
            }
        }
        // A lone hollow far away: every term −0, the height −0 as a plain sum gives it.
        let far = Terrain::new(
            vec![Hill {
                x_m: 0.0,
                y_m: 0.0,
                height_m: -0.3,
                spread_m2: 0.5,
            }],
            30.0,
            0.5,
        );
        assert_eq!(far.height(29.0, 29.0).to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn jet_matches_finite_differences() {
        let t = fixed_hills();
        let (x, y, e) = (3.1, -0.7, 1e-5);
        let j = t.jet(x, y);
        let gx = (t.height(x + e, y) - t.height(x - e, y)) / (2.0 * e);
        let gy = (t.height(x, y + e) - t.height(x, y - e)) / (2.0 * e);
        assert!((j.gradient[0] - gx).abs() < 1e-8 && (j.gradient[1] - gy).abs() < 1e-8);
        let hxy = (t.jet(x, y + e).gradient[0] - t.jet(x, y - e).gradient[0]) / (2.0 * e);
        let hxx = (t.jet(x + e, y).gradient[0] - t.jet(x - e, y).gradient[0]) / (2.0 * e);
        assert!((j.hessian[0][1] - hxy).abs() < 1e-7 && (j.hessian[0][0] - hxx).abs() < 1e-7);
    }

    #[test]
    fn projection_is_the_closest_point() {
        let t = fixed_hills();
        let p = [3.0, 0.5, t.height(3.0, 0.5) + 0.02];
        let proj = t.project(p);
        // The foot is on the surface and p − foot is along the normal.
        let f = proj.foot_in_world;
        assert!((f[2] - t.height(f[0], f[1])).abs() < 1e-12);
        let d = [p[0] - f[0], p[1] - f[1], p[2] - f[2]];
        let cross = [
            d[1] * proj.normal[2] - d[2] * proj.normal[1],
            d[2] * proj.normal[0] - d[0] * proj.normal[2],
            d[0] * proj.normal[1] - d[1] * proj.normal[0],
        ];
        assert!(cross.iter().all(|c| c.abs() < 1e-12), "{cross:?}");
        // And no point of a fine patch around it is closer.
        let mut best = f64::INFINITY;
        for i in -200..=200 {
            for j in -200..=200 {
                let (x, y) = (f[0] + i as f64 * 1e-4, f[1] + j as f64 * 1e-4);
                let z = t.height(x, y);
                best =
                    best.min(((p[0] - x).powi(2) + (p[1] - y).powi(2) + (p[2] - z).powi(2)).sqrt());
            }
        }
        assert!(proj.signed_distance_m <= best + 1e-12 && proj.signed_distance_m > 0.0);
        assert!(proj.signed_distance_m < 0.02);
    }

    #[test]
    fn grid_equals_pointwise_heights() {
        let t = fixed_hills();
        let g = t.grid_with_cell(0.5);
        for iy in (0..g.ny).step_by(7) {
            for ix in (0..g.nx).step_by(5) {
                let (x, y) = (
                    g.x_min_m + ix as f64 * g.cell_m,
                    g.y_min_m + iy as f64 * g.cell_m,
                );
                let z = g.heights_m[iy * g.nx + ix];
                assert!(
                    (z - t.height(x, y)).abs() < 1e-14,
                    "({x}, {y}): {z} vs {}",
                    t.height(x, y)
                );
            }
        }
    }

    #[test]
    fn height_bounds_enclose_a_fine_grid() {
        let t = fixed_hills();
        let fine = t.grid_with_cell(0.02);
        for &z in &fine.heights_m {
            assert!(z <= t.max_height_m() && z >= t.min_height_m());
        }
        let true_max = fine.heights_m.iter().copied().fold(f64::MIN, f64::max);
        assert!(
            t.max_height_m() - true_max < 0.05,
            "bound {} vs {}",
            t.max_height_m(),
            true_max
        );
    }
}
