//! Raw flags (clap derive). [`super::run`] turns them into checked values.

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::{Args, Parser, Subcommand};

use crate::experiment::limits::{
    self, EXPERIMENT_EPISODES, Limit, PARITY_LAUNCHES, POSTERIOR_EVERY, RUN_EPISODES, THREADS,
};
use crate::experiment::runner::Preset;
use crate::learner::Settings;
use crate::sim::Physics;

/// A parser of one of `all` by name, each listed with its one-line help.
fn named<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
    about: fn(T) -> &'static str,
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(
        all.iter()
            .map(move |t| PossibleValue::new(name(*t)).help(about(*t))),
    )
    .try_map(move |s: String| {
        all.iter()
            .copied()
            .find(|t| name(*t) == s)
            .ok_or_else(|| format!("`{s}` is not one of the possible values"))
    })
}

/// A whole number in `[min, max]`; anything else (negative, fractional, an exponent, too large)
/// is refused with what is allowed — clap's own parser says "invalid digit" or takes `-5` for a
/// flag. Long inputs are shown cut.
fn whole(s: &str, min: u64, max: u64) -> Result<u64, String> {
    let t = s.trim();
    match t.parse::<u64>() {
        Ok(v) if (min..=max).contains(&v) => Ok(v),
        _ => Err(format!(
            "`{}` is not allowed: a whole number from {min} to {max}",
            shown(t)
        )),
    }
}

/// A user's input as an error shows it: at most 24 characters, `…` where it was cut.
fn shown(t: &str) -> String {
    let cut = if t.chars().count() > 24 { "…" } else { "" };
    format!("{}{cut}", t.chars().take(24).collect::<String>())
}

fn limit(l: Limit) -> impl Fn(&str) -> Result<usize, String> + Clone + Send + Sync + 'static {
    move |s| whole(s, l.min, l.max).map(|v| v as usize)
}

fn memory_gb(s: &str) -> Result<f64, String> {
    let t = s.trim();
    match t.parse::<f64>() {
        Ok(v) if (0.001..=limits::MAX_MEMORY_GB).contains(&v) => Ok(v),
        _ => Err(format!(
            "`{}` is not allowed: a number of GB from 0.001 to {}",
            shown(t),
            limits::MAX_MEMORY_GB
        )),
    }
}

fn seed(s: &str) -> Result<u64, String> {
    whole(s, 0, u64::MAX)
}

fn port(s: &str) -> Result<u16, String> {
    whole(s, 1, u64::from(u16::MAX)).map(|v| v as u16)
}

fn physics() -> impl TypedValueParser<Value = Physics> {
    named(&Physics::ALL, Physics::name, Physics::about)
}

fn settings() -> impl TypedValueParser<Value = Settings> {
    named(&Settings::ALL, Settings::name, Settings::about)
}

fn preset() -> impl TypedValueParser<Value = Preset> {
    named(&Preset::ALL, Preset::name, Preset::about)
}

/// Factored Contextual Policy Search with Bayesian Optimization on a physics-grounded toy cannon.
#[derive(Debug, Parser)]
#[command(name = "fcps", version, args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// What to do; without one, the main learning run in the chosen world.
    #[command(subcommand)]
    pub command: Option<Command>,
    /// The world of the main run.
    #[command(flatten)]
    pub world: WorldArgs,
    /// The main run's settings.
    #[command(flatten)]
    pub run: RunArgs,
}

/// The main learning run.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Learning method (the possible values are the registered methods).
    #[arg(long, default_value = "fcps")]
    pub method: String,
    /// The authors' settings or this project's tuned ones (default: the method's own default,
    /// `authors` for the paper's methods).
    #[arg(long, value_parser = settings())]
    pub settings: Option<Settings>,
    /// Episodes in all, the 9 random initial ones included (1 to 100000); the greedy policy is
    /// evaluated every 10 and after the last.
    #[arg(long, default_value_t = 100, allow_negative_numbers = true, value_parser = limit(RUN_EPISODES))]
    pub episodes: usize,
    /// Simulator of training and evaluation shots.
    #[arg(long, value_parser = physics(), default_value = "rapier")]
    pub physics: Physics,
    /// Directory for results (created if missing).
    #[arg(long, default_value = "runs")]
    pub out: std::path::PathBuf,
    /// Extra seed of the learner's own random choices (0 to 2^64 − 1).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = seed)]
    pub learner_seed: u64,
    /// Skip the oracle (no regret column).
    #[arg(long)]
    pub no_oracle: bool,
    /// Memory the run may use, GB: refused before it starts if its episodes need more (its GP
    /// matrices grow as the square of the episodes). Default: what the system reports available;
    /// no check where it reports none. 0.001 to 1000000.
    #[arg(long, value_name = "GB", allow_negative_numbers = true, value_parser = memory_gb)]
    pub memory_gb: Option<f64>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Where the run's recording goes (default: saved beside the results).
    #[command(flatten)]
    pub record: RecordArgs,
}

/// The recording of the main run (Rerun): one sink at most; without one it is saved as
/// `OUT/WORLD-seedS-METHOD-SETTINGS-PHYSICS.rrd`.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// Start a Rerun viewer (the `rerun` program on the PATH) listening on PORT (default 9876)
    /// and stream to it; a program already listening there is used instead (Rerun's rule). If
    /// none can start, the recording is saved instead.
    #[arg(long, group = "sink", num_args = 0..=1, value_name = "PORT", default_missing_value = "9876", allow_negative_numbers = true, value_parser = port)]
    pub spawn: Option<u16>,
    /// Stream to a running Rerun viewer: HOST:PORT, http://HOST:PORT or rerun+http://HOST:PORT[/proxy]
    /// (default 127.0.0.1:9876; https and rerun:// are refused: no TLS in this build). With no
    /// viewer there, the recording is saved instead; the run finishes either way.
    #[arg(long, group = "sink", num_args = 0..=1, value_name = "ADDR", default_missing_value = "")]
    pub connect: Option<String>,
    /// Save the recording to this file (by convention `.rrd`; replaced only if a regular file; a
    /// FIFO or a device is written into; `-` for standard output, the run's text then on stderr).
    #[arg(long, group = "sink", value_name = "FILE")]
    pub save: Option<std::path::PathBuf>,
    /// Do not record.
    #[arg(long, group = "sink")]
    pub no_record: bool,
    /// Posterior images at the episodes that are multiples of N and the learner chose in (not the
    /// random initial ones): with N = 10 at the checkpoints' episodes (0: none; 1 to 100000
    /// otherwise).
    #[arg(long, default_value_t = 10, value_name = "N", allow_negative_numbers = true, value_parser = limit(POSTERIOR_EVERY))]
    pub posterior_every: usize,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Fire one shot and print where it lands.
    Shoot(ShootArgs),
    /// Print a world as concrete TOML (a generator's hills drawn with the seed); it loads back to
    /// the identical terrain.
    World(WorldArgs),
    /// Fly random launches through two backends and report how far apart they land.
    Parity(ParityArgs),
    /// Run arms (a preset's passive ones, or those of --methods) on many worlds (resumable, shardable), then write the report.
    Experiment(ExperimentArgs),
    /// Write curves.csv, summary.md, regret_map.md and the figures (curves, compute, regret_map: PNG and SVG) from result directories (shards are merged).
    Report(ReportArgs),
    /// Summarise a Rerun recording (.rrd): entity paths, rows, episodes.
    Recording(RecordingArgs),
    /// Load a run's learned policy and print its greedy launch for a target (or the whole
    /// evaluation grid): the launch, the expected reward and its sd, and the predicted impact
    /// point where the learner models it.
    Policy(PolicyArgs),
}

/// `fcps policy`.
#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["target", "grid"])))]
pub struct PolicyArgs {
    /// The run: its directory (holding result.json, as the main run writes it) or an
    /// experiment's result file (OUT/runs/*.json).
    pub run: std::path::PathBuf,
    /// The target: `X,Y` in metres, inside the world's target square.
    #[arg(long, allow_negative_numbers = true, value_parser = parse_xy)]
    pub target: Option<[f64; 2]>,
    /// The environment context of --target, comma-separated (only for a world that has one;
    /// default: the middle of its range).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_delimiter = ',',
        requires = "target"
    )]
    pub env: Vec<f64>,
    /// Every target of the run's evaluation grid, in every evaluation environment: the run's last
    /// checkpoint's launches, recomputed by the loaded learner and compared with the saved ones.
    #[arg(long)]
    pub grid: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Memory the replay of the run's shots may use, GB: refused before it starts if its
    /// episodes need more. Default: what the system reports available; no check where it
    /// reports none. 0.001 to 1000000.
    #[arg(long, value_name = "GB", allow_negative_numbers = true, value_parser = memory_gb)]
    pub memory_gb: Option<f64>,
}

/// `fcps recording`.
#[derive(Debug, Args)]
pub struct RecordingArgs {
    /// The .rrd file.
    pub file: std::path::PathBuf,
}

/// `fcps experiment`.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Preset: `paper` (50 worlds × 400 episodes) or `quick` (4 × 100).
    #[arg(long, value_parser = preset(), default_value = "quick", conflicts_with = "file")]
    pub preset: Preset,
    /// An experiment file (TOML: a preset, overrides, `[set]` and `[sweep]` parameters); the
    /// other flags still override it.
    #[arg(long)]
    pub file: Option<std::path::PathBuf>,
    /// Number of worlds (seeds 1..=N), overriding the preset (1 to 10000).
    #[arg(long, allow_negative_numbers = true, value_parser = limit(limits::WORLDS))]
    pub worlds: Option<usize>,
    /// Runs per arm and world, overriding the file (1 to 1000; default 1): repeat r re-seeds the
    /// targets, initial shots, noise and learner of each world (same hills), and the report shows
    /// the spread between worlds and within them.
    #[arg(long, allow_negative_numbers = true, value_parser = limit(limits::REPEATS))]
    pub repeats: Option<usize>,
    /// Episodes per run, overriding the preset (10 to 100000).
    #[arg(long, allow_negative_numbers = true, value_parser = limit(EXPERIMENT_EPISODES))]
    pub episodes: Option<usize>,
    /// Arms to run, e.g. `fcps:authors,bocps:tuned` (default: every registered arm).
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Physics, overriding the preset.
    #[arg(long, value_parser = physics())]
    pub physics: Option<Physics>,
    /// Output directory.
    #[arg(long, default_value = "runs/experiment")]
    pub out: std::path::PathBuf,
    /// Worker threads (default: all cores; 1 to 1024). Results do not depend on it.
    #[arg(long, allow_negative_numbers = true, value_parser = limit(THREADS))]
    pub threads: Option<usize>,
    /// Memory the runs in flight may use together, GB: refused before any work if the episodes
    /// need more (a run's GP matrices grow as the square of its episodes; one run per thread).
    /// Default: what the system reports available; no check where it reports none. 0.001 to
    /// 1000000.
    #[arg(long, value_name = "GB", allow_negative_numbers = true, value_parser = memory_gb)]
    pub memory_gb: Option<f64>,
    /// Run only shard K of N (`K/N`, 1 ≤ K ≤ N): worlds whose index ≡ K − 1 (mod N).
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Record every run that runs now as DIR/WORLD-seedS-METHOD-SETTINGS-PHYSICS[-rR][-pHASH].rrd
    /// (Rerun; `-rR` for a repeat R > 0, `-pHASH` for a sweep point).
    #[arg(long, value_name = "DIR")]
    pub record: Option<std::path::PathBuf>,
    /// With --record: posterior images at the learner-chosen episodes that are multiples of N
    /// (0: none).
    #[arg(long, default_value_t = 10, value_name = "N", requires = "record", allow_negative_numbers = true, value_parser = limit(POSTERIOR_EVERY))]
    pub posterior_every: usize,
}

/// `fcps report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Experiment directories (each with a `runs/` inside) to merge.
    #[arg(required = true)]
    pub dirs: Vec<std::path::PathBuf>,
    /// Where to write the report (default: the first directory).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
}

/// Parses `K/N`.
fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("expected K/N, got `{s}`"))?;
    let k: usize = k
        .trim()
        .parse()
        .map_err(|_| format!("shard index `{k}` is not a whole number"))?;
    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("shard count `{n}` is not a whole number"))?;
    if n == 0 || k == 0 || k > n {
        return Err(format!("shard {k}/{n} is out of range: allowed 1 ≤ K ≤ N"));
    }
    Ok((k, n))
}

/// Which world.
#[derive(Debug, Clone, Args)]
pub struct WorldArgs {
    /// `random` (the paper's generator), a shipped world (paper, flat, fixed-hills, powder) or a
    /// TOML file.
    #[arg(long, default_value = "random")]
    pub world: String,
    /// Seed of a generator world's hills (ignored by concrete worlds; 0 to 2^64 − 1).
    #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = seed)]
    pub seed: u64,
}

/// `fcps shoot`.
#[derive(Debug, Args)]
pub struct ShootArgs {
    #[command(flatten)]
    /// The world.
    pub world: WorldArgs,
    /// Commanded elevation, radians (within the world's launch bounds).
    #[arg(long, allow_negative_numbers = true)]
    pub elevation_rad: f64,
    /// Commanded azimuth, radians, counter-clockwise from +x (within the world's bounds).
    #[arg(long, allow_negative_numbers = true)]
    pub azimuth_rad: f64,
    /// Commanded speed, m/s (within the world's bounds).
    #[arg(long, allow_negative_numbers = true)]
    pub speed_mps: f64,
    /// Score the shot against this target: `X,Y` in metres.
    #[arg(long, allow_negative_numbers = true, value_parser = parse_xy)]
    pub target: Option<[f64; 2]>,
    /// Simulator backend.
    #[arg(long, value_parser = physics(), default_value = "rapier")]
    pub physics: Physics,
    /// Apply the world's training launch noise, drawn from this seed (default: no noise).
    #[arg(long, allow_negative_numbers = true, value_parser = seed)]
    pub noise_seed: Option<u64>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Include the sampled trajectory (JSON only: needs --json).
    #[arg(long, requires = "json")]
    pub trajectory: bool,
}

/// `fcps parity`.
#[derive(Debug, Args)]
pub struct ParityArgs {
    #[command(flatten)]
    /// The world.
    pub world: WorldArgs,
    /// Number of random launches (1 to 10000000).
    #[arg(long, default_value_t = 200, allow_negative_numbers = true, value_parser = limit(PARITY_LAUNCHES))]
    pub launches: usize,
    /// Seed of the launch draws.
    #[arg(long, default_value_t = 7, allow_negative_numbers = true, value_parser = seed)]
    pub launch_seed: u64,
    /// Override rapier's step length, seconds.
    #[arg(long)]
    pub dt_secs: Option<f64>,
    /// Override the heightfield cell size, metres.
    #[arg(long)]
    pub cell_m: Option<f64>,
    /// Compare against this backend (the other side is rapier).
    #[arg(long, value_parser = physics(), default_value = "analytic")]
    pub against: Physics,
    /// Landings at an incidence below this are reported apart as grazing, radians.
    #[arg(long, default_value_t = 0.1)]
    pub steep_incidence_rad: f64,
    /// Also list the N launches with the largest gaps (0 to 10000000).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = limit(PARITY_LAUNCHES.with_min(0)))]
    pub worst: usize,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Largest target coordinate `--target` takes, metres (a reward of a point this far is still a
/// finite number).
const MAX_TARGET_M: f64 = 1e6;

/// Parses `X,Y`.
fn parse_xy(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y] = parts.as_slice() else {
        return Err(format!("expected X,Y (two numbers in metres), got `{s}`"));
    };
    let num = |v: &str| {
        v.parse::<f64>()
            .ok()
            .filter(|f| f.abs() <= MAX_TARGET_M)
            .ok_or_else(|| {
                format!(
                    "`{}` is not allowed: a number of metres from -{MAX_TARGET_M} to {MAX_TARGET_M}",
                    shown(v)
                )
            })
    };
    Ok([num(x)?, num(y)?])
}
