//! The recorder's logging thread: everything it receives becomes Rerun archetypes.

use re_sdk::RecordingStream;
use re_sdk::log::TimeColumn;
use re_sdk_types::archetypes::{
    Image, LineStrips3D, Points2D, Points3D, Scalars, Tensor, TextLog, Transform3D,
};
use re_sdk_types::datatypes::{Angle, RotationAxisAngle, TensorBuffer, TensorData};

use super::scene::{self, colour, f32x3};
use super::{RecordOptions, colormap, panel, paths};
use crate::experiment::{Checkpoint, EpisodeRecord, RunConfig};
use crate::learner::{Context, Learner, Scale, SurfaceSpec};
use crate::sim::{Ballistics, Record, TrajectorySample};
use crate::task::Launch;
use crate::world::World;

/// What the episode loop hands to the logging thread (owned: the loop never waits for it).
pub(super) enum Msg {
    /// A posterior snapshot: a copy of the learner as it chose, and what it chose.
    Posterior {
        episode: usize,
        sim_clock_secs: f64,
        ctx: Context,
        commanded: Launch,
        learner: Box<dyn Learner>,
    },
    /// A training shot and its flight.
    Shot {
        record: Box<EpisodeRecord>,
        trajectory: Vec<TrajectorySample>,
        sim_clock_secs: f64,
    },
    /// A checkpoint.
    Checkpoint {
        checkpoint: Box<Checkpoint>,
        /// The impact points the learner predicted for the greedy launches (a learner that models
        /// impacts).
        predicted: Option<Vec<[f64; 2]>>,
        sim_clock_secs: f64,
    },
}

/// The logging thread's state.
pub(super) struct Logger {
    pub(super) world: World,
    pub(super) options: RecordOptions,
    pub(super) analytic: Box<dyn Ballistics>,
    /// The evaluation targets on the ground, in checkpoint order.
    pub(super) eval_points: Vec<[f32; 3]>,
    /// The rings drawn around them (the same at every checkpoint; only their colours change).
    pub(super) eval_rings: Vec<Vec<[f32; 3]>>,
    pub(super) oracle_mean: Option<f64>,
    /// The learner's surfaces (one posterior panel each).
    pub(super) surfaces: &'static [SurfaceSpec],
    pub(super) log_errors: usize,
    pub(super) first_error: Option<String>,
}

impl Logger {
    /// Keeps count of failed log calls (a recording never fails the run).
    pub(super) fn note(&mut self, r: re_sdk::RecordingStreamResult<()>) {
        if let Err(e) = r {
            self.log_errors += 1;
            self.first_error.get_or_insert_with(|| e.to_string());
        }
    }

    pub(super) fn log_static(
        &self,
        rec: &RecordingStream,
        config: &RunConfig,
    ) -> re_sdk::RecordingStreamResult<()> {
        scene::log_static(rec, &self.world, config, &self.options)?;
        if self.options.posterior_every > 0 {
            for spec in self.surfaces {
                let base = format!("{}/{}", paths::POSTERIOR, spec.name);
                panel::log_static(rec, &base, &self.options.grid, &self.world.launch)?;
            }
        }
        rec.set_time_sequence("episode", 0);
        rec.set_duration_secs("sim_time", 0.0);
        log_cannon(rec, &self.world, 0.0, 0.6)
    }

    /// Logs one message at its episode and simulated time.
    pub(super) fn log(&self, rec: &RecordingStream, msg: Msg) -> re_sdk::RecordingStreamResult<()> {
        let (episode, sim_clock_secs) = match &msg {
            Msg::Posterior {
                episode,
                sim_clock_secs,
                ..
            } => (*episode, *sim_clock_secs),
            Msg::Shot {
                record,
                sim_clock_secs,
                ..
            } => (record.episode, *sim_clock_secs),
            Msg::Checkpoint {
                checkpoint,
                sim_clock_secs,
                ..
            } => (checkpoint.episode, *sim_clock_secs),
        };
        rec.set_time_sequence("episode", episode as i64);
        rec.set_duration_secs("sim_time", sim_clock_secs);
        match msg {
            Msg::Posterior {
                ctx,
                commanded,
                learner,
                ..
            } => self.log_posterior(rec, episode, &ctx, &commanded, learner.as_ref()),
            Msg::Shot {
                record, trajectory, ..
            } => self.log_shot(rec, &record, &trajectory, sim_clock_secs),
            Msg::Checkpoint {
                checkpoint,
                predicted,
                ..
            } => self.log_checkpoint(rec, &checkpoint, predicted.as_deref()),
        }
    }

    /// The posterior images of one proposal.
    fn log_posterior(
        &self,
        rec: &RecordingStream,
        episode: usize,
        ctx: &Context,
        commanded: &Launch,
        learner: &dyn Learner,
    ) -> re_sdk::RecordingStreamResult<()> {
        let grid = self.options.grid;
        let bounds = &self.world.launch;
        let thetas = grid.thetas(bounds, commanded.speed_mps);
        let n = grid.width * grid.height;
        let specs = learner.surfaces();
        let Ok(ins) = learner.inspect(ctx, &thetas) else {
            return Ok(());
        };
        if ins.values.len() != specs.len() || ins.values.iter().any(|v| v.len() != n) {
            return Ok(());
        }
        let [cx, cy] = grid.pixel_of(bounds, commanded);
        let title = format!(
            "azimuth → × elevation ↑ · target ({:.1}, {:.1}) m · {:.2} m/s · {} shots",
            ctx.target.x_m,
            ctx.target.y_m,
            commanded.speed_mps,
            learner.n_observed()
        );
        for (spec, values) in specs.iter().zip(&ins.values) {
            let range = match spec.scale {
                Scale::Auto => colormap::value_range(values),
                Scale::Fixed { lo, hi } => [lo, hi],
            };
            let base = format!("{}/{}", paths::POSTERIOR, spec.name);
            rec.log(
                format!("{base}/image"),
                &Image::from_rgb24(
                    colormap::viridis_image(values, range),
                    [grid.width as u32, grid.height as u32],
                ),
            )?;
            let data = TensorData::new(
                vec![grid.height as u64, grid.width as u64],
                TensorBuffer::F32(values.iter().map(|&v| v as f32).collect::<Vec<_>>().into()),
            );
            rec.log(
                format!("{base}/values"),
                &Tensor::new(data)
                    .with_dim_names(["elevation", "azimuth"])
                    .with_value_range(range),
            )?;
            rec.log(
                format!("{base}/chosen"),
                &Points2D::new([[cx as f32, cy as f32]])
                    .with_colors([colour::CHOSEN])
                    .with_radii([1.2]),
            )?;
            panel::log_snapshot(rec, &base, &grid, range, &title)?;
        }
        rec.log(
            paths::LOG,
            &TextLog::new(format!(
                "episode {}: posterior for target ({:.2}, {:.2}) m at speed {:.3} m/s after {} shots; chosen elevation {:.3} rad, azimuth {:.3} rad",
                episode,
                ctx.target.x_m,
                ctx.target.y_m,
                commanded.speed_mps,
                learner.n_observed(),
                commanded.elevation_rad,
                commanded.azimuth_rad
            )),
        )
    }

    fn log_shot(
        &self,
        rec: &RecordingStream,
        r: &EpisodeRecord,
        trajectory: &[TrajectorySample],
        sim_clock_secs: f64,
    ) -> re_sdk::RecordingStreamResult<()> {
        let world = &self.world;
        log_cannon(
            rec,
            world,
            r.commanded.azimuth_rad,
            r.commanded.elevation_rad,
        )?;
        rec.log(
            paths::SHOT_TARGET,
            &LineStrips3D::new([scene::ring(world, r.target.x_m, r.target.y_m, 0.35, 0.04)])
                .with_colors([colour::TARGET])
                .with_radii([0.04]),
        )?;
        let start = f32x3(world.ball_start_in_world());
        let mut path = vec![start];
        path.extend(trajectory.iter().map(|s| f32x3(s.centre_in_world)));
        path.push(f32x3(r.impact_in_world));
        rec.log(
            paths::SHOT_TRAJECTORY,
            &LineStrips3D::new([path])
                .with_colors([colour::TRAJECTORY])
                .with_radii([0.02]),
        )?;
        rec.log(
            paths::SHOT_IMPACT,
            &Points3D::new([f32x3(r.impact_in_world)])
                .with_colors([colour::IMPACT])
                .with_radii([0.12])
                .with_labels([format!("reward {:.3}", r.reward)]),
        )?;
        let intended = world.flown(&r.commanded, &r.env);
        if let Ok(f) = self.analytic.fly(&intended, Record::Trajectory) {
            let mut line = vec![start];
            line.extend(
                f.trajectory
                    .iter()
                    .flatten()
                    .map(|s| f32x3(s.centre_in_world)),
            );
            line.push(f32x3(f.impact_in_world));
            rec.log(
                paths::SHOT_INTENDED,
                &LineStrips3D::new(scene::dashed(&line, 0.25, 0.15))
                    .with_colors([colour::INTENDED])
                    .with_radii([0.015]),
            )?;
        }
        rec.log(paths::TRAINING_REWARD, &Scalars::single(r.reward))?;
        // The ball along its flight, on the cumulative `sim_time`.
        if !trajectory.is_empty() {
            let k = trajectory.len();
            let times = trajectory.iter().map(|s| sim_clock_secs + s.t_secs);
            let positions = trajectory.iter().map(|s| f32x3(s.centre_in_world));
            rec.send_columns(
                paths::SHOT_BALL,
                [
                    TimeColumn::new_sequence("episode", vec![r.episode as i64; k]),
                    TimeColumn::new_duration_secs("sim_time", times),
                ],
                Points3D::update_fields()
                    .with_positions(positions)
                    .columns_of_unit_batches()?,
            )?;
        }
        Ok(())
    }

    fn log_checkpoint(
        &self,
        rec: &RecordingStream,
        cp: &Checkpoint,
        predicted: Option<&[[f64; 2]]>,
    ) -> re_sdk::RecordingStreamResult<()> {
        let targets = &self.eval_points;
        let [lo, hi] = super::REWARD_COLOUR_RANGE;
        rec.log(
            paths::EVAL_TARGETS,
            &LineStrips3D::new(self.eval_rings.iter().cloned())
                .with_colors(
                    cp.rewards
                        .iter()
                        .map(|&r| colormap::viridis(colormap::unit(r, lo, hi))),
                )
                .with_radii([0.03])
                .with_labels(cp.rewards.iter().map(|r| format!("{r:.2}")))
                .with_show_labels(true),
        )?;
        if cp.impacts_in_world.len() == targets.len() {
            let impacts: Vec<[f32; 3]> = cp.impacts_in_world.iter().map(|&p| f32x3(p)).collect();
            rec.log(
                paths::EVAL_IMPACTS,
                &Points3D::new(impacts.clone())
                    .with_colors([colour::EVAL_IMPACT])
                    .with_radii([0.08]),
            )?;
            rec.log(
                paths::EVAL_MISSES,
                &LineStrips3D::new(targets.iter().zip(&impacts).map(|(t, i)| vec![*t, *i]))
                    .with_colors([colour::MISS])
                    .with_radii([0.015]),
            )?;
        }
        if let Some(pred) = predicted.filter(|p| p.len() == cp.impacts_in_world.len()) {
            // Predicted against actual: a point where the model expected each greedy shot to land,
            // and a segment to where it did.
            let points: Vec<[f32; 3]> = pred
                .iter()
                .map(|p| super::scene::on_ground(&self.world, p[0], p[1], 0.03))
                .collect();
            rec.log(
                paths::EVAL_PREDICTED,
                &Points3D::new(points.clone())
                    .with_colors([colour::PREDICTED])
                    .with_radii([0.08]),
            )?;
            rec.log(
                paths::EVAL_PREDICTION_ERRORS,
                &LineStrips3D::new(
                    points
                        .iter()
                        .zip(&cp.impacts_in_world)
                        .map(|(p, i)| vec![*p, f32x3(*i)]),
                )
                .with_colors([colour::PREDICTED])
                .with_radii([0.01]),
            )?;
        }
        rec.log(paths::GRID_REWARD, &Scalars::single(cp.mean_reward))?;
        if let Some(r) = cp.mean_regret {
            rec.log(paths::REGRET, &Scalars::single(r))?;
        }
        if let Some(o) = self.oracle_mean {
            rec.log(paths::ORACLE_REWARD, &Scalars::single(o))?;
        }
        rec.log(
            paths::LOG,
            &TextLog::new(format!(
                "checkpoint after {} episodes: mean grid reward {:.4}{}",
                cp.episode,
                cp.mean_reward,
                cp.mean_regret
                    .map(|r| format!(", mean regret {r:.4}"))
                    .unwrap_or_default()
            )),
        )
    }
}

/// The cannon turned to `azimuth_rad` and its barrel tilted up by `elevation_rad`.
fn log_cannon(
    rec: &RecordingStream,
    world: &World,
    azimuth_rad: f64,
    elevation_rad: f64,
) -> re_sdk::RecordingStreamResult<()> {
    rec.log(
        paths::CANNON,
        &Transform3D::from_translation_rotation(
            f32x3(world.ball_start_in_world()),
            RotationAxisAngle::new([0.0, 0.0, 1.0], Angle::from_radians(azimuth_rad as f32)),
        ),
    )?;
    rec.log(
        paths::BARREL,
        &Transform3D::from_rotation(RotationAxisAngle::new(
            [0.0, -1.0, 0.0],
            Angle::from_radians(elevation_rad as f32),
        )),
    )
}
