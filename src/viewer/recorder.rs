//! The recorder: an experiment observer that logs a run to a Rerun recording stream.

use std::path::PathBuf;

use re_sdk::{RecordingStream, RecordingStreamBuilder};

use super::logger::{Logger, Msg};
use super::{RecordOptions, Sink};
use super::{layout, scene};
use crate::experiment::oracle::OracleTarget;
use crate::experiment::{Checkpoint, EpisodeRecord, Observer, Proposal, RunConfig};
use crate::learner::{Learner, SurfaceSpec};
use crate::sim::{Physics, TrajectorySample};
use crate::world::World;

/// Messages the logging thread may have queued: a file waits beyond this, a stream drops.
const CHANNEL_MESSAGES: usize = 1024;

/// Seconds of `sim_time` left between two flights.
const FLIGHT_GAP_SECS: f64 = 0.5;

/// How a finished recording ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Finished {
    /// The file is complete at this path.
    Saved(PathBuf),
    /// Every message reached the viewer at this URL.
    Streamed(String),
    /// The data could not be delivered (no viewer there, or a write failed).
    NotDelivered {
        /// Where it was meant to go.
        to: String,
        /// Why not.
        why: String,
    },
}

/// Where the stream goes, for [`Recorder::finish`].
enum Output {
    File {
        partial: PathBuf,
        path: PathBuf,
        /// Registered for removal on interrupt while the file is written.
        _temporary: crate::temporaries::Temporary,
    },
    Stream(String),
    /// Written straight into a FIFO or a device.
    Direct(PathBuf),
}

/// Logs a run; see the module docs of [`crate::viewer`] for what and where. The episode loop only
/// copies what it sees into a channel; a logging thread inspects the learner's copies, builds the
/// images and serialises everything, so recording costs the loop little.
pub struct Recorder {
    rec: Option<RecordingStream>,
    tx: Option<std::sync::mpsc::SyncSender<Msg>>,
    worker: Option<std::thread::JoinHandle<(usize, Option<String>)>>,
    /// Messages a stream had no room for (a viewer that does not keep up or went away).
    dropped: usize,
    output: Output,
    options: RecordOptions,
    trajectory: Vec<TrajectorySample>,
    /// Cumulative simulated time at the start of the current flight.
    sim_clock_secs: f64,
    /// The evaluation contexts, in checkpoint order.
    eval_contexts: Vec<crate::learner::Context>,
}

/// A recorder could not start.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// Rerun refused the sink (no `rerun` program for `--spawn`, a bad URL, a file that
    /// cannot be created).
    #[error("{0}")]
    Sink(String),
    /// Nothing listens at the `--connect` address.
    #[error("no viewer is listening at {0}")]
    NoViewer(String),
    /// The directory of the file could not be made.
    #[error("creating {path}: {source}")]
    Dir {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

impl Recorder {
    /// Opens `sink` for a run whose learner offers `surfaces` (one panel each in the default
    /// layout); the logging thread starts with the static scene.
    pub fn open(
        world: &World,
        config: &RunConfig,
        surfaces: &'static [SurfaceSpec],
        sink: &Sink,
        options: RecordOptions,
        oracle: Option<&[OracleTarget]>,
    ) -> Result<Recorder, OpenError> {
        let name = super::recording_name(&world.name, config);
        let builder = RecordingStreamBuilder::new("fcps")
            .recording_id(name.clone())
            .recording_name(name.clone());
        let sink_err = |e: re_sdk::RecordingStreamError| OpenError::Sink(e.to_string());
        let (rec, output) = match sink {
            Sink::Save(path)
                if super::save_mode(path).map_err(|e| OpenError::Sink(e.to_string()))?
                    == super::SaveMode::Direct =>
            {
                // Standard output, a FIFO or a device: written into, never replaced.
                let rec = if path.as_os_str() == "-" {
                    builder.stdout().map_err(sink_err)?
                } else {
                    builder.save(path).map_err(sink_err)?
                };
                (rec, Output::Direct(path.clone()))
            }
            Sink::Save(path) => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(|source| OpenError::Dir {
                        path: dir.to_path_buf(),
                        source,
                    })?;
                }
                let mut partial = path.clone().into_os_string();
                partial.push(".partial");
                let partial = PathBuf::from(partial);
                let temporary = crate::temporaries::register_partial(&partial);
                let rec = builder.save(&partial).map_err(sink_err)?;
                (
                    rec,
                    Output::File {
                        partial,
                        path: path.clone(),
                        _temporary: temporary,
                    },
                )
            }
            Sink::Connect(url) => {
                if !listening(url) {
                    return Err(OpenError::NoViewer(url.clone()));
                }
                (
                    builder.connect_grpc_opts(url.clone()).map_err(sink_err)?,
                    Output::Stream(url.clone()),
                )
            }
            Sink::Spawn { port } => (
                builder
                    .spawn_opts(&re_sdk::SpawnOptions {
                        port: *port,
                        ..Default::default()
                    })
                    .map_err(sink_err)?,
                Output::Stream("a spawned viewer".into()),
            ),
        };
        // Only the run's own timelines: no wall-clock or tick columns.
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        layout::send(
            &rec,
            &name,
            &layout::default_layout(world, surfaces, &options),
        )
        .map_err(|e| OpenError::Sink(e.to_string()))?;
        let eval = world.evaluation_contexts(config.grid);
        let mut logger = Logger {
            world: world.clone(),
            options: options.clone(),
            analytic: Physics::Analytic.backend(world),
            eval_points: eval
                .iter()
                .map(|c| scene::target_point(world, &c.target))
                .collect(),
            eval_rings: eval
                .iter()
                .map(|c| scene::ring(world, c.target.x_m, c.target.y_m, scene::EVAL_RING_M, 0.03))
                .collect(),
            oracle_mean: oracle
                .map(|o| o.iter().map(|t| t.reward).sum::<f64>() / o.len().max(1) as f64),
            surfaces,
            log_errors: 0,
            first_error: None,
        };
        let (tx, rx) = std::sync::mpsc::sync_channel::<Msg>(CHANNEL_MESSAGES);
        let worker_rec = rec.clone();
        let eval_contexts = world.evaluation_contexts(config.grid);
        let config = config.clone();
        let worker = std::thread::Builder::new()
            .name("fcps-recorder".into())
            .spawn(move || {
                let r = logger.log_static(&worker_rec, &config);
                logger.note(r);
                for msg in rx {
                    let r = logger.log(&worker_rec, msg);
                    logger.note(r);
                }
                (logger.log_errors, logger.first_error)
            })
            .map_err(|e| OpenError::Sink(format!("starting the recorder's thread: {e}")))?;
        Ok(Recorder {
            eval_contexts,
            rec: Some(rec),
            tx: Some(tx),
            worker: Some(worker),
            dropped: 0,
            output,
            options,
            trajectory: Vec::new(),
            sim_clock_secs: 0.0,
        })
    }

    /// Hands `msg` to the logging thread. A file waits for room (nothing is lost); a stream to a
    /// viewer never holds the run up: with no room, the message is dropped and counted.
    fn send(&mut self, msg: Msg) {
        let Some(tx) = &self.tx else { return };
        match &self.output {
            Output::File { .. } | Output::Direct(_) => {
                let _ = tx.send(msg);
            }
            Output::Stream(_) => {
                if let Err(std::sync::mpsc::TrySendError::Full(_)) = tx.try_send(msg) {
                    self.dropped += 1;
                }
            }
        }
    }

    /// Lets the logging thread finish, flushes (waiting at most the flush timeout for a viewer),
    /// closes the stream and, for a file, moves it to its final name.
    pub fn finish(mut self) -> Finished {
        self.close()
    }

    fn close(&mut self) -> Finished {
        let Some(rec) = self.rec.take() else {
            return Finished::NotDelivered {
                to: "nowhere".into(),
                why: "already finished".into(),
            };
        };
        self.tx = None;
        let worker = self.worker.take();
        let timeout = self.options.flush_timeout;
        match &self.output {
            Output::File { partial, path, .. } => {
                // A file never blocks: drain the logging thread, flush, write the footer.
                let (errors, first) = join(worker);
                let flushed = rec.flush_with_timeout(timeout);
                drop(rec);
                let why = match (flushed, first) {
                    (Err(e), _) => Some(format!("writing {}: {e}", partial.display())),
                    (Ok(()), Some(e)) => Some(failed_logs(errors, &e)),
                    (Ok(()), None) => None,
                };
                if let Some(why) = why {
                    return Finished::NotDelivered {
                        to: partial.display().to_string(),
                        why,
                    };
                }
                match std::fs::rename(partial, path) {
                    Ok(()) => Finished::Saved(path.clone()),
                    Err(e) => Finished::NotDelivered {
                        to: path.display().to_string(),
                        why: format!("renaming {}: {e}", partial.display()),
                    },
                }
            }
            Output::Direct(path) => {
                let (errors, first) = join(worker);
                let flushed = rec.flush_with_timeout(timeout);
                drop(rec);
                match (flushed, first) {
                    (Err(e), _) => Finished::NotDelivered {
                        to: path.display().to_string(),
                        why: format!("writing {}: {e}", path.display()),
                    },
                    (Ok(()), Some(e)) => Finished::NotDelivered {
                        to: path.display().to_string(),
                        why: failed_logs(errors, &e),
                    },
                    (Ok(()), None) => Finished::Saved(path.clone()),
                }
            }
            Output::Stream(url) => {
                // A viewer that went away can leave the SDK's sends waiting for ever: close on
                // a thread of its own and wait for it at most the flush timeout (and a second).
                let (done_tx, done_rx) = std::sync::mpsc::channel();
                let closer = std::thread::Builder::new()
                    .name("fcps-recorder-close".into())
                    .spawn(move || {
                        let (errors, first) = join(worker);
                        let flushed = rec.flush_with_timeout(timeout);
                        drop(rec);
                        let _ = done_tx.send((errors, first, flushed));
                    });
                let to = url.clone();
                let outcome = match closer {
                    Ok(_) => done_rx.recv_timeout(timeout + std::time::Duration::from_secs(1)),
                    Err(_) => Err(std::sync::mpsc::RecvTimeoutError::Disconnected),
                };
                match outcome {
                    Ok((_, _, Err(e))) => Finished::NotDelivered {
                        to,
                        why: format!(
                            "the viewer did not take the data within {:.0} s ({e})",
                            timeout.as_secs_f64()
                        ),
                    },
                    Ok((errors, Some(e), Ok(()))) => Finished::NotDelivered {
                        to,
                        why: failed_logs(errors, &e),
                    },
                    Ok((_, None, Ok(()))) if self.dropped > 0 => Finished::NotDelivered {
                        to,
                        why: format!(
                            "{} messages were dropped (the viewer did not keep up)",
                            self.dropped
                        ),
                    },
                    Ok((_, None, Ok(()))) => Finished::Streamed(to),
                    Err(_) => Finished::NotDelivered {
                        to,
                        why: format!(
                            "the viewer stopped taking data ({} messages dropped); gave up after {:.0} s",
                            self.dropped,
                            timeout.as_secs_f64() + 1.0
                        ),
                    },
                }
            }
        }
    }
}

/// The logging thread's report: failed log calls and the first failure.
fn join(
    worker: Option<std::thread::JoinHandle<(usize, Option<String>)>>,
) -> (usize, Option<String>) {
    match worker.map(|w| w.join()) {
        Some(Ok(report)) => report,
        Some(Err(_)) => (1, Some("the recorder's thread panicked".to_string())),
        None => (0, None),
    }
}

/// Why a recording is incomplete when log calls failed.
fn failed_logs(errors: usize, first: &str) -> String {
    format!("{errors} log calls failed, the first: {first}")
}

/// True if something accepts TCP connections at the host and port of a `rerun+http://` URL
/// (within a second).
fn listening(url: &str) -> bool {
    use std::net::ToSocketAddrs;
    let rest = url
        .strip_prefix("rerun+http://")
        .or_else(|| url.strip_prefix("rerun+https://"))
        .unwrap_or(url);
    let authority = rest.split('/').next().unwrap_or(rest);
    let Ok(addrs) = authority.to_socket_addrs() else {
        return false;
    };
    addrs.into_iter().any(|a| {
        std::net::TcpStream::connect_timeout(&a, std::time::Duration::from_secs(1)).is_ok()
    })
}

impl Observer for Recorder {
    fn wants_trajectories(&self) -> bool {
        true
    }

    fn on_proposal(&mut self, p: &Proposal<'_>, learner: &dyn Learner) {
        let every = self.options.posterior_every;
        if p.initial || every == 0 || !p.episode.is_multiple_of(every) {
            return;
        }
        self.send(Msg::Posterior {
            episode: p.episode,
            sim_clock_secs: self.sim_clock_secs,
            ctx: p.ctx.clone(),
            commanded: *p.commanded,
            learner: learner.snapshot(),
        });
    }

    fn on_trajectory(&mut self, _episode: usize, samples: &[TrajectorySample]) {
        self.trajectory.clear();
        self.trajectory.extend_from_slice(samples);
    }

    fn on_shot(&mut self, record: &EpisodeRecord, _learner: &dyn Learner) {
        let trajectory = std::mem::take(&mut self.trajectory);
        self.send(Msg::Shot {
            record: Box::new(record.clone()),
            trajectory,
            sim_clock_secs: self.sim_clock_secs,
        });
        self.sim_clock_secs += record.flight_secs + FLIGHT_GAP_SECS;
    }

    fn on_checkpoint(&mut self, checkpoint: &Checkpoint, learner: &dyn Learner) {
        let predicted = learner.predicted_impacts(&self.eval_contexts, &checkpoint.greedy);
        self.send(Msg::Checkpoint {
            checkpoint: Box::new(checkpoint.clone()),
            predicted,
            sim_clock_secs: self.sim_clock_secs,
        });
    }

    fn on_finish(&mut self) -> Option<String> {
        match self.close() {
            Finished::Saved(_) | Finished::Streamed(_) => None,
            Finished::NotDelivered { to, why } => Some(format!("recording to {to}: {why}")),
        }
    }
}
