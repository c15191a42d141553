//! The command line: clap flags ([`args`]) → checked world and launch → the library → text or JSON.

/// `eprintln!` that cannot panic: a message to standard error that cannot be written (its reader
/// gone, `fcps … 2>&1 | head`) is dropped, and the command goes on (a warning mid-experiment once
/// ended it with a panic, the runs in flight lost).
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

pub mod args;
mod interrupt;
mod notes;
mod physics;
mod policy;
mod record;

pub use interrupt::{INTERRUPTED_EXIT, remove_unfinished_files_on_interrupt};

use std::ffi::OsString;
use std::io::Write;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::builder::{PossibleValue, PossibleValuesParser};
use clap::{CommandFactory, FromArgMatches};

use crate::experiment::limits;
use crate::learner::registry::Registry;
use crate::world::World;
use args::{Cli, Command, ExperimentArgs, RunArgs, WorldArgs};

/// An error and its causes on one line, `outer: inner: …`, each cause once: a library error that
/// already writes its cause into its own message (`cannot read X: Is a directory`) is not followed
/// by that cause again.
pub fn error_message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.is_empty() {
            out = text;
        } else if !out.ends_with(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

/// True when `e` is standard output closed by its reader (`fcps parity … | head`): not a failure
/// of the command — what was asked for is done and written — so the binary ends quietly.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Runs the command line `argv` (program name first) with the methods this build ships.
pub fn run<I, T>(argv: I) -> Result<ExitCode>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    run_with(&Registry::builtin(), argv)
}

/// Runs the command line `argv` with the methods of `registry` (`--method` takes their names).
pub fn run_with<I, T>(registry: &Registry, argv: I) -> Result<ExitCode>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let methods = PossibleValuesParser::new(
        registry
            .entries()
            .iter()
            .map(|e| PossibleValue::new(e.name).help(e.about)),
    );
    let parsed = Cli::command()
        .mut_arg("method", |a| a.value_parser(methods))
        .try_get_matches_from(argv)
        .and_then(|m| Cli::from_arg_matches(&m));
    let cli = match parsed {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version are not errors; clap formats both kinds itself.
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return Ok(ExitCode::from(code));
        }
    };
    match cli.command {
        Some(Command::Shoot(a)) => physics::shoot(&a),
        Some(Command::World(a)) => physics::print_world(&a),
        Some(Command::Parity(a)) => physics::parity(&a),
        Some(Command::Experiment(a)) => experiment(registry, &a),
        Some(Command::Report(a)) => {
            report(registry, &a.dirs, a.out.as_deref().unwrap_or(&a.dirs[0]))
        }
        Some(Command::Recording(a)) => record::summary(&a.file),
        Some(Command::Policy(a)) => policy::run(registry, &a),
        None => main_run(registry, &cli.world, &cli.run),
    }
}

fn load(a: &WorldArgs) -> Result<World> {
    let world =
        World::load(&a.world, a.seed).with_context(|| format!("loading world `{}`", a.world))?;
    if let Some(note) = notes::under_resolved(&world) {
        say!("note: {note}");
    }
    Ok(world)
}

/// The main job: one learning run in one world, with a progress bar, a table and result files.
fn main_run(registry: &Registry, w: &WorldArgs, a: &RunArgs) -> Result<ExitCode> {
    use crate::experiment::{self, Observer, RunConfig, results, runner};
    use crate::learner::method::MethodId;
    limits::RUN_EPISODES.check("--episodes", a.episodes)?;
    let settings = registry.settings_for(&a.method, a.settings)?;
    let entry = registry.get(&a.method)?;
    limits::check_memory(
        "--episodes",
        a.episodes,
        limits::RUN_EPISODES,
        entry.name,
        entry.bytes_per_point2,
        1,
        limits::MemoryBudget::from_flag(a.memory_gb),
    )?;
    let record_options =
        record::options(a.record.posterior_every, a.episodes, 9, !a.record.no_record)?;
    let world = load(w)?;
    let seed = world.drawn_from.as_ref().map_or(w.seed, |d| d.seed);
    let config = RunConfig {
        method: MethodId::new(&a.method),
        settings,
        episodes: a.episodes,
        initial: 9,
        eval_every: 10,
        grid: 8,
        physics: a.physics,
        world_seed: seed,
        learner_seed: a.learner_seed,
        repeat: 0,
        overrides: Default::default(),
    };
    let learner = config.learner(registry, &world)?;
    let default_recording = crate::viewer::recording_path(&a.out, &world.name, &config);
    // --out first: the default recording lives under it.
    refuse_non_dir(&a.out, "--out")?;
    let sink = record::sink(&a.record, default_recording.clone())?;
    record::check(sink.as_ref(), a.record.save.is_some())?;
    writable_dir(&a.out, "--out")?;
    results::remove_stale_temporaries(&a.out.join("oracle"));
    let oracle = if a.no_oracle {
        None
    } else {
        // Said only when the oracle is computed: the grid in each evaluation environment
        // (`powder`: three).
        let announce = |path: &std::path::Path| {
            if a.quiet {
                return;
            }
            let (targets, contexts) = (
                config.grid * config.grid,
                world.evaluation_contexts(config.grid).len(),
            );
            let what = if contexts == targets {
                format!("{targets} grid targets")
            } else {
                format!(
                    "{targets} grid targets in {} environments ({contexts} contexts)",
                    contexts / targets.max(1)
                )
            };
            say!(
                "computing the oracle for {what} (cached in {})",
                path.display()
            );
        };
        Some(
            runner::cached_oracle(&world, config.grid, a.physics, seed, &a.out, &announce)
                .context("the oracle")?,
        )
    };
    struct Progress(indicatif::ProgressBar);
    impl Observer for Progress {
        fn on_shot(&mut self, _: &experiment::EpisodeRecord, _: &dyn crate::learner::Learner) {
            self.0.inc(1);
        }
        fn on_checkpoint(&mut self, cp: &experiment::Checkpoint, _: &dyn crate::learner::Learner) {
            self.0
                .set_message(format!("grid reward {:.3}", cp.mean_reward));
        }
    }
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(a.episodes as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} episodes, {elapsed} (eta {eta}) {msg}",
        ) {
            b.set_style(style.progress_chars("=> "));
        }
        b.set_prefix(format!(
            "{} {} in {} seed {seed}",
            config.method,
            settings.name(),
            world.name
        ));
        b
    };
    let mut session = record::Session::open(
        &world,
        &config,
        learner.surfaces(),
        sink,
        &record_options,
        oracle.as_deref(),
        &default_recording,
    )?;
    let mut progress = Progress(bar);
    let result = experiment::run(
        &world,
        &config,
        learner,
        oracle,
        &mut experiment::Tee(&mut progress, session.observer()),
    )?;
    progress.0.finish_and_clear();
    let dir = results::write_run(&a.out, &result)
        .with_context(|| format!("writing results under {}", a.out.display()))?;
    // The recording is finished before anything is printed: a reader that stops early (`| head`)
    // must not cost it.
    let finished = session.finish();
    // With the recording on standard output (`--save -`) the run's own text goes to stderr.
    let to_stdout = a.record.save.as_deref() == Some(std::path::Path::new("-"));
    let mut out: Box<dyn Write> = if to_stdout {
        Box::new(std::io::stderr().lock())
    } else {
        Box::new(std::io::stdout().lock())
    };
    // The table's write may fail (its reader gone); a recording not delivered still decides the
    // status, so it is looked at first.
    let table = |out: &mut dyn Write| -> std::io::Result<()> {
        writeln!(
            out,
            "{} ({} settings) in world {} seed {seed}, {} physics, {} episodes in {:.1} s",
            config.method,
            settings.name(),
            world.name,
            a.physics.name(),
            a.episodes,
            result.wall_secs
        )?;
        writeln!(
            out,
            "{:>8}  {:>16}  {:>12}",
            "episode", "mean grid reward", "mean regret"
        )?;
        for c in &result.checkpoints {
            let regret = c.mean_regret.map_or("-".to_string(), |r| format!("{r:.4}"));
            writeln!(
                out,
                "{:>8}  {:>16.4}  {:>12}",
                c.episode, c.mean_reward, regret
            )?;
        }
        if let Some(o) = &result.oracle {
            let mean = o.iter().map(|t| t.reward).sum::<f64>() / o.len().max(1) as f64;
            writeln!(out, "oracle mean grid reward {mean:.4}")?;
            let flat: Option<Vec<f64>> = o.iter().map(|t| t.flat_ground_reward).collect();
            if let Some(flat) = flat {
                let f = flat.iter().sum::<f64>() / flat.len().max(1) as f64;
                writeln!(
                    out,
                    "flat-ground physics (best flat-ground launches, flown here) mean grid reward {f:.4}, regret {:.4}",
                    mean - f
                )?;
            }
        }
        writeln!(out, "results: {}", dir.display())?;
        Ok(())
    };
    let written = table(&mut *out);
    if let Some((line, true)) = &finished {
        // A recording was asked for and not delivered: the run's results are kept, and the exit
        // status says it.
        drop(out);
        say!("{line}");
        return Ok(ExitCode::from(1));
    }
    written?;
    if let Some((line, _)) = finished {
        writeln!(out, "{line}")?;
    }
    Ok(ExitCode::SUCCESS)
}

fn experiment(registry: &Registry, a: &ExperimentArgs) -> Result<ExitCode> {
    use crate::experiment::runner::{Arm, ExperimentSpec, Progress, run_experiment};
    let mut spec = match &a.file {
        Some(path) => ExperimentSpec::from_file(path, registry)?,
        None => a.preset.spec(registry),
    };
    if let Some(n) = a.worlds {
        spec.seeds = (1..=limits::WORLDS.check("--worlds", n)? as u64).collect();
    }
    if let Some(e) = a.episodes {
        spec.episodes = limits::EXPERIMENT_EPISODES.check("--episodes", e)?;
    }
    if let Some(r) = a.repeats {
        spec.repeats = limits::REPEATS.check("--repeats", r)?;
    }
    if let Some(p) = a.physics {
        spec.physics = p;
    }
    if !a.methods.is_empty() {
        spec.arms =
            Arm::all_named(registry, &a.methods).map_err(|e| anyhow::anyhow!("--methods: {e}"))?;
    }
    spec.check_runs(spec.points.len())?;
    notes::note_under_resolved(&spec);
    let record_options = record::options(
        a.posterior_every,
        spec.episodes,
        spec.initial,
        a.record.is_some(),
    )?;
    if a.record.is_some() && !crate::viewer::AVAILABLE {
        bail!(
            "--record needs the viewer: this fcps was built without the `viewer` cargo feature (rebuild with default features)"
        );
    }
    if let Some(t) = a.threads {
        limits::THREADS.check("--threads", t)?;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()
        .context("starting the worker threads")?;
    let total = crate::experiment::runner::work_list(&spec, a.shard).len();
    if let Some((k, n)) = a.shard
        && total == 0
    {
        bail!(
            "--shard {k}/{n} selects no world: the experiment has {} world(s), so K is allowed up to {}",
            spec.seeds.len(),
            spec.seeds.len().min(n)
        );
    }
    let hungriest = spec
        .arms
        .iter()
        .map(|arm| registry.get(arm.method.as_str()))
        .collect::<Result<Vec<_>, _>>()?
        .into_iter()
        .max_by(|x, y| x.bytes_per_point2.total_cmp(&y.bytes_per_point2));
    if let Some(entry) = hungriest {
        let source = if a.episodes.is_some() {
            "--episodes".to_string()
        } else if let Some(file) = &a.file {
            file.display().to_string()
        } else {
            format!("--preset {}", a.preset.name())
        };
        limits::check_memory(
            &source,
            spec.episodes,
            limits::EXPERIMENT_EPISODES,
            entry.name,
            entry.bytes_per_point2,
            pool.current_num_threads().min(total),
            limits::MemoryBudget::from_flag(a.memory_gb),
        )?;
    }
    writable_dir(&a.out, "--out")?;
    if let Some(dir) = &a.record {
        writable_dir(dir, "--record")?;
    }
    struct Bar {
        bar: indicatif::ProgressBar,
        done: std::sync::Mutex<std::collections::BTreeMap<String, usize>>,
        record: Option<(std::path::PathBuf, crate::viewer::RecordOptions)>,
    }
    impl Progress for Bar {
        fn observer<'w>(
            &self,
            world: &'w crate::world::World,
            config: &crate::experiment::RunConfig,
            surfaces: &'static [crate::learner::SurfaceSpec],
            oracle: &[crate::experiment::oracle::OracleTarget],
        ) -> Box<dyn crate::experiment::Observer + 'w> {
            #[cfg(feature = "viewer")]
            if let Some((dir, options)) = &self.record {
                let path = crate::viewer::recording_path(dir, &world.name, config);
                let sink = crate::viewer::Sink::Save(path);
                match crate::viewer::Recorder::open(
                    world,
                    config,
                    surfaces,
                    &sink,
                    options.clone(),
                    Some(oracle),
                ) {
                    Ok(r) => return Box::new(r),
                    Err(e) => self.bar.suspend(|| say!("warning: not recording: {e}")),
                }
            }
            #[cfg(not(feature = "viewer"))]
            let _ = (&self.record, world, config, surfaces, oracle);
            Box::new(crate::experiment::NoObserver)
        }
        fn run_done(&self, arm: &Arm, _skipped: bool) {
            if let Ok(mut d) = self.done.lock() {
                *d.entry(arm.label()).or_default() += 1;
                self.bar.set_message(
                    d.iter()
                        .map(|(k, v)| format!("{k} {v}"))
                        .collect::<Vec<_>>()
                        .join("  "),
                );
            }
            self.bar.inc(1);
        }
    }
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(total as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "[{bar:30}] {pos}/{len} runs, {elapsed} (eta {eta})  {msg}",
        ) {
            b.set_style(style.progress_chars("=> "));
        }
        b
    };
    let progress = Bar {
        bar,
        done: std::sync::Mutex::new(Default::default()),
        record: a.record.clone().map(|d| (d, record_options)),
    };
    let started = Instant::now();
    let outcome = pool.install(|| run_experiment(registry, &spec, &a.out, a.shard, &progress))?;
    progress.bar.finish_and_clear();
    if !a.quiet {
        say!(
            "{} runs done, {} already complete, in {:.1} s ({} worlds{} × {} arms × {} episodes, {} physics)",
            outcome.ran,
            outcome.skipped,
            started.elapsed().as_secs_f64(),
            spec.seeds.len(),
            if spec.repeats > 1 {
                format!(" × {} repeats", spec.repeats)
            } else {
                String::new()
            },
            spec.arms.len(),
            spec.episodes,
            spec.physics.name()
        );
    }
    for p in &outcome.problems {
        say!("warning: {p}");
    }
    let code = report(registry, std::slice::from_ref(&a.out), &a.out)?;
    if let Some(dir) = &a.record {
        let mut files: Vec<_> = std::fs::read_dir(dir)
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "rrd"))
                    .collect()
            })
            .unwrap_or_default();
        files.sort();
        if let Some(first) = files.first() {
            writeln!(
                std::io::stdout(),
                "recordings: {} in {} (open one with: rerun {})",
                files.len(),
                dir.display(),
                first.display()
            )?;
        }
    }
    Ok(code)
}

/// Makes `dir` (with its parents) if missing; refuses a path that is not a directory, before any
/// work is done ([`refuse_non_dir`]).
fn writable_dir(dir: &std::path::Path, flag: &str) -> Result<()> {
    refuse_non_dir(dir, flag)?;
    std::fs::create_dir_all(dir).with_context(|| format!("{flag} {}", dir.display()))
}

/// Refuses `dir` (given as `flag`) if it, or the nearest part of its path that exists, is not a
/// directory (no directory could be made there); creates nothing.
fn refuse_non_dir(dir: &std::path::Path, flag: &str) -> Result<()> {
    match crate::input::nearest_existing(dir) {
        Some(a) if !a.is_dir() => {
            let what = if a == dir {
                "not a directory".to_string()
            } else {
                format!("{} is not a directory", a.display())
            };
            bail!(
                "{flag} {}: {what} (allowed: a directory, made if missing)",
                dir.display()
            )
        }
        _ => Ok(()),
    }
}

fn report(
    registry: &Registry,
    dirs: &[std::path::PathBuf],
    out: &std::path::Path,
) -> Result<ExitCode> {
    if let Some(d) = dirs.iter().find(|d| !d.is_dir()) {
        bail!(
            "{}: not a directory (allowed: experiment directories, each with a `runs/` inside)",
            d.display()
        );
    }
    writable_dir(out, "--out")?;
    let loaded = crate::report::load(dirs);
    for p in &loaded.problems {
        say!("warning: not used: {p}");
    }
    if loaded.curves.is_empty() {
        bail!(
            "no usable results in {}",
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let summary = crate::report::write_report(registry, &loaded, out)
        .with_context(|| format!("writing the report into {}", out.display()))?;
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{summary}")?;
    writeln!(
        stdout,
        "report: {}/{{curves.csv, summary.md, regret_map.md, curves.png/svg, compute.png/svg, regret_map.png/svg}}",
        out.display()
    )?;
    Ok(ExitCode::SUCCESS)
}
