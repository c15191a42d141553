//! The GP operations FCPS leans on, at n = 50 … 800 training points in 3-D (θ = elevation,
//! azimuth (periodic), speed), squared-exponential ARD. Inputs are seeded and built in memory.
//! Groups: append one point; refactor from scratch; solve 64 right-hand sides against the factor;
//! predict mean and variance at 1024 candidates; one log-marginal-likelihood evaluation with its
//! gradient; a full multi-start fit (n ≤ 400; 2 starts × 15 iterations); the few-vector products a
//! polish and a screen make (two-output means at 912 points, W·B and C·W with two vectors, the
//! prediction with gradients at two points); the kernel's exponentials, four at a time and by
//! libm, alone and in a 512-candidate kernel matrix.

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;

use fcps::gp::fit::{fit_data, log_marginal_likelihood_with_grad};
use fcps::gp::{FitSpec, Gp, GpSpec, InputScaling, PriorMean, Profile, Stationary};
use fcps::gp::{exp, simd};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SIZES: [usize; 5] = [50, 100, 200, 400, 800];

fn spec() -> GpSpec {
    GpSpec {
        kernel: Stationary::new(Profile::SquaredExp, vec![0.6453, 1.5913, 1.2515], 1.4872)
            .with_period(1, std::f64::consts::TAU),
        noise_sd: 0.0548,
        mean: PriorMean::Zero,
        scaling: InputScaling::identity(3),
    }
}

fn points(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n)
        .flat_map(|_| {
            [
                rng.random_range(0.01..1.37),
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(0.1..5.0),
            ]
        })
        .collect()
}

fn data(n: usize, t: usize) -> (Vec<f64>, DMatrix<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let x = points(&mut rng, n);
    let y = DMatrix::from_fn(n, t, |i, c| {
        (x[3 * i] * 3.0 + x[3 * i + 1] + c as f64 * 0.1).sin() - x[3 * i + 2] * 0.2
    });
    (x, y)
}

fn model(n: usize) -> Gp {
    let (x, y) = data(n, 1);
    Gp::new(spec(), &x, y).unwrap_or_else(|e| panic!("{e}"))
}

fn append(c: &mut Criterion) {
    let mut g = c.benchmark_group("append one point");
    for n in SIZES {
        let gp = model(n);
        let x_new = [0.3, 1.0, 2.0];
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter_batched(
                || gp.clone(),
                |mut m| m.append(black_box(&x_new), &[0.1]),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

fn refactor(c: &mut Criterion) {
    let mut g = c.benchmark_group("refactor");
    g.sample_size(10);
    for n in SIZES {
        let (x, y) = data(n, 1);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| Gp::new(spec(), black_box(&x), y.clone()))
        });
    }
    g.finish();
}

fn solve64(c: &mut Criterion) {
    let mut g = c.benchmark_group("solve 64 right-hand sides");
    for n in SIZES {
        let gp = model(n);
        let (_, y) = data(n, 64);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| gp.alpha_for(black_box(&y)))
        });
    }
    g.finish();
}

fn predict1024(c: &mut Criterion) {
    let mut g = c.benchmark_group("predict mean+variance, 1024 candidates");
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let cands = points(&mut rng, 1024);
    for n in SIZES {
        let gp = model(n);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| gp.predict(black_box(&cands)))
        });
    }
    g.finish();
}

fn lml(c: &mut Criterion) {
    let mut g = c.benchmark_group("log marginal likelihood with gradient");
    g.sample_size(10);
    for n in SIZES {
        let (x, y) = data(n, 1);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| log_marginal_likelihood_with_grad(&spec(), black_box(&x), &y))
        });
    }
    g.finish();
}

fn full_fit(c: &mut Criterion) {
    let mut g = c.benchmark_group("multi-start fit (2 starts x 15 iterations)");
    g.sample_size(10);
    let fit = FitSpec {
        log_bounds: vec![
            [-3.0, 2.0],
            [-3.0, 2.0],
            [-3.0, 2.0],
            [-3.0, 2.0],
            [-6.0, 0.0],
        ],
        priors: vec![],
        starts: 2,
        max_iters: 15,
        seed: 1,
    };
    for n in [50, 100, 200, 400] {
        let (x, y) = data(n, 1);
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| fit_data(&spec(), black_box(&x), &y, &fit, None))
        });
    }
    g.finish();
}

fn few_vectors(c: &mut Criterion) {
    let mut g = c.benchmark_group("few-vector products");
    for n in [100, 400] {
        let (x, y) = data(n, 2);
        let gp = Gp::new(spec(), &x, y).unwrap_or_else(|e| panic!("{e}"));
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let alpha_t = DMatrix::from_fn(2, n, |_, _| rng.random::<f64>() - 0.5);
        let kt = DMatrix::from_fn(n, 912, |_, _| rng.random::<f64>());
        let b2 = DMatrix::from_fn(n, 2, |_, _| rng.random::<f64>() - 0.5);
        let c2 = b2.transpose();
        let two = points(&mut rng, 2);
        g.bench_with_input(BenchmarkId::new("means (2 x n)(n x 912)", n), &n, |b, _| {
            b.iter(|| fcps::gp::product::product(black_box(&alpha_t), black_box(&kt)))
        });
        g.bench_with_input(BenchmarkId::new("W B, 2 columns", n), &n, |b, _| {
            b.iter(|| gp.factor().w_mul(black_box(&b2)))
        });
        g.bench_with_input(BenchmarkId::new("C W, 2 rows", n), &n, |b, _| {
            b.iter(|| gp.factor().mul_w(black_box(&c2)))
        });
        g.bench_with_input(
            BenchmarkId::new("predict with gradients, 2 points", n),
            &n,
            |b, _| b.iter(|| gp.predict_with_grad_many(black_box(&two))),
        );
    }
    g.finish();
}

/// The squared-exponential kernel's exponentials: 400 of them alone (one kernel column at
/// n = 400) four at a time and by libm's scalar exp (the baseline path; the same values), and the
/// kernel matrix K(X, X*) at 512 candidates (a screen's) in both.
fn exponentials(c: &mut Criterion) {
    let mut g = c.benchmark_group("exponentials");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let xs: Vec<f64> = (0..400).map(|_| -rng.random_range(0.0..60.0)).collect();
    g.bench_function("exp of 400, vector path", |b| {
        b.iter_batched_ref(
            || xs.clone(),
            |v| exp::exp_in_place(black_box(v)),
            BatchSize::SmallInput,
        )
    });
    g.bench_function("exp of 400, libm", |b| {
        b.iter_batched_ref(
            || xs.clone(),
            |v| simd::baseline(|| exp::exp_in_place(black_box(v))),
            BatchSize::SmallInput,
        )
    });
    for n in [100, 400] {
        let (x, y) = data(n, 2);
        let gp = Gp::new(spec(), &x, y).unwrap_or_else(|e| panic!("{e}"));
        let cands = points(&mut rng, 512);
        g.bench_with_input(
            BenchmarkId::new("K(X, X*), 512 candidates", n),
            &n,
            |b, _| b.iter(|| gp.cross_raw(black_box(&cands))),
        );
        g.bench_with_input(
            BenchmarkId::new("K(X, X*), 512 candidates, baseline", n),
            &n,
            |b, _| b.iter(|| simd::baseline(|| gp.cross_raw(black_box(&cands)))),
        );
    }
    // The entropy search's posterior covariance at 200 points (a context's preselected θ).
    let (x, y) = data(100, 1);
    let gp = Gp::new(spec(), &x, y).unwrap_or_else(|e| panic!("{e}"));
    let w = gp
        .whiten(&points(&mut rng, 200))
        .unwrap_or_else(|e| panic!("{e}"));
    g.bench_function("posterior covariance 200 x 200, n = 100", |b| {
        b.iter(|| gp.cross_cov(black_box(&w), &w))
    });
    g.bench_function("posterior covariance 200 x 200, n = 100, baseline", |b| {
        b.iter(|| simd::baseline(|| gp.cross_cov(black_box(&w), &w)))
    });
    g.finish();
}

criterion_group!(
    benches,
    exponentials,
    few_vectors,
    append,
    refactor,
    solve64,
    predict1024,
    lml,
    full_fit
);
criterion_main!(benches);
