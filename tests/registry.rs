//! Contract of the method registry: a method registered by a program — here a throwaway one that
//! lives in this test binary only and always shoots the centre of the launch box — runs through
//! the main run, the experiment and the report with no other change: the CLI takes its name, the
//! experiment runs its arm, the report pairs it with the baseline its entry names, and the
//! recording draws the surface it declares. The shipped binary does not know it. A learner that
//! chooses its own context trains and is scored there, and only inside the world.

use std::path::Path;
use std::process::ExitCode;

use fcps::learner::method::{Chooses, MethodEntry, Setup};
use fcps::learner::registry::Registry;
use fcps::learner::{
    Choice, Context, Inspection, Learner, LearnerError, Scale, Settings, SurfaceSpec,
};
use fcps::sim::Shot;
use fcps::task::Launch;
use rand::Rng;

use crate::common::{fcps, fresh};

/// Always the centre of the launch box.
#[derive(Clone)]
struct Centre {
    launch: Launch,
    seen: usize,
}

const SURFACES: &[SurfaceSpec] = &[SurfaceSpec {
    name: "distance",
    title: "distance from the centre launch",
    scale: Scale::Fixed { lo: 0.0, hi: 5.0 },
}];

impl Learner for Centre {
    fn name(&self) -> &'static str {
        "centre"
    }
    fn choose(&mut self, drawn: &Context, _rng: &mut dyn Rng) -> Result<Choice, LearnerError> {
        Ok(Choice {
            ctx: drawn.clone(),
            launch: self.launch,
        })
    }
    fn observe(&mut self, _: &Context, _: &Shot, _: f64) -> Result<(), LearnerError> {
        self.seen += 1;
        Ok(())
    }
    fn greedy(&self, _: &Context, _: &mut dyn Rng) -> Launch {
        self.launch
    }
    fn surfaces(&self) -> &'static [SurfaceSpec] {
        SURFACES
    }
    fn inspect(&self, _: &Context, thetas: &[f64]) -> Result<Inspection, LearnerError> {
        let c = [
            self.launch.elevation_rad,
            self.launch.azimuth_rad,
            self.launch.speed_mps,
        ];
        Ok(Inspection {
            values: vec![
                thetas
                    .chunks_exact(3)
                    .map(|t| {
                        t.iter()
                            .zip(c)
                            .map(|(a, b)| (a - b).powi(2))
                            .sum::<f64>()
                            .sqrt()
                    })
                    .collect(),
            ],
        })
    }
    fn n_observed(&self) -> usize {
        self.seen
    }
    fn snapshot(&self) -> Box<dyn Learner> {
        Box::new(self.clone())
    }
}

fn build(s: &Setup<'_>) -> Result<Box<dyn Learner>, LearnerError> {
    let b = s.world.launch;
    let mid = |iv: fcps::task::Interval| 0.5 * (iv.min + iv.max);
    Ok(Box::new(Centre {
        launch: Launch {
            elevation_rad: mid(b.elevation_rad),
            azimuth_rad: mid(b.azimuth_rad),
            speed_mps: mid(b.speed_mps),
        },
        seen: 0,
    }))
}

const CENTRE: MethodEntry = MethodEntry {
    name: "centre",
    about: "always the centre of the launch box (a test method)",
    settings: &[Settings::Authors],
    default_settings: Settings::Authors,
    baseline: Some("fcps"),
    chooses: Chooses::Nothing,
    build,
    bytes_per_point2: 1.0,
    own_params: &[],
};

fn registry() -> Registry {
    Registry::builtin()
        .with(CENTRE)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn run_cli(registry: &Registry, args: &[&str]) -> ExitCode {
    let argv = std::iter::once("fcps").chain(args.iter().copied());
    fcps::cli::run_with(registry, argv).unwrap_or_else(|e| panic!("{args:?}: {e:#}"))
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_method_registered_by_a_program_runs_everywhere() {
    let r = registry();
    // The main run.
    let dir = fresh("registry-main");
    let out = dir.to_string_lossy().to_string();
    let mut args = vec![
        "--world",
        "flat",
        "--method",
        "centre",
        "--episodes",
        "20",
        "--no-oracle",
        "--quiet",
        "--out",
        &out,
    ];
    if !fcps::viewer::AVAILABLE {
        args.push("--no-record");
    }
    assert_eq!(run_cli(&r, &args), ExitCode::SUCCESS);
    let run_dir = dir.join("flat-seed1-centre-authors-rapier");
    let result: serde_json::Value =
        serde_json::from_str(&read(&run_dir.join("result.json"))).unwrap_or_else(|e| panic!("{e}"));
    let episodes = result["episodes"].as_array().cloned().unwrap_or_default();
    assert_eq!(episodes.len(), 20);
    for e in &episodes[9..] {
        let speed = e["commanded"]["speed_mps"].as_f64().unwrap_or(f64::NAN);
        assert!((speed - 2.55).abs() < 1e-12, "the centre's speed: {e}");
    }
    assert_eq!(result["config"]["method"], "centre");
    // Its declared surface reaches the recording by the panel convention.
    #[cfg(feature = "viewer")]
    {
        let rrd = dir.join("flat-seed1-centre-authors-rapier.rrd");
        let chunks = fcps::viewer::read::chunks(&rrd).unwrap_or_else(|e| panic!("{e}"));
        let summary = fcps::viewer::read::summarise(&chunks);
        for leaf in ["image", "values", "chosen"] {
            let path = format!("posterior/distance/{leaf}");
            assert!(summary.rows.contains_key(&path), "{path} missing");
        }
        assert!(!summary.rows.contains_key("posterior/mean/image"));
    }

    // The experiment and its report, paired with the baseline the entry names.
    let exp = fresh("registry-experiment");
    let exp_out = exp.to_string_lossy().to_string();
    let args = [
        "experiment",
        "--worlds",
        "1",
        "--episodes",
        "20",
        "--physics",
        "analytic",
        "--methods",
        "centre:authors,fcps:authors",
        "--out",
        &exp_out,
        "--quiet",
    ];
    assert_eq!(run_cli(&r, &args), ExitCode::SUCCESS);
    let summary = read(&exp.join("summary.md"));
    assert!(
        summary.contains("| centre:authors@analytic-e20 − fcps:authors@analytic-e20 | 1 |"),
        "{summary}"
    );
    let csv = read(&exp.join("curves.csv"));
    assert!(
        csv.lines()
            .any(|l| l.starts_with("centre:authors@analytic-e20,20,"))
    );
    // The report alone reads it again.
    assert_eq!(run_cli(&r, &["report", &exp_out]), ExitCode::SUCCESS);

    // A setting the entry does not support is refused, naming the ones it has.
    let err = fcps::cli::run_with(
        &r,
        [
            "fcps",
            "--world",
            "flat",
            "--method",
            "centre",
            "--settings",
            "tuned",
        ],
    )
    .err()
    .map(|e| format!("{e:#}"))
    .unwrap_or_default();
    assert!(
        err.contains("no `tuned` settings") && err.contains("authors"),
        "{err}"
    );
}

#[test]
fn the_shipped_binary_does_not_know_a_test_method() {
    let o = fcps(&["--world", "flat", "--method", "centre", "--no-oracle"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("centre") && err.contains("fcps") && err.contains("bocps"),
        "{err}"
    );
}

/// Chooses its own target (an active learner's shape), then the centre launch.
#[derive(Clone)]
struct Picky {
    inner: Centre,
    target: fcps::task::TargetContext,
}

impl Learner for Picky {
    fn name(&self) -> &'static str {
        "picky"
    }
    fn choose(&mut self, drawn: &Context, rng: &mut dyn Rng) -> Result<Choice, LearnerError> {
        let mut c = self.inner.choose(drawn, rng)?;
        c.ctx.target = self.target;
        Ok(c)
    }
    fn observe(&mut self, ctx: &Context, shot: &Shot, r: f64) -> Result<(), LearnerError> {
        // After the 9 random initial shots (drawn contexts), every shot is in its chosen one.
        if self.inner.seen >= 9 {
            assert_eq!(ctx.target, self.target, "told about the context it chose");
        }
        self.inner.observe(ctx, shot, r)
    }
    fn greedy(&self, ctx: &Context, rng: &mut dyn Rng) -> Launch {
        self.inner.greedy(ctx, rng)
    }
    fn surfaces(&self) -> &'static [SurfaceSpec] {
        self.inner.surfaces()
    }
    fn inspect(&self, ctx: &Context, thetas: &[f64]) -> Result<Inspection, LearnerError> {
        self.inner.inspect(ctx, thetas)
    }
    fn n_observed(&self) -> usize {
        self.inner.n_observed()
    }
    fn snapshot(&self) -> Box<dyn Learner> {
        Box::new(self.clone())
    }
}

#[test]
fn a_learner_that_chooses_its_context_trains_there_and_only_inside_the_world() {
    let w = crate::common::world("flat", 1);
    let config = |name: &str| fcps::experiment::RunConfig {
        method: crate::common::method(name),
        settings: Settings::Authors,
        episodes: 12,
        initial: 9,
        eval_every: 0,
        grid: 2,
        physics: fcps::sim::Physics::Analytic,
        world_seed: 1,
        learner_seed: 0,
        repeat: 0,
        overrides: Default::default(),
    };
    let picky = |x_m: f64| {
        let launch = Launch {
            elevation_rad: 0.6,
            azimuth_rad: 1.0,
            speed_mps: 3.0,
        };
        Box::new(Picky {
            inner: Centre { launch, seen: 0 },
            target: fcps::task::TargetContext { x_m, y_m: 1.0 },
        })
    };
    let r = fcps::experiment::run(
        &w,
        &config("picky"),
        picky(1.0),
        None,
        &mut fcps::experiment::NoObserver,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    // The initial shots keep the drawn targets; then the chosen one, scored for it.
    assert!(r.episodes[..9].iter().all(|e| e.target.x_m != 1.0));
    for e in &r.episodes[9..] {
        assert_eq!((e.target.x_m, e.target.y_m), (1.0, 1.0));
        let want = w.reward.reward(
            &e.target,
            [e.impact_in_world[0], e.impact_in_world[1]],
            &e.commanded,
        );
        assert_eq!(e.reward.to_bits(), want.to_bits());
    }
    // A target outside the square is refused, never flown.
    let err = fcps::experiment::run(
        &w,
        &config("picky"),
        picky(50.0),
        None,
        &mut fcps::experiment::NoObserver,
    )
    .err()
    .map(|e| e.to_string())
    .unwrap_or_default();
    assert!(
        err.contains("episode 10") && err.contains("(50, 1)"),
        "{err}"
    );
    // A learner is run only under its own method's name.
    let err = fcps::experiment::run(
        &w,
        &config("fcps"),
        picky(1.0),
        None,
        &mut fcps::experiment::NoObserver,
    )
    .err()
    .map(|e| e.to_string())
    .unwrap_or_default();
    assert!(err.contains("`fcps`") && err.contains("`picky`"), "{err}");
}
