//! FCPS-BO's hot paths on paper world 1 (authors' settings, analytic shots to build the history):
//! one propose at n = 100 and 400 stored shots, and one evaluation checkpoint (64 greedy
//! optimisations and 64 noise-free rapier shots) at n = 100 and 400. BO-CPS's propose beside it.
//! The outcome learner (tuned): propose, and the 64 greedy searches of a checkpoint alone (the
//! shots quoted apart, in the checkpoint bench), at n = 100 and 400.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;

use fcps::experiment::evaluate;
use fcps::learner::bocps::{Bocps, BocpsConfig};
use fcps::learner::fcps::{Fcps, FcpsConfig};
use fcps::learner::outcome::{OutcomeConfig, OutcomeLearner};
use fcps::learner::{Context, Learner, Settings};
use fcps::sim::parity::random_launches;
use fcps::sim::{Physics, Record};
use fcps::task::{EnvContext, TargetContext};
use fcps::world::World;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn world() -> World {
    World::load("paper", 1).unwrap_or_else(|e| panic!("{e}"))
}

fn trained(w: &World, n: usize, learner: &mut dyn Learner) {
    let sim = Physics::Analytic.backend(w);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for (k, l) in random_launches(&w.launch, n, 3).iter().enumerate() {
        let shot = sim
            .shoot(l, &w.noise, &mut rng, Record::ImpactOnly)
            .unwrap_or_else(|e| panic!("{e}"));
        let target = TargetContext {
            x_m: (k % 7) as f64 - 3.0,
            y_m: (k % 5) as f64 - 2.0,
        };
        let reward = w.reward.reward(&target, shot.flight.impact_xy(), l);
        let ctx = Context {
            target,
            env: EnvContext::default(),
        };
        learner
            .observe(&ctx, &shot, reward)
            .unwrap_or_else(|e| panic!("{e}"));
    }
}

fn benches(c: &mut Criterion) {
    let w = world();
    let ctx = Context {
        target: TargetContext {
            x_m: 4.0,
            y_m: -6.0,
        },
        env: EnvContext::default(),
    };
    let rapier = Physics::Rapier.backend(&w);
    let grid = w.evaluation_contexts(8);
    let mut g = c.benchmark_group("fcps");
    g.sample_size(20);
    for n in [100, 400] {
        let mut f = Fcps::new(
            FcpsConfig::new(Settings::Authors, &[]),
            w.launch,
            w.targets,
            w.reward,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        trained(&w, n, &mut f);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        g.bench_with_input(BenchmarkId::new("propose", n), &n, |b, _| {
            b.iter(|| f.choose(black_box(&ctx), &mut rng))
        });
        g.bench_with_input(
            BenchmarkId::new("checkpoint (64 greedy + shots)", n),
            &n,
            |b, _| b.iter(|| evaluate(&f, rapier.as_ref(), &w, &grid, None, n, &mut rng)),
        );
    }
    g.finish();
    let mut g = c.benchmark_group("bocps");
    g.sample_size(20);
    for n in [100, 400] {
        let mut b0 = Bocps::new(BocpsConfig::new(Settings::Authors, &[]), w.launch)
            .unwrap_or_else(|e| panic!("{e}"));
        trained(&w, n, &mut b0);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        g.bench_with_input(BenchmarkId::new("propose", n), &n, |b, _| {
            b.iter(|| b0.choose(black_box(&ctx), &mut rng))
        });
        g.bench_with_input(
            BenchmarkId::new("checkpoint (64 greedy + shots)", n),
            &n,
            |b, _| b.iter(|| evaluate(&b0, rapier.as_ref(), &w, &grid, None, n, &mut rng)),
        );
    }
    g.finish();
    let mut g = c.benchmark_group("outcome");
    g.sample_size(20);
    for n in [100, 400] {
        let mut o =
            OutcomeLearner::new(OutcomeConfig::new(Settings::Tuned, &[]), w.launch, w.reward)
                .unwrap_or_else(|e| panic!("{e}"));
        trained(&w, n, &mut o);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        g.bench_with_input(BenchmarkId::new("propose", n), &n, |b, _| {
            b.iter(|| o.choose(black_box(&ctx), &mut rng))
        });
        g.bench_with_input(BenchmarkId::new("64 greedy searches", n), &n, |b, _| {
            b.iter(|| o.greedy_many(black_box(&grid), &mut rng))
        });
        g.bench_with_input(
            BenchmarkId::new("checkpoint (64 greedy + shots)", n),
            &n,
            |b, _| b.iter(|| evaluate(&o, rapier.as_ref(), &w, &grid, None, n, &mut rng)),
        );
    }
    g.finish();
}

criterion_group!(learner, benches);
criterion_main!(learner);
