//! Parity between two backends: fly the same launches through both and measure how far apart the
//! impact points land. The tests hold rapier and the analytic model together with it, and
//! `fcps parity` reports it for any world, timestep and terrain resolution.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{Ballistics, Outcome, SimError};
use crate::task::{Launch, LaunchBounds};

/// `n` launches drawn uniformly from `bounds` with a ChaCha8 stream seeded by `seed`.
pub fn random_launches(bounds: &LaunchBounds, n: usize, seed: u64) -> Vec<Launch> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draw = |iv: crate::task::Interval| {
        if iv.width() > 0.0 {
            rng.random_range(iv.min..=iv.max)
        } else {
            iv.min
        }
    };
    (0..n)
        .map(|_| Launch {
            elevation_rad: draw(bounds.elevation_rad),
            azimuth_rad: draw(bounds.azimuth_rad),
            speed_mps: draw(bounds.speed_mps),
        })
        .collect()
}

/// One launch flown by both backends.
#[derive(Debug, Clone, Serialize)]
pub struct ParityCase {
    /// The launch.
    pub launch: Launch,
    /// Outcome of the first backend.
    pub outcome_a: Outcome,
    /// Outcome of the second backend.
    pub outcome_b: Outcome,
    /// Horizontal distance between the two impact points, metres.
    pub impact_gap_m: f64,
    /// Difference of flight times, seconds (b − a).
    pub flight_gap_secs: f64,
    /// The shallower of the two backends' landing incidences, radians (None unless both landed).
    pub incidence_rad: Option<f64>,
}

/// Median, 95th percentile and maximum of a set of impact gaps.
#[derive(Debug, Clone, Serialize)]
pub struct GapStats {
    /// How many launches.
    pub count: usize,
    /// Median gap, metres (NaN when empty).
    pub median_m: f64,
    /// 95th percentile (nearest rank), metres.
    pub p95_m: f64,
    /// Largest gap, metres.
    pub max_m: f64,
    /// Largest flight-time gap, seconds.
    pub max_flight_gap_secs: f64,
}

impl GapStats {
    fn of<'a>(cases: impl Iterator<Item = &'a ParityCase>) -> Self {
        let cases: Vec<&ParityCase> = cases.collect();
        let mut gaps: Vec<f64> = cases.iter().map(|c| c.impact_gap_m).collect();
        gaps.sort_by(f64::total_cmp);
        GapStats {
            count: gaps.len(),
            median_m: quantile(&gaps, 0.5),
            p95_m: quantile(&gaps, 0.95),
            max_m: gaps.last().copied().unwrap_or(f64::NAN),
            max_flight_gap_secs: cases
                .iter()
                .map(|c| c.flight_gap_secs.abs())
                .fold(0.0, f64::max),
        }
    }
}

/// The distribution of impact gaps over many launches.
#[derive(Debug, Clone, Serialize)]
pub struct ParityStats {
    /// Launches flown.
    pub launches: usize,
    /// Launches on which the outcomes differ (e.g. one lands right at the edge, one leaves).
    pub outcome_mismatches: usize,
    /// The first [`LISTED_MISMATCHES`] of them, in launch order.
    pub mismatched: Vec<ParityCase>,
    /// Over launches both backends landed.
    pub landed: GapStats,
    /// Over those both backends land at an incidence of at least `steep_incidence_rad` (not
    /// grazing: where a surface difference δz moves the impact by δz / tan(incidence) and a graze
    /// one surface touches and the other misses by microns sends the ball on).
    pub steep: GapStats,
    /// The incidence threshold of `steep`, radians.
    pub steep_incidence_rad: f64,
}

/// Launches flown through each backend in one batch ([`Ballistics::impacts`]).
const PARITY_BATCH: usize = 256;

/// Flies every launch through `a` and `b` (in batches; the first launch either refuses ends it).
pub fn compare(
    a: &dyn Ballistics,
    b: &dyn Ballistics,
    launches: &[Launch],
) -> Result<Vec<ParityCase>, SimError> {
    let mut cases = Vec::with_capacity(launches.len());
    for chunk in launches.chunks(PARITY_BATCH) {
        cases.extend(compare_batch(a, b, chunk)?);
    }
    Ok(cases)
}

fn compare_batch(
    a: &dyn Ballistics,
    b: &dyn Ballistics,
    launches: &[Launch],
) -> Result<Vec<ParityCase>, SimError> {
    launches
        .iter()
        .zip(a.impacts(launches).into_iter().zip(b.impacts(launches)))
        .map(|(l, (fa, fb))| {
            let (fa, fb) = (fa?, fb?);
            let dx = fa.impact_in_world[0] - fb.impact_in_world[0];
            let dy = fa.impact_in_world[1] - fb.impact_in_world[1];
            Ok(ParityCase {
                launch: *l,
                outcome_a: fa.outcome,
                outcome_b: fb.outcome,
                impact_gap_m: dx.hypot(dy),
                flight_gap_secs: fb.flight_secs - fa.flight_secs,
                incidence_rad: fa
                    .incidence_rad
                    .zip(fb.incidence_rad)
                    .map(|(x, y)| x.min(y)),
            })
        })
        .collect()
}

/// Outcome mismatches a summary lists (all are counted).
pub const LISTED_MISMATCHES: usize = 1000;

/// The q-quantile (nearest rank) of sorted values; NaN when empty.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// Summarises cases; `steep_incidence_rad` splits off grazing landings.
pub fn summarise(cases: &[ParityCase], steep_incidence_rad: f64) -> ParityStats {
    let both = |c: &&ParityCase| c.outcome_a == Outcome::Landed && c.outcome_b == Outcome::Landed;
    ParityStats {
        launches: cases.len(),
        outcome_mismatches: cases.iter().filter(|c| c.outcome_a != c.outcome_b).count(),
        mismatched: cases
            .iter()
            .filter(|c| c.outcome_a != c.outcome_b)
            .take(LISTED_MISMATCHES)
            .cloned()
            .collect(),
        landed: GapStats::of(cases.iter().filter(both)),
        steep: GapStats::of(
            cases
                .iter()
                .filter(both)
                .filter(|c| c.incidence_rad.is_some_and(|i| i >= steep_incidence_rad)),
        ),
        steep_incidence_rad,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(k: usize, a: Outcome, b: Outcome) -> ParityCase {
        ParityCase {
            launch: Launch {
                elevation_rad: 0.1,
                azimuth_rad: 0.0,
                speed_mps: 1.0 + k as f64,
            },
            outcome_a: a,
            outcome_b: b,
            impact_gap_m: 1e-4,
            flight_gap_secs: 0.0,
            incidence_rad: None,
        }
    }

    /// Every mismatch is counted; the first [`LISTED_MISMATCHES`] are listed in launch order and
    /// no agreeing case among them (a filter on the wrong field, or a list sorted by gap, fails).
    #[test]
    fn mismatches_are_counted_and_the_first_listed() {
        let mut cases: Vec<ParityCase> = (0..LISTED_MISMATCHES + 7)
            .map(|k| case(k, Outcome::Blocked, Outcome::Landed))
            .collect();
        cases.insert(3, case(9999, Outcome::Landed, Outcome::Landed));
        let stats = summarise(&cases, 0.1);
        assert_eq!(stats.outcome_mismatches, LISTED_MISMATCHES + 7);
        assert_eq!(stats.mismatched.len(), LISTED_MISMATCHES);
        let speeds: Vec<f64> = stats
            .mismatched
            .iter()
            .map(|c| c.launch.speed_mps)
            .collect();
        let expected: Vec<f64> = (0..LISTED_MISMATCHES).map(|k| 1.0 + k as f64).collect();
        assert_eq!(speeds, expected);
    }
}
