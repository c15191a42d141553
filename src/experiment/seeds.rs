//! Seeds of the random streams. Every stream's seed is derived from (world seed, stream name), so in
//! one world every method sees the same training targets, the same initial shots and the same noise
//! draws (a paired design), and no stream depends on another's consumption:
//! seed = splitmix64(world_seed ⊕ fnv1a64(name)).
//!
//! Streams: `targets` (one target per episode), `initial` (the random initial launches), `noise`
//! (three normals per episode), `learner` (the learner's own choices, also mixed with
//! `--learner-seed`), `eval` (candidates of the greedy searches at checkpoints).
//!
//! Repeats: repeat r > 0 of a world draws every one of these streams under the name `NAME-r{r}`
//! (same hills, new targets, initial shots, noise and learner choices, still paired across
//! methods); repeat 0 is the world's own streams, so a run without repeats is unchanged.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::world::text_hash as fnv1a64;

/// SplitMix64's finaliser.
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of stream `name` in the world with seed `world_seed`.
pub fn stream_seed(world_seed: u64, name: &str) -> u64 {
    splitmix64(world_seed ^ fnv1a64(name))
}

/// The RNG of stream `name`.
pub fn stream(world_seed: u64, name: &str) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(stream_seed(world_seed, name))
}

/// The RNG of stream `name` in repeat `repeat` of the world with seed `world_seed`.
pub fn repeat_stream(world_seed: u64, repeat: usize, name: &str) -> ChaCha8Rng {
    if repeat == 0 {
        stream(world_seed, name)
    } else {
        stream(world_seed, &format!("{name}-r{repeat}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_and_are_stable() {
        assert_ne!(stream_seed(1, "targets"), stream_seed(1, "noise"));
        assert_ne!(stream_seed(1, "targets"), stream_seed(2, "targets"));
        assert_eq!(stream_seed(3, "initial"), stream_seed(3, "initial"));
    }

    #[test]
    fn repeat_zero_is_the_world_stream_and_repeats_differ() {
        use rand::RngExt;
        let draw = |mut r: ChaCha8Rng| r.random::<u64>();
        assert_eq!(draw(repeat_stream(5, 0, "noise")), draw(stream(5, "noise")));
        let (a, b) = (
            draw(repeat_stream(5, 1, "noise")),
            draw(repeat_stream(5, 2, "noise")),
        );
        assert_ne!(a, draw(stream(5, "noise")));
        assert_ne!(a, b);
        assert_eq!(a, draw(repeat_stream(5, 1, "noise")));
    }
}
