//! Hooks into the episode loop: an [`Observer`] with no-op defaults, so the progress bar, the
//! experiment runner and the viewer plug in from outside the loop.

use super::{Checkpoint, EpisodeRecord};
use crate::learner::{Context, Learner};
use crate::sim::TrajectorySample;
use crate::task::Launch;

/// What the learner chose in one episode, before the shot is flown and observed.
#[derive(Debug, Clone, Copy)]
pub struct Proposal<'a> {
    /// 1-based episode number.
    pub episode: usize,
    /// True for the random initial launches (the learner did not choose).
    pub initial: bool,
    /// The episode's context.
    pub ctx: &'a Context,
    /// The commanded launch.
    pub commanded: &'a Launch,
}

/// Hooks into the loop; every method has a no-op default.
pub trait Observer {
    /// True if the observer wants each training flight's sampled trajectory
    /// ([`Observer::on_trajectory`]); recording it does not change the flight.
    fn wants_trajectories(&self) -> bool {
        false
    }
    /// After the launch is chosen and before the shot is flown: the learner still holds the
    /// posterior it chose with.
    fn on_proposal(&mut self, _proposal: &Proposal<'_>, _learner: &dyn Learner) {}
    /// The sampled trajectory of a training shot, just before [`Observer::on_shot`] (only if
    /// [`Observer::wants_trajectories`]).
    fn on_trajectory(&mut self, _episode: usize, _samples: &[TrajectorySample]) {}
    /// After each training shot.
    fn on_shot(&mut self, _record: &EpisodeRecord, _learner: &dyn Learner) {}
    /// After each checkpoint.
    fn on_checkpoint(&mut self, _checkpoint: &Checkpoint, _learner: &dyn Learner) {}
    /// The run completed; the observer closes what it holds and returns a problem worth a
    /// warning, if any (a recording that could not be delivered).
    fn on_finish(&mut self) -> Option<String> {
        None
    }
}

/// Two observers in turn.
pub struct Tee<'a, 'b>(pub &'a mut dyn Observer, pub &'b mut dyn Observer);

impl Observer for Tee<'_, '_> {
    fn wants_trajectories(&self) -> bool {
        self.0.wants_trajectories() || self.1.wants_trajectories()
    }
    fn on_proposal(&mut self, p: &Proposal<'_>, learner: &dyn Learner) {
        self.0.on_proposal(p, learner);
        self.1.on_proposal(p, learner);
    }
    fn on_trajectory(&mut self, episode: usize, samples: &[TrajectorySample]) {
        self.0.on_trajectory(episode, samples);
        self.1.on_trajectory(episode, samples);
    }
    fn on_shot(&mut self, record: &EpisodeRecord, learner: &dyn Learner) {
        self.0.on_shot(record, learner);
        self.1.on_shot(record, learner);
    }
    fn on_checkpoint(&mut self, checkpoint: &Checkpoint, learner: &dyn Learner) {
        self.0.on_checkpoint(checkpoint, learner);
        self.1.on_checkpoint(checkpoint, learner);
    }
    fn on_finish(&mut self) -> Option<String> {
        match (self.0.on_finish(), self.1.on_finish()) {
            (Some(a), Some(b)) => Some(format!("{a}; {b}")),
            (a, b) => a.or(b),
        }
    }
}

/// An observer that does nothing.
pub struct NoObserver;
impl Observer for NoObserver {}
