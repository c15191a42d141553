//! Worlds as data: `worlds/*.toml` → [`WorldSpec`] (serde) → checked once → [`World`].
//!
//! A world holds everything the simulator and the reward need: gravity, launch bounds, the target
//! square, launch noise, reward weights, the ball, flight limits, rapier's settings and the one
//! [`Terrain`]. It feeds `sim` (the backends) and `task` (bounds and reward).
//!
//! `--world` takes `random` (the paper's generator), a shipped name (embedded in the binary, so it
//! works from any directory) or a path to a file.

mod environment;
mod error;
mod spec;
pub mod terrain;

pub use environment::Environment;
pub use error::WorldError;
pub use spec::{
    BallSpec, DrawnFrom, FlightSpec, HillsSpec, MAX_GRID_SIDE, MAX_SPEED_MPS, RandomHills,
    RapierParams, TargetBox, TerrainSpec, WorldSpec,
};
pub use terrain::{Hill, Terrain};

use std::path::Path;

use crate::task::{
    Context, EnvContext, Launch, LaunchBounds, LaunchNoise, RewardWeights, TargetContext,
};

impl TargetBox {
    /// `n × n` targets at linspace(min, max, n) in x and y, row-major by y (n = 1: the centre).
    pub fn grid(&self, n: usize) -> Vec<TargetContext> {
        let lin = |iv: crate::task::Interval, i: usize| {
            if n <= 1 {
                0.5 * (iv.min + iv.max)
            } else {
                iv.min + iv.width() * i as f64 / (n - 1) as f64
            }
        };
        (0..n)
            .flat_map(|iy| {
                (0..n).map(move |ix| TargetContext {
                    x_m: lin(self.x_m, ix),
                    y_m: lin(self.y_m, iy),
                })
            })
            .collect()
    }
}

/// FNV-1a (64-bit) of a text: the content hashes of worlds and caches, and the stream seeds.
pub fn text_hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The worlds shipped inside the binary: (name, TOML text).
pub const SHIPPED: [(&str, &str); 4] = [
    ("paper", include_str!("../../worlds/paper.toml")),
    ("flat", include_str!("../../worlds/flat.toml")),
    ("fixed-hills", include_str!("../../worlds/fixed-hills.toml")),
    ("powder", include_str!("../../worlds/powder.toml")),
];

/// A checked world, ready to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// Its name.
    pub name: String,
    /// Free text.
    pub description: Option<String>,
    /// Gravitational acceleration, m/s² (acts along −z).
    pub gravity_mps2: f64,
    /// The box of commanded launches.
    pub launch: LaunchBounds,
    /// The target square.
    pub targets: TargetBox,
    /// Launch noise of training shots.
    pub noise: LaunchNoise,
    /// Reward weights.
    pub reward: RewardWeights,
    /// Ball radius, metres.
    pub ball_radius_m: f64,
    /// Longest flight simulated, seconds.
    pub flight_max_secs: f64,
    /// rapier's integration settings.
    pub rapier: RapierParams,
    /// The true surface.
    pub terrain: Terrain,
    /// Generator and seed, when the hills were drawn.
    pub drawn_from: Option<DrawnFrom>,
    /// The environment-type context, if the world has one.
    pub environment: Option<Environment>,
}

impl World {
    /// Loads `--world ARG` with `--seed SEED`: `random` (alias of the shipped `paper` generator), a
    /// shipped name, or a file path.
    pub fn load(arg: &str, seed: u64) -> Result<World, WorldError> {
        Self::load_with(arg, seed, &[])
    }

    /// Loads `--world ARG` like [`World::load`], with fields of its file replaced first: each
    /// override is a dotted path into the world file (e.g. `terrain.cell_m`, `hills.height_m`) and
    /// a TOML value. A path that is not in the file is an error naming it.
    pub fn load_with(
        arg: &str,
        seed: u64,
        overrides: &[(String, toml::Value)],
    ) -> Result<World, WorldError> {
        let (spec, source) = Self::spec_with(arg, overrides)?;
        spec.check(&source, seed)
    }

    /// The spec `--world ARG` names, with `overrides` applied (see [`World::load_with`]), and the
    /// name its errors give its source: what a world is before its seed draws the hills (a
    /// generator's spec is shared by every world it draws).
    pub fn spec_with(
        arg: &str,
        overrides: &[(String, toml::Value)],
    ) -> Result<(WorldSpec, String), WorldError> {
        let name = if arg == "random" { "paper" } else { arg };
        let (text, source) = match SHIPPED.iter().find(|(n, _)| *n == name) {
            Some((_, t)) => (t.to_string(), name.to_string()),
            None => {
                let path = Path::new(arg);
                if !path.exists() {
                    return Err(WorldError::Unknown {
                        name: arg.to_string(),
                        known: std::iter::once("random")
                            .chain(SHIPPED.iter().map(|(n, _)| *n))
                            .collect::<Vec<_>>()
                            .join(", "),
                    });
                }
                let text = crate::input::read_text(path, crate::input::TEXT_FILE_LIMIT).map_err(
                    |source| WorldError::Io {
                        path: path.to_path_buf(),
                        source,
                    },
                )?;
                (text, path.display().to_string())
            }
        };
        if overrides.is_empty() {
            return Ok((WorldSpec::from_toml(&text, &source)?, source));
        }
        let parse_err = |message: String| WorldError::Parse {
            source_name: source.clone(),
            message,
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| parse_err(e.to_string()))?;
        for (path, value) in overrides {
            let mut node = &mut table;
            let parts: Vec<&str> = path.split('.').collect();
            for (i, part) in parts.iter().enumerate() {
                if i + 1 == parts.len() {
                    match node.get_mut(*part) {
                        Some(slot) => *slot = value.clone(),
                        None => {
                            return Err(parse_err(format!(
                                "override `{path}`: the world file has no field `{part}` there"
                            )));
                        }
                    }
                } else {
                    node = match node.get_mut(*part) {
                        Some(toml::Value::Table(t)) => t,
                        _ => {
                            return Err(parse_err(format!(
                                "override `{path}`: the world file has no table `{part}`"
                            )));
                        }
                    };
                }
            }
        }
        let spec: WorldSpec = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| parse_err(format!("after overrides: {e}")))?;
        Ok((spec, source))
    }

    /// Loads a world file.
    pub fn from_file(path: &Path, seed: u64) -> Result<World, WorldError> {
        let text =
            crate::input::read_text(path, crate::input::TEXT_FILE_LIMIT).map_err(|source| {
                WorldError::Io {
                    path: path.to_path_buf(),
                    source,
                }
            })?;
        let source_name = path.display().to_string();
        WorldSpec::from_toml(&text, &source_name)?.check(&source_name, seed)
    }

    /// A hash of everything that defines this world (its concrete spec: hills, settings, the
    /// generator and seed it was drawn with), as 16 hex digits: two worlds with the same name and
    /// seed but any other difference have different ones.
    pub fn content_hash(&self) -> String {
        format!("{:016x}", text_hash(&self.to_spec().to_toml()))
    }

    /// The world's height of the ground at the cannon, metres.
    pub fn cannon_ground_m(&self) -> f64 {
        self.terrain.height(0.0, 0.0)
    }

    /// The ball's starting centre: one radius above the ground at the origin (world frame).
    pub fn ball_start_in_world(&self) -> [f64; 3] {
        [0.0, 0.0, self.cannon_ground_m() + self.ball_radius_m]
    }

    /// The paper's evaluation grid: `n × n` targets at linspace(min, max, n) in x and y (row-major by
    /// y), over the target square (paper: n = 8).
    pub fn target_grid(&self, n: usize) -> Vec<TargetContext> {
        self.targets.grid(n)
    }

    /// The concrete spec of this world: its hills listed one by one. Loads back to an identical
    /// world (floats are written in shortest round-trip form).
    pub fn to_spec(&self) -> WorldSpec {
        WorldSpec {
            name: self.name.clone(),
            description: self.description.clone(),
            gravity_mps2: self.gravity_mps2,
            launch: self.launch,
            targets: self.targets,
            noise: self.noise,
            reward: self.reward,
            ball: BallSpec {
                radius_m: self.ball_radius_m,
            },
            terrain: TerrainSpec {
                half_extent_m: self.terrain.half_extent_m(),
                cell_m: self.terrain.cell_m(),
            },
            flight: FlightSpec {
                max_secs: self.flight_max_secs,
            },
            rapier: self.rapier,
            hills: HillsSpec::Fixed {
                hill: self.terrain.hills().to_vec(),
            },
            drawn_from: self.drawn_from.clone(),
            environment: self.environment,
        }
    }

    /// The environment contexts of evaluation: one empty context without an environment.
    pub fn evaluation_envs(&self) -> Vec<EnvContext> {
        self.environment
            .map_or_else(|| vec![EnvContext::default()], |e| e.evaluation_contexts())
    }

    /// The evaluation contexts: every grid target (`n × n`, [`World::target_grid`]) in every
    /// evaluation environment (environment-major; just the grid for the paper's cannon).
    pub fn evaluation_contexts(&self, n: usize) -> Vec<Context> {
        let targets = self.target_grid(n);
        self.evaluation_envs()
            .into_iter()
            .flat_map(|env| {
                targets.iter().map(move |t| Context {
                    target: *t,
                    env: env.clone(),
                })
            })
            .collect()
    }

    /// The launch this world flies for `launch` in `env` (its environment acts, if it has one).
    pub fn flown(&self, launch: &Launch, env: &EnvContext) -> Launch {
        self.environment.map_or(*launch, |e| e.act(launch, env))
    }

    /// Length scales of the environment dimensions for the learners (empty without one).
    pub fn env_length_scales(&self) -> Vec<f64> {
        self.environment
            .map(|e| e.length_scales())
            .unwrap_or_default()
    }
}
