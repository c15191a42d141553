//! The Rerun viewer: an [`crate::experiment::Observer`] that streams a run's scenes and GP
//! posteriors to a live viewer or to an `.rrd` file. The learners and simulators know nothing of
//! it; everything it shows comes through the observer hooks and [`crate::learner::Learner::inspect`].
//!
//! What is logged (entity paths in [`paths`]; timelines `episode` and, for flights, `sim_time`):
//! - static: the whole terrain as a mesh coloured by height ([`TERRAIN_MESH_CELL_M`] spacing
//!   over the target square and [`TERRAIN_MESH_MARGIN_M`] around it, [`TERRAIN_MESH_OUTER_CELL_M`]
//!   beyond), the cannon and a labelled ring around it
//!   (`assets/cannon-*.obj`), the target square and the evaluation grid, the world's axes
//!   (right-handed, Z up, metres);
//! - each episode: the target, the flown trajectory (and the ball along it on `sim_time`), the
//!   impact point, the reward, the noise-free intended shot (flown by the analytic model), the
//!   cannon turned to the commanded launch;
//! - at each episode that is a multiple of [`RecordOptions::posterior_every`] and that the learner
//!   chose in (not the random initial shots): each surface the
//!   learner offers ([`crate::learner::Learner::surfaces`]; for the GP learners the posterior mean
//!   and sd of reward and the acquisition) over an azimuth × elevation grid at the chosen speed
//!   ([`PosteriorGrid`]), by the panel convention below;
//! - each checkpoint: the grid targets coloured by achieved reward, the greedy launches' impact
//!   points, and the learning curves (mean grid reward, regret, the oracle) as scalar series.
//!
//! The panel convention: a learner-defined surface named `NAME` becomes
//! `posterior/NAME/image` (viridis, coloured over its [`crate::learner::Scale`]: each image's own
//! range, or a fixed one), `posterior/NAME/values` (the values as an f32 tensor, dimensions
//! elevation × azimuth, with the colour range) and `posterior/NAME/chosen` (the chosen θ's pixel),
//! in a 2-D panel titled with the surface's title in the default layout. A new learner adds
//! panels by declaring surfaces; the viewer needs no change.
//!
//! Without the `viewer` cargo feature only the sink choice and the colour map exist here.

pub mod colormap;
#[cfg(feature = "viewer")]
mod layout;
#[cfg(feature = "viewer")]
mod logger;
#[cfg(feature = "viewer")]
mod panel;
#[cfg(feature = "viewer")]
pub mod read;
#[cfg(feature = "viewer")]
mod recorder;
#[cfg(feature = "viewer")]
mod scene;

use std::path::{Path, PathBuf};

use crate::experiment::RunConfig;

#[cfg(feature = "viewer")]
pub use recorder::{Finished, OpenError, Recorder};

/// True when this build can record (the `viewer` cargo feature).
pub const AVAILABLE: bool = cfg!(feature = "viewer");

/// Spacing of the terrain mesh shown in the viewer over the target square and its margin,
/// metres (the physics uses its own, finer grid).
pub const TERRAIN_MESH_CELL_M: f64 = 0.25;

/// The fine part of the mesh covers the target square and this much around it, metres.
pub const TERRAIN_MESH_MARGIN_M: f64 = 3.0;

/// Spacing of the mesh from there to the terrain's edges, metres (the mesh covers the whole
/// terrain: every impact lies on it).
pub const TERRAIN_MESH_OUTER_CELL_M: f64 = 1.0;

/// Rewards are coloured over this range (clamped), so colours compare across checkpoints.
pub const REWARD_COLOUR_RANGE: [f64; 2] = [-2.0, 0.0];

/// The rerun URL `--connect` uses without an address.
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// Write an `.rrd` file (to a temporary name, renamed when the run ends).
    Save(PathBuf),
    /// Stream to a running viewer at this URL (`rerun+http://HOST:PORT/proxy`).
    Connect(String),
    /// Start a viewer (the `rerun` program on the PATH) listening on this port and stream to it;
    /// a process already listening there is used instead (Rerun's own rule).
    Spawn {
        /// The viewer's port (Rerun's default: [`DEFAULT_PORT`]).
        port: u16,
    },
}

/// How a recording file is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SaveMode {
    /// To `PATH.partial`, renamed over `PATH` when the run ends (a new path or a regular file).
    Rename,
    /// Straight into the path, which is never replaced (a FIFO or a character device such as
    /// `/dev/null` or `/dev/stdout`).
    Direct,
}

/// A `--save` path that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "--save {path}: {why}; allowed: a new or regular file (replaced when the run ends), a FIFO or a character device (written into)"
)]
pub struct SavePathError {
    /// The path as given.
    pub path: String,
    /// What is wrong.
    pub why: &'static str,
}

/// How a recording at `path` would be written (`-`: standard output, direct), checked before any
/// work: a path ending in `/`, a
/// directory and any other non-regular file (a socket, a block device) are refused. A missing
/// parent directory is not an error (the recorder creates it); a parent that exists as something
/// other than a directory is (the recording could never be written there).
pub fn save_mode(path: &Path) -> Result<SaveMode, SavePathError> {
    let refuse = |why| SavePathError {
        path: path.display().to_string(),
        why,
    };
    if path == Path::new("-") {
        return Ok(SaveMode::Direct);
    }
    if path.as_os_str().to_string_lossy().ends_with('/') {
        return Err(refuse("a path ending in `/` names a directory"));
    }
    let Ok(meta) = std::fs::metadata(path) else {
        let existing = path.parent().and_then(crate::input::nearest_existing);
        if existing.is_some_and(|a| !a.is_dir()) {
            return Err(refuse("a parent on its path exists and is not a directory"));
        }
        return Ok(SaveMode::Rename);
    };
    let t = meta.file_type();
    if t.is_dir() {
        return Err(refuse("it is a directory"));
    }
    if t.is_file() {
        return Ok(SaveMode::Rename);
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() || t.is_char_device() {
            return Ok(SaveMode::Direct);
        }
    }
    Err(refuse(
        "it is neither a regular file nor a FIFO or character device",
    ))
}

/// The `--connect` forms accepted, for error messages.
pub const ACCEPTED_CONNECT_FORMS: &str = "accepted: HOST:PORT, http://HOST:PORT, rerun+http://HOST:PORT or rerun+http://HOST:PORT/proxy (what `rerun` prints)";

/// The port a Rerun viewer listens on unless told otherwise.
pub const DEFAULT_PORT: u16 = 9876;

impl Sink {
    /// `--connect [ADDR]`: a full `rerun+http://…` URL, or `HOST:PORT`, or nothing (the default).
    pub fn connect(addr: Option<&str>) -> Result<Sink, ConnectError> {
        let Some(a) = addr.map(str::trim).filter(|a| !a.is_empty()) else {
            return Ok(Sink::Connect(DEFAULT_CONNECT_URL.to_string()));
        };
        let addr = || a.to_string();
        let rest = match a.split_once("://") {
            None => a,
            Some(("rerun+http" | "http", rest)) => rest,
            Some(("rerun+https" | "https", _)) => return Err(ConnectError::Tls { addr: addr() }),
            Some(("rerun", _)) => return Err(ConnectError::DataPlatform { addr: addr() }),
            Some(_) => return Err(ConnectError::Form { addr: addr() }),
        };
        // HOST:PORT, then nothing, `/` or `/proxy` (the viewer's gRPC endpoint).
        let (hostport, path) = rest.split_once('/').unwrap_or((rest, ""));
        if !matches!(path, "" | "proxy" | "proxy/") {
            return Err(ConnectError::Form { addr: addr() });
        }
        let (host, port) = hostport
            .rsplit_once(':')
            .ok_or_else(|| ConnectError::Form { addr: addr() })?;
        let port: u16 = port
            .parse()
            .ok()
            .filter(|p| *p > 0)
            .ok_or_else(|| ConnectError::Port {
                addr: addr(),
                port: port.to_string(),
            })?;
        if host.is_empty() {
            return Err(ConnectError::EmptyHost { addr: addr() });
        }
        Ok(Sink::Connect(format!("rerun+http://{host}:{port}/proxy")))
    }
}

/// A `--connect` address that is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConnectError {
    /// Neither `HOST:PORT` nor a URL of an accepted form.
    #[error("--connect `{addr}`: expected HOST:PORT; {ACCEPTED_CONNECT_FORMS}")]
    Form {
        /// As given.
        addr: String,
    },
    /// TLS (`https`, `rerun+https`): not in this build.
    #[error(
        "--connect `{addr}`: TLS (https) cannot work in this build (the Rerun SDK here speaks plain http); {ACCEPTED_CONNECT_FORMS}"
    )]
    Tls {
        /// As given.
        addr: String,
    },
    /// `rerun://`: Rerun's data-platform address (TLS), not a viewer's.
    #[error(
        "--connect `{addr}`: rerun:// names a Rerun data platform over TLS, not a viewer; {ACCEPTED_CONNECT_FORMS}"
    )]
    DataPlatform {
        /// As given.
        addr: String,
    },
    /// The port is not 1 to 65535.
    #[error("--connect `{addr}`: port `{port}` is not 1 to 65535; {ACCEPTED_CONNECT_FORMS}")]
    Port {
        /// As given.
        addr: String,
        /// The port part.
        port: String,
    },
    /// Nothing before the `:`.
    #[error("--connect `{addr}`: the host is empty; {ACCEPTED_CONNECT_FORMS}")]
    EmptyHost {
        /// As given.
        addr: String,
    },
}

/// The azimuth × elevation grid of the posterior images, at the episode's chosen speed.
///
/// Pixel (row i, column j) of a `width × height` image shows the launch with
/// azimuth = az_min + (j + ½)·(az_max − az_min)/width (left to right) and
/// elevation = el_max − (i + ½)·(el_max − el_min)/height (top row = steepest), over the world's
/// launch bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PosteriorGrid {
    /// Columns (azimuth).
    pub width: usize,
    /// Rows (elevation).
    pub height: usize,
}

impl PosteriorGrid {
    /// The default: 64 × 32 (5.6° of azimuth and 2.4° of elevation per pixel in the paper's
    /// world).
    pub const DEFAULT: PosteriorGrid = PosteriorGrid {
        width: 64,
        height: 32,
    };

    /// The launches of every pixel, row-major (θ = elevation, azimuth, speed).
    pub fn thetas(&self, bounds: &crate::task::LaunchBounds, speed_mps: f64) -> Vec<f64> {
        let (az, el) = (bounds.azimuth_rad, bounds.elevation_rad);
        let mut out = Vec::with_capacity(self.width * self.height * 3);
        for i in 0..self.height {
            let e = el.max - (i as f64 + 0.5) * (el.max - el.min) / self.height as f64;
            for j in 0..self.width {
                let a = az.min + (j as f64 + 0.5) * (az.max - az.min) / self.width as f64;
                out.extend_from_slice(&[e, a, speed_mps]);
            }
        }
        out
    }

    /// Where a launch falls on the image, in pixel coordinates (x right, y down; pixel centres
    /// at half-integers).
    pub fn pixel_of(
        &self,
        bounds: &crate::task::LaunchBounds,
        l: &crate::task::Launch,
    ) -> [f64; 2] {
        let (az, el) = (bounds.azimuth_rad, bounds.elevation_rad);
        [
            (l.azimuth_rad - az.min) / (az.max - az.min) * self.width as f64,
            (el.max - l.elevation_rad) / (el.max - el.min) * self.height as f64,
        ]
    }
}

/// What a recorder logs and how long it waits for a viewer.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordOptions {
    /// Posterior images at the episodes that are multiples of this and that the learner chose in
    /// (0 = never).
    pub posterior_every: usize,
    /// Their resolution.
    pub grid: PosteriorGrid,
    /// Longest wait for a viewer to take the data when the run ends.
    pub flush_timeout: std::time::Duration,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            posterior_every: 10,
            grid: PosteriorGrid::DEFAULT,
            flush_timeout: std::time::Duration::from_secs(5),
        }
    }
}

/// The recording of a run under `dir`, named by world, seed, method, settings and physics (the
/// same name as its result directory).
pub fn recording_path(dir: &Path, world: &str, config: &RunConfig) -> PathBuf {
    dir.join(format!("{}.rrd", recording_name(world, config)))
}

/// A run's name: `WORLD-seedS-METHOD-SETTINGS-PHYSICS`, then `-rR` for a repeat R > 0 and
/// `-pHASH` for a sweep point (the hash its result file names too), so no two runs of an
/// experiment share one.
pub fn recording_name(world: &str, config: &RunConfig) -> String {
    format!(
        "{world}-seed{}-{}-{}-{}{}",
        config.world_seed,
        config.method.as_str(),
        config.settings.name(),
        config.physics.name(),
        crate::experiment::stored::run_suffix(config.repeat, &config.overrides)
    )
}

/// Entity paths of a recording.
pub mod paths {
    /// World frame (view coordinates).
    pub const WORLD: &str = "world";
    /// Terrain mesh.
    pub const TERRAIN: &str = "world/terrain";
    /// Cannon (turned by azimuth each episode).
    pub const CANNON: &str = "world/cannon";
    /// The cannon's carriage model.
    pub const CANNON_BASE: &str = "world/cannon/base";
    /// Cannon barrel (tilted by elevation each episode).
    pub const BARREL: &str = "world/cannon/barrel";
    /// The barrel's model.
    pub const BARREL_MODEL: &str = "world/cannon/barrel/model";
    /// A labelled ring around the cannon, so the 0.3 m cannon is found at any zoom.
    pub const CANNON_MARK: &str = "world/cannon_mark";
    /// Outline of the target square.
    pub const TARGET_SQUARE: &str = "world/targets/square";
    /// The evaluation targets.
    pub const TARGET_GRID: &str = "world/targets/grid";
    /// The episode's target.
    pub const SHOT_TARGET: &str = "world/shot/target";
    /// The flown trajectory.
    pub const SHOT_TRAJECTORY: &str = "world/shot/trajectory";
    /// The ball along the trajectory (on `sim_time`).
    pub const SHOT_BALL: &str = "world/shot/ball";
    /// The impact point (label: the reward).
    pub const SHOT_IMPACT: &str = "world/shot/impact";
    /// The noise-free intended flight.
    pub const SHOT_INTENDED: &str = "world/shot/intended";
    /// Evaluation targets, coloured by achieved reward.
    pub const EVAL_TARGETS: &str = "world/eval/targets";
    /// Impact points of the greedy launches.
    pub const EVAL_IMPACTS: &str = "world/eval/impacts";
    /// Target-to-impact segments of the greedy launches.
    pub const EVAL_MISSES: &str = "world/eval/misses";
    /// Where a learner that models impacts predicted each greedy shot to land (checkpoints).
    pub const EVAL_PREDICTED: &str = "world/eval/predicted";
    /// From each predicted impact to the actual one (checkpoints).
    pub const EVAL_PREDICTION_ERRORS: &str = "world/eval/prediction_errors";
    /// Posterior images: `posterior/NAME/{image,values,chosen}` for each surface the learner
    /// offers.
    pub const POSTERIOR: &str = "posterior";
    /// Training reward per episode.
    pub const TRAINING_REWARD: &str = "curves/training_reward";
    /// Mean grid reward per checkpoint.
    pub const GRID_REWARD: &str = "curves/grid_reward";
    /// Mean regret per checkpoint.
    pub const REGRET: &str = "curves/regret";
    /// The oracle's mean grid reward.
    pub const ORACLE_REWARD: &str = "curves/oracle_reward";
    /// The run's configuration (markdown).
    pub const INFO: &str = "run/info";
    /// Text log of posterior snapshots and checkpoints.
    pub const LOG: &str = "run/log";
}

#[cfg(test)]
mod tests {
    use super::Sink;

    #[test]
    fn connect_addresses() {
        assert_eq!(
            Sink::connect(None),
            Ok(Sink::Connect(super::DEFAULT_CONNECT_URL.into()))
        );
        assert_eq!(
            Sink::connect(Some("127.0.0.1:9000")),
            Ok(Sink::Connect("rerun+http://127.0.0.1:9000/proxy".into()))
        );
        for (given, want) in [
            ("http://127.0.0.1:9876", "rerun+http://127.0.0.1:9876/proxy"),
            ("rerun+http://h:9877/proxy", "rerun+http://h:9877/proxy"),
            ("rerun+http://h:9877", "rerun+http://h:9877/proxy"),
            ("http://h:9877/", "rerun+http://h:9877/proxy"),
            ("localhost:9000", "rerun+http://localhost:9000/proxy"),
        ] {
            assert_eq!(
                Sink::connect(Some(given)),
                Ok(Sink::Connect(want.to_string())),
                "{given}"
            );
        }
        for bad in [
            "https://h:9876",
            "rerun+https://h:9876/proxy",
            "rerun://h:9876/proxy",
            "ftp://h:1",
            "http://h:9876/other",
            "http://h",
        ] {
            let e = Sink::connect(Some(bad)).map_err(|e| e.to_string());
            assert!(
                e.as_ref().is_err_and(|m| m.contains("accepted: HOST:PORT")),
                "{bad}: {e:?}"
            );
        }
        assert!(Sink::connect(Some("nohost")).is_err());
        assert!(Sink::connect(Some("h:0")).is_err());
        assert!(Sink::connect(Some("h:99999")).is_err());
    }
}
