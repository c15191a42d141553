//! FCPS-BO's hot paths on paper world 1 (authors' settings, analytic shots to build the history):
//! one propose at n = 100 and 400 stored shots, and one evaluation checkpoint (64 greedy
//! optimisations and 64 noise-free rapier shots) at n = 100 and 400. BO-CPS's propose beside it.
//! The outcome learner (tuned): propose, and the 64 greedy searches of a checkpoint alone (the
//! shots quoted apart, in the checkpoint bench), at n = 100 and 400, its propose also in the
//! baseline instructions (no AVX2). The active learners (authors' counts): one whole training
//! episode (representers, p_opt, the DIRECT query search), the representer step alone and the
//! query search alone, at n = 100 and 400.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;

use fcps::experiment::evaluate;
use fcps::gp::simd;
use fcps::learner::active::{EsModel, query_box, random_context};
use fcps::learner::bocps::{Bocps, BocpsConfig};
use fcps::learner::entropy::{EntropySearch, EsSpec, NegLoss};
use fcps::learner::fcps::{Fcps, FcpsConfig};
use fcps::learner::method::LearnerOverrides;
use fcps::learner::optimise::maximise;
use fcps::learner::outcome::{OutcomeConfig, OutcomeLearner};
use fcps::learner::registry::Registry;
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
        // The same in the baseline instructions (what a CPU without AVX2 runs; same values).
        g.bench_with_input(
            BenchmarkId::new("propose, baseline instructions", n),
            &n,
            |b, _| b.iter(|| simd::baseline(|| o.choose(black_box(&ctx), &mut rng))),
        );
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
    let mut g = c.benchmark_group("active");
    g.sample_size(10);
    let registry = Registry::builtin();
    for n in [100, 400] {
        for name in ["fcps-active", "aces"] {
            let mut l = registry
                .build(name, Settings::Authors, &w, &LearnerOverrides::default())
                .unwrap_or_else(|e| panic!("{e}"));
            trained(&w, n, l.as_mut());
            let mut rng = ChaCha8Rng::seed_from_u64(2);
            g.bench_with_input(
                BenchmarkId::new(format!("{name} episode"), n),
                &n,
                |b, _| b.iter(|| l.choose(black_box(&ctx), &mut rng)),
            );
        }
        let mut f = Fcps::new(
            FcpsConfig::new(Settings::Authors, &[]),
            w.launch,
            w.targets,
            w.reward,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        trained(&w, n, &mut f);
        let mut b0 = Bocps::new(BocpsConfig::new(Settings::Authors, &[]), w.launch)
            .unwrap_or_else(|e| panic!("{e}"));
        trained(&w, n, &mut b0);
        let models: [(&str, &dyn EsModelRef, EsSpec, usize); 2] = [
            (
                "fcps-active",
                &f,
                fcps::learner::fcps_active::es_spec(Settings::Authors),
                0,
            ),
            (
                "aces",
                &b0,
                fcps::learner::aces::es_spec(Settings::Authors),
                2,
            ),
        ];
        for (name, m, spec, k) in models {
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let ctxs: Vec<Context> = (0..spec.contexts)
                .map(|_| random_context(&w.targets, None, &mut rng))
                .collect();
            let (outputs, pairs) = m.outputs(&ctxs);
            let theta = m.theta().clone();
            // The query search's episode from a seed of its own, and each of its searches from
            // the same seed: what it is timed on does not depend on how many times the
            // representers' bench ran before it (which draws from `rng`).
            let es_rng = &mut ChaCha8Rng::seed_from_u64(4);
            let es = EntropySearch::new(m.gp(), outputs.clone(), &pairs, &theta, spec, es_rng)
                .unwrap_or_else(|e| panic!("{e}"));
            let search_rng = ChaCha8Rng::seed_from_u64(5);
            g.bench_with_input(
                BenchmarkId::new(format!("{name} representers"), n),
                &n,
                |b, _| {
                    b.iter(|| {
                        EntropySearch::new(m.gp(), outputs.clone(), &pairs, &theta, spec, &mut rng)
                    })
                },
            );
            let intervals = [w.targets.x_m, w.targets.y_m];
            let qbox = query_box(&intervals[..k], &theta);
            g.bench_with_input(
                BenchmarkId::new(format!("{name} query search"), n),
                &n,
                |b, _| {
                    b.iter(|| {
                        let rng = &mut search_rng.clone();
                        maximise(&NegLoss { es: &es }, &qbox, &spec.search, &[], rng)
                    })
                },
            );
        }
    }
    g.finish();
}

/// The parts of an [`EsModel`] the benches use, object-safe.
trait EsModelRef {
    fn gp(&self) -> &fcps::gp::Gp;
    fn theta(&self) -> &fcps::learner::optimise::SearchBox;
    fn outputs(&self, ctxs: &[Context]) -> (fcps::gp::Outputs, Vec<(Vec<f64>, usize)>);
}

impl<M: EsModel> EsModelRef for M {
    fn gp(&self) -> &fcps::gp::Gp {
        self.es_gp()
    }
    fn theta(&self) -> &fcps::learner::optimise::SearchBox {
        self.theta_box()
    }
    fn outputs(&self, ctxs: &[Context]) -> (fcps::gp::Outputs, Vec<(Vec<f64>, usize)>) {
        self.representer_outputs(ctxs)
    }
}

criterion_group!(learner, benches);
criterion_main!(learner);
