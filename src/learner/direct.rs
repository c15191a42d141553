//! DIRECT (DIviding RECTangles; Jones, Perttunen & Stuckman 1993, "Lipschitzian optimization
//! without the Lipschitz constant"), as Finkel's DIRECT 4.0 runs it — the optimiser the authors
//! used for every acquisition and greedy search (DESIGN.md "DIRECT as the authors ran it").
//!
//! The box is scaled to the unit cube. A rectangle is its centre, its value there and, per
//! coordinate, how many times that side has been trisected (side 3^−level); its size is the
//! half-diagonal. Each iteration selects the *potentially optimal* rectangles — those on the lower
//! right convex hull of (size, value) for which some rate of change K > 0 also promises an
//! improvement of at least ε·|f_min| on the best value — and trisects each along its longest sides:
//! both points c ± δ·e_i (δ = a third of the side) are sampled on every longest side i, and the
//! sides are divided in order of increasing w_i = min(f(c + δe_i), f(c − δe_i)), so the best
//! samples get the largest rectangles. The stopping rules are checked after whole iterations (an
//! iteration in progress is finished), so the evaluation budget can be overrun, as the authors' was.
//!
//! One iteration's points depend only on the rectangles selected at its start, so they are scored
//! in one batch — the same points and the same result as scoring them one by one.

/// DIRECT's budget and its ε.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DirectOptions {
    /// Stop after an iteration that brought the evaluation count above this.
    pub max_evals: usize,
    /// Stop after this many iterations.
    pub max_iters: usize,
    /// The improvement a potentially optimal rectangle must promise, relative to |f_min|
    /// (Jones et al. and Finkel's default: 1e-4).
    pub epsilon: f64,
}

impl DirectOptions {
    /// A budget with the authors' ε = 1e-4.
    pub const fn budget(max_evals: usize, max_iters: usize) -> Self {
        Self {
            max_evals,
            max_iters,
            epsilon: 1e-4,
        }
    }
}

/// What a DIRECT run found.
#[derive(Debug, Clone, PartialEq)]
pub struct DirectResult {
    /// The best point evaluated, box coordinates.
    pub x: Vec<f64>,
    /// Its value.
    pub value: f64,
    /// Points evaluated.
    pub evals: usize,
    /// Iterations run.
    pub iters: usize,
}

/// One rectangle of the unit cube.
struct Rect {
    centre: Vec<f64>,
    value: f64,
    /// Trisections of each side (side length 3^−level).
    levels: Vec<u32>,
    /// Half the diagonal.
    size: f64,
}

fn half_diagonal(levels: &[u32]) -> f64 {
    // Sorted, so two rectangles with the same sides have bit-identical sizes.
    let mut sides: Vec<f64> = levels.iter().map(|&l| 3f64.powi(-(l as i32))).collect();
    sides.sort_by(f64::total_cmp);
    0.5 * sides.iter().map(|s| s * s).sum::<f64>().sqrt()
}

/// Minimises `f` over the box [lo, hi]. `f` takes m points (row-major m × d, box coordinates) and
/// returns their m values; a NaN value counts as +∞. A coordinate with lo = hi stays there.
pub fn minimise(
    f: &mut dyn FnMut(&[f64]) -> Vec<f64>,
    lo: &[f64],
    hi: &[f64],
    opts: &DirectOptions,
) -> DirectResult {
    let d = lo.len();
    let to_box = |u: &[f64], out: &mut Vec<f64>| {
        out.extend((0..d).map(|k| lo[k] + (hi[k] - lo[k]) * u[k]));
    };
    let mut score = |units: &[Vec<f64>]| -> Vec<f64> {
        let mut pts = Vec::with_capacity(units.len() * d);
        for u in units {
            to_box(u, &mut pts);
        }
        let values = f(&pts);
        debug_assert_eq!(values.len(), units.len());
        values
            .into_iter()
            .map(|v| if v.is_nan() { f64::INFINITY } else { v })
            .collect()
    };
    let centre = vec![0.5; d];
    let v0 = score(std::slice::from_ref(&centre))[0];
    let levels = vec![0; d];
    let mut rects = vec![Rect {
        size: half_diagonal(&levels),
        centre,
        value: v0,
        levels,
    }];
    let mut best = 0;
    let mut evals = 1;
    let mut iters = 0;
    while iters < opts.max_iters && evals <= opts.max_evals && d > 0 {
        let chosen = potentially_optimal(&rects, rects[best].value, opts.epsilon);
        // The samples of every chosen rectangle: c ± δ e_i on each of its longest sides.
        let mut plan: Vec<(usize, Vec<usize>)> = Vec::with_capacity(chosen.len());
        let mut points: Vec<Vec<f64>> = Vec::new();
        for &r in &chosen {
            let rect = &rects[r];
            let min_level = rect.levels.iter().copied().min().unwrap_or(0);
            let long: Vec<usize> = (0..d).filter(|&k| rect.levels[k] == min_level).collect();
            let delta = 3f64.powi(-(min_level as i32)) / 3.0;
            for &k in &long {
                for sign in [1.0, -1.0] {
                    let mut c = rect.centre.clone();
                    c[k] += sign * delta;
                    points.push(c);
                }
            }
            plan.push((r, long));
        }
        let values = score(&points);
        evals += points.len();
        let mut next = 0;
        for (r, long) in plan {
            // (side, index of its point c + δe in `points`; c − δe follows), in order of
            // increasing w = the better of the two values.
            let mut sides: Vec<(usize, usize)> = long
                .iter()
                .enumerate()
                .map(|(j, &k)| (k, next + 2 * j))
                .collect();
            next += 2 * long.len();
            let w = |i: usize| values[i].min(values[i + 1]);
            sides.sort_by(|a, b| w(a.1).total_cmp(&w(b.1)).then(a.0.cmp(&b.0)));
            let mut levels = rects[r].levels.clone();
            for &(k, i) in &sides {
                levels[k] += 1;
                for p in [i, i + 1] {
                    let v = values[p];
                    rects.push(Rect {
                        centre: points[p].clone(),
                        value: v,
                        levels: levels.clone(),
                        size: half_diagonal(&levels),
                    });
                    if v < rects[best].value {
                        best = rects.len() - 1;
                    }
                }
            }
            rects[r].size = half_diagonal(&levels);
            rects[r].levels = levels;
        }
        iters += 1;
    }
    let mut x = Vec::with_capacity(d);
    to_box(&rects[best].centre, &mut x);
    DirectResult {
        x,
        value: rects[best].value,
        evals,
        iters,
    }
}

/// The indices of the potentially optimal rectangles, in the order they were made: for each size
/// those with the lowest value (all of them on a tie, as Jones et al.), kept if some K > 0 puts
/// them on the lower convex hull of (size, value) with f − K·size ≤ f_min − ε|f_min|.
fn potentially_optimal(rects: &[Rect], f_min: f64, epsilon: f64) -> Vec<usize> {
    // The lowest value of each size, sizes ascending.
    let mut by_size: Vec<usize> = (0..rects.len()).collect();
    by_size.sort_by(|&a, &b| {
        rects[a]
            .size
            .total_cmp(&rects[b].size)
            .then(rects[a].value.total_cmp(&rects[b].value))
            .then(a.cmp(&b))
    });
    let mut groups: Vec<usize> = Vec::new();
    for i in by_size {
        if groups
            .last()
            .is_none_or(|&g| rects[g].size.to_bits() != rects[i].size.to_bits())
        {
            groups.push(i);
        }
    }
    let threshold = f_min - epsilon * f_min.abs();
    let mut chosen = Vec::new();
    for (a, &j) in groups.iter().enumerate() {
        let (fj, dj) = (rects[j].value, rects[j].size);
        // K must be at least the slope from every smaller size and at most the slope to every
        // larger one.
        let k_min = groups[..a]
            .iter()
            .map(|&i| (fj - rects[i].value) / (dj - rects[i].size))
            .fold(0.0_f64, f64::max);
        let k_max = groups[a + 1..]
            .iter()
            .map(|&i| (rects[i].value - fj) / (rects[i].size - dj))
            .fold(f64::INFINITY, f64::min);
        if !fj.is_finite() || k_max <= 0.0 || k_min > k_max {
            continue;
        }
        if k_max.is_infinite() || fj - k_max * dj <= threshold {
            // Every rectangle of this size with the same value is as potentially optimal.
            chosen.extend((0..rects.len()).filter(|&i| {
                rects[i].size.to_bits() == dj.to_bits() && rects[i].value.to_bits() == fj.to_bits()
            }));
        }
    }
    chosen.sort_unstable();
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quadratic_is_found_and_the_budget_is_checked_after_whole_iterations() {
        let mut calls = 0;
        let mut f = |p: &[f64]| -> Vec<f64> {
            calls += p.len() / 2;
            p.chunks(2)
                .map(|x| (x[0] - 0.3).powi(2) + (x[1] + 0.7).powi(2))
                .collect()
        };
        let r = minimise(
            &mut f,
            &[-1.0, -1.0],
            &[1.0, 1.0],
            &DirectOptions::budget(100, 10),
        );
        assert_eq!(r.evals, calls);
        assert!(r.evals > 100 || r.iters == 10, "{r:?}");
        assert!(r.value < 1e-3, "{r:?}");
    }
}
