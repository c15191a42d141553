//! One shot through each backend, a checkpoint's 64 rapier shots (one by one and in one batch)
//! and the same 64 on the analytic model (the oracle's), the oracle's search for one target, and
//! building a world's terrain, on the paper's world, seed 1.
//! The benchmark shot is elevation 45°, speed 5 m/s (about 7 s of flight at g = 0.981).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

use fcps::sim::Ballistics;
use fcps::sim::analytic::AnalyticBallistics;
use fcps::sim::authors::AuthorsBallistics;
use fcps::sim::rapier::RapierBallistics;
use fcps::task::Launch;
use fcps::world::{Terrain, World};

const SHOT: Launch = Launch {
    elevation_rad: std::f64::consts::FRAC_PI_4,
    azimuth_rad: 0.0,
    speed_mps: 5.0,
};

fn paper_world() -> World {
    World::load("paper", 1).unwrap_or_else(|e| panic!("paper world: {e}"))
}

fn shots(c: &mut Criterion) {
    let world = paper_world();
    let mut group = c.benchmark_group("shot");
    let rapier = RapierBallistics::new(&world);
    let analytic = AnalyticBallistics::new(&world);
    let authors = AuthorsBallistics::new(&world);
    group.bench_function("rapier", |b| b.iter(|| rapier.impact(black_box(&SHOT))));
    group.bench_function("analytic", |b| b.iter(|| analytic.impact(black_box(&SHOT))));
    group.bench_function("authors", |b| b.iter(|| authors.impact(black_box(&SHOT))));
    group.finish();
}

/// A checkpoint's worth of shots (64 launches drawn in the paper's launch box), flown one by one
/// and as one batch (`Ballistics::impacts`: rapier flies them in one physics world).
fn grid_shots(c: &mut Criterion) {
    let world = paper_world();
    let launches = fcps::sim::parity::random_launches(&world.launch, 64, 1);
    let rapier = RapierBallistics::new(&world);
    let mut group = c.benchmark_group("64 shots");
    group.bench_function("rapier one by one", |b| {
        b.iter(|| {
            black_box(&launches)
                .iter()
                .map(|l| rapier.impact(l))
                .collect::<Vec<_>>()
        })
    });
    group.bench_function("rapier in one batch", |b| {
        b.iter(|| rapier.impacts(black_box(&launches)))
    });
    // The oracle's model: its searches fly hundreds of thousands of these per world.
    let analytic = AnalyticBallistics::new(&world);
    group.bench_function("analytic", |b| {
        b.iter(|| analytic.impacts(black_box(&launches)))
    });
    group.finish();
}

/// The analytic model with its miss bound hidden: the oracle flies every candidate on it.
struct Unbounded<'a>(&'a AnalyticBallistics);

impl Ballistics for Unbounded<'_> {
    fn fly(
        &self,
        realised: &Launch,
        record: fcps::sim::Record,
    ) -> Result<fcps::sim::Flight, fcps::sim::SimError> {
        self.0.fly(realised, record)
    }
}

/// The oracle's search for one grid target (the 44th of the 8 × 8 grid: (3, 4) m, behind a hill)
/// with the grid's budget and the training targets', on the analytic model alone, with the miss
/// bound (the candidates it rules out are not flown) and without it.
fn oracle(c: &mut Criterion) {
    use fcps::experiment::oracle::{
        ORACLE_FAMILY, OracleBudget, OracleProblem, landing_family, solve_target_with,
    };
    use rand::SeedableRng;
    let world = paper_world();
    let target = world.evaluation_contexts(8)[43].target;
    let analytic = AnalyticBallistics::new(&world);
    let unbounded = Unbounded(&analytic);
    let seeds = landing_family(
        &world.launch,
        &target,
        world.gravity_mps2,
        world.ball_start_in_world()[2],
        world.terrain.height(target.x_m, target.y_m) + world.ball_radius_m,
        1.0,
        ORACLE_FAMILY,
    );
    let mut group = c.benchmark_group("oracle");
    group.sample_size(20);
    for (name, budget) in [
        ("grid target", OracleBudget::GRID),
        ("training target", OracleBudget::TRAINING),
    ] {
        for (variant, sim) in [
            ("", &analytic as &dyn Ballistics),
            (", every candidate flown", &unbounded),
        ] {
            let problem = OracleProblem {
                analytic: sim,
                physics: sim,
                bounds: &world.launch,
                reward: &world.reward,
                target: &target,
                act: &|l: &Launch| *l,
                seeds: &seeds,
            };
            group.bench_function(format!("{name}{variant}"), |b| {
                b.iter(|| {
                    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
                    solve_target_with(black_box(&problem), &budget, &mut rng)
                })
            });
        }
    }
    group.finish();
}

fn terrain(c: &mut Criterion) {
    let world = paper_world();
    let hills = world.terrain.hills().to_vec();
    let mut group = c.benchmark_group("terrain");
    group.sample_size(20);
    group.bench_function("smooth terrain (bounds)", |b| {
        b.iter(|| Terrain::new(black_box(hills.clone()), 30.0, 0.05))
    });
    group.bench_function("rapier heightfield 1201x1201", |b| {
        b.iter(|| RapierBallistics::new(black_box(&world)))
    });
    group.finish();
}

criterion_group!(benches, shots, grid_shots, oracle, terrain);
criterion_main!(benches);
