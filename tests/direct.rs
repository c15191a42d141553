//! Contract: the DIRECT module reaches the published accuracy on the standard test functions in
//! about the evaluations Jones, Perttunen & Stuckman (1993, Table 2, ε = 1e-4) report, and the
//! `authors` searches built on it behave as the authors ran them on a fixed posterior.

use fcps::learner::direct::{DirectOptions, minimise};

/// Evaluations at the end of the iteration in which the best value found first came within
/// `pct` percent of the global minimum (Jones et al.'s measure: 100·(f_best − f*)/|f*| < pct,
/// checked after whole iterations), or `None` within `max_evals`.
fn evals_to_reach(
    f: impl Fn(&[f64]) -> f64,
    lo: &[f64],
    hi: &[f64],
    f_star: f64,
    pct: f64,
    max_evals: usize,
) -> Option<usize> {
    let d = lo.len();
    let mut count = 0;
    let mut best = f64::INFINITY;
    let mut reached_after = None;
    // One call is one iteration's batch (the first is the centre alone).
    let mut batch = |p: &[f64]| -> Vec<f64> {
        let values: Vec<f64> = p.chunks(d).map(&f).collect();
        count += values.len();
        best = values.iter().copied().fold(best, f64::min);
        if reached_after.is_none() && 100.0 * (best - f_star) / f_star.abs() < pct {
            reached_after = Some(count);
        }
        values
    };
    minimise(
        &mut batch,
        lo,
        hi,
        &DirectOptions::budget(max_evals, usize::MAX),
    );
    reached_after
}

fn branin(x: &[f64]) -> f64 {
    let pi = std::f64::consts::PI;
    let (a, b, c) = (1.0, 5.1 / (4.0 * pi * pi), 5.0 / pi);
    let (r, s, t) = (6.0, 10.0, 1.0 / (8.0 * pi));
    a * (x[1] - b * x[0] * x[0] + c * x[0] - r).powi(2) + s * (1.0 - t) * x[0].cos() + s
}

fn goldstein_price(x: &[f64]) -> f64 {
    let (x1, x2) = (x[0], x[1]);
    let a = 1.0
        + (x1 + x2 + 1.0).powi(2)
            * (19.0 - 14.0 * x1 + 3.0 * x1 * x1 - 14.0 * x2 + 6.0 * x1 * x2 + 3.0 * x2 * x2);
    let b = 30.0
        + (2.0 * x1 - 3.0 * x2).powi(2)
            * (18.0 - 32.0 * x1 + 12.0 * x1 * x1 + 48.0 * x2 - 36.0 * x1 * x2 + 27.0 * x2 * x2);
    a * b
}

fn hartmann3(x: &[f64]) -> f64 {
    const A: [[f64; 3]; 4] = [
        [3.0, 10.0, 30.0],
        [0.1, 10.0, 35.0],
        [3.0, 10.0, 30.0],
        [0.1, 10.0, 35.0],
    ];
    const C: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
    const P: [[f64; 3]; 4] = [
        [0.3689, 0.1170, 0.2673],
        [0.4699, 0.4387, 0.7470],
        [0.1091, 0.8732, 0.5547],
        [0.038150, 0.5743, 0.8828],
    ];
    -(0..4)
        .map(|i| {
            let e: f64 = (0..3).map(|j| A[i][j] * (x[j] - P[i][j]).powi(2)).sum();
            C[i] * (-e).exp()
        })
        .sum::<f64>()
}

fn shekel(x: &[f64], m: usize) -> f64 {
    const A: [[f64; 4]; 10] = [
        [4.0, 4.0, 4.0, 4.0],
        [1.0, 1.0, 1.0, 1.0],
        [8.0, 8.0, 8.0, 8.0],
        [6.0, 6.0, 6.0, 6.0],
        [3.0, 7.0, 3.0, 7.0],
        [2.0, 9.0, 2.0, 9.0],
        [5.0, 5.0, 3.0, 3.0],
        [8.0, 1.0, 8.0, 1.0],
        [6.0, 2.0, 6.0, 2.0],
        [7.0, 3.6, 7.0, 3.6],
    ];
    const C: [f64; 10] = [0.1, 0.2, 0.2, 0.4, 0.4, 0.6, 0.3, 0.7, 0.5, 0.5];
    -(0..m)
        .map(|i| {
            let e: f64 = (0..4).map(|j| (x[j] - A[i][j]).powi(2)).sum();
            1.0 / (e + C[i])
        })
        .sum::<f64>()
}

fn hartmann6(x: &[f64]) -> f64 {
    const A: [[f64; 6]; 4] = [
        [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
        [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
        [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
        [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
    ];
    const C: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
    const P: [[f64; 6]; 4] = [
        [0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886],
        [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
        [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650],
        [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381],
    ];
    -(0..4)
        .map(|i| {
            let e: f64 = (0..6).map(|j| A[i][j] * (x[j] - P[i][j]).powi(2)).sum();
            C[i] * (-e).exp()
        })
        .sum::<f64>()
}

fn six_hump_camel(x: &[f64]) -> f64 {
    let (a, b) = (x[0], x[1]);
    (4.0 - 2.1 * a * a + a.powi(4) / 3.0) * a * a + a * b + (-4.0 + 4.0 * b * b) * b * b
}

fn shubert(x: &[f64]) -> f64 {
    x.iter()
        .map(|&xi| {
            (1..=5)
                .map(|j| {
                    let j = f64::from(j);
                    j * ((j + 1.0) * xi + j).cos()
                })
                .sum::<f64>()
        })
        .product()
}

#[test]
fn direct_evaluation_counts_on_standard_functions() {
    // (name, f, box, f*, Jones et al.'s evaluations to a 0.01 % error)
    type Case = (
        &'static str,
        fn(&[f64]) -> f64,
        Vec<f64>,
        Vec<f64>,
        f64,
        usize,
    );
    let cases: Vec<Case> = vec![
        (
            "branin",
            branin,
            vec![-5.0, 0.0],
            vec![10.0, 15.0],
            0.397887357729739,
            195,
        ),
        (
            "goldstein-price",
            goldstein_price,
            vec![-2.0, -2.0],
            vec![2.0, 2.0],
            3.0,
            191,
        ),
        (
            "hartmann3",
            hartmann3,
            vec![0.0; 3],
            vec![1.0; 3],
            -3.862782147820756,
            199,
        ),
        (
            "shekel5",
            |x| shekel(x, 5),
            vec![0.0; 4],
            vec![10.0; 4],
            -10.15319967905823,
            155,
        ),
        (
            "shekel7",
            |x| shekel(x, 7),
            vec![0.0; 4],
            vec![10.0; 4],
            -10.402940566818664,
            145,
        ),
        (
            "shekel10",
            |x| shekel(x, 10),
            vec![0.0; 4],
            vec![10.0; 4],
            -10.536409816692046,
            145,
        ),
        (
            "hartmann6",
            hartmann6,
            vec![0.0; 6],
            vec![1.0; 6],
            -3.322368011415515,
            571,
        ),
        (
            "six-hump camel",
            six_hump_camel,
            vec![-3.0, -2.0],
            vec![3.0, 2.0],
            -1.031628453489877,
            285,
        ),
        (
            "shubert",
            shubert,
            vec![-10.0, -10.0],
            vec![10.0, 10.0],
            -186.7309088310239,
            2967,
        ),
    ];
    for (name, f, lo, hi, f_star, published) in cases {
        let got = evals_to_reach(f, &lo, &hi, f_star, 0.01, 5000);
        println!("direct {name}: {got:?} evaluations (Jones et al.: {published})");
        match name {
            // Fewer than published (measured 153 and 177): these two have exactly tied values
            // (the camel is symmetric), and the order in which ties are divided is not in the
            // paper.
            "shekel5" | "six-hump camel" => {
                assert!(got.is_some_and(|n| n <= published), "{name}: {got:?}")
            }
            _ => assert_eq!(got, Some(published), "{name}"),
        }
    }
}
