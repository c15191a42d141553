//! Regret against compute: per arm, the mean regret over worlds at each checkpoint against the
//! mean of the learner's CPU-seconds up to it (its choices, observations and greedy searches —
//! not the flights; measured on the run's own thread, so other processes do not move it). The
//! active learners cost far more per episode than the passive ones: this says whether that
//! buys anything per second.

use super::{Curve, mean};

/// The compute budgets of the table, learner CPU-seconds per run.
pub const BUDGETS: [f64; 5] = [1.0, 10.0, 100.0, 1000.0, 10000.0];

/// One arm's curve over compute: (mean CPU-seconds, mean regret) per checkpoint, in order, where
/// both are known.
pub fn points(c: &Curve) -> Vec<(f64, f64)> {
    c.cpu_secs
        .iter()
        .zip(&c.regrets)
        .map(|(cpu, r)| (mean(cpu), mean(r)))
        .filter(|(cpu, r)| cpu.is_finite() && r.is_finite())
        .collect()
}

/// The mean regret at the last checkpoint reached within `budget` CPU-seconds (on average over
/// worlds), if any was.
pub fn regret_within(p: &[(f64, f64)], budget: f64) -> Option<f64> {
    p.iter()
        .take_while(|(cpu, _)| *cpu <= budget)
        .last()
        .map(|(_, r)| *r)
}

/// The mean CPU-seconds at the first checkpoint whose mean regret is below `threshold`.
pub fn cpu_to_reach(p: &[(f64, f64)], threshold: f64) -> Option<f64> {
    p.iter().find(|(_, r)| *r < threshold).map(|(cpu, _)| *cpu)
}

/// The `summary.md` section; empty when no curve has both CPU times and regrets.
pub fn compute_md(curves: &[Curve]) -> String {
    let rows: Vec<(&Curve, Vec<(f64, f64)>)> = curves
        .iter()
        .map(|c| (c, points(c)))
        .filter(|(_, p)| !p.is_empty())
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "\n## Regret against compute\n\nThe learner's CPU-seconds per run (its choices, its observations with their refits, and \
         the greedy searches of every checkpoint; not the flights), measured on the run's thread and averaged over worlds; \
         the mean regret at the last checkpoint within each budget (`-`: even the first checkpoint costs more); \
         the CPU-seconds to the first checkpoint below 0.1 and 0.05 (`compute.png`, `compute.svg`).\n\n\
         | method | CPU-s per run | CPU-ms per episode |",
    );
    for b in BUDGETS {
        s.push_str(&format!(" regret within {b} s |"));
    }
    s.push_str(" CPU-s to < 0.1 | CPU-s to < 0.05 |\n|---|---|---|");
    s.push_str(&"---|".repeat(BUDGETS.len() + 2));
    s.push('\n');
    let opt = |v: Option<f64>| v.map_or("-".to_string(), sig3);
    for (c, p) in rows {
        let (total, _) = p[p.len() - 1];
        // The episode of the last checkpoint with a CPU time and a regret.
        let episodes = c
            .episodes
            .iter()
            .zip(c.cpu_secs.iter().zip(&c.regrets))
            .filter(|(_, (cpu, r))| mean(cpu).is_finite() && mean(r).is_finite())
            .map(|(e, _)| *e)
            .next_back()
            .unwrap_or(1)
            .max(1);
        s.push_str(&format!(
            "| {} | {} | {} |",
            c.label,
            sig3(total),
            sig3(1000.0 * total / episodes as f64)
        ));
        for b in BUDGETS {
            s.push_str(&format!(" {} |", opt(regret_within(&p, b))));
        }
        s.push_str(&format!(
            " {} | {} |\n",
            opt(cpu_to_reach(&p, 0.1)),
            opt(cpu_to_reach(&p, 0.05))
        ));
    }
    s
}

/// `x` to three significant digits (no exponent between 0.001 and 10^6).
fn sig3(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (2 - x.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{x:.digits$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The budget reads the last checkpoint inside it; a threshold the first checkpoint below it.
    #[test]
    fn budgets_and_thresholds_read_the_right_checkpoint() {
        let p = [(0.5, 3.0), (4.0, 0.2), (30.0, 0.08), (200.0, 0.04)];
        assert_eq!(regret_within(&p, 0.1), None);
        assert_eq!(regret_within(&p, 1.0), Some(3.0));
        assert_eq!(regret_within(&p, 10.0), Some(0.2));
        assert_eq!(regret_within(&p, 100.0), Some(0.08));
        assert_eq!(regret_within(&p, 1e4), Some(0.04));
        assert_eq!(cpu_to_reach(&p, 0.1), Some(30.0));
        assert_eq!(cpu_to_reach(&p, 0.05), Some(200.0));
        assert_eq!(cpu_to_reach(&p, 0.01), None);
        assert_eq!(
            [sig3(0.0123), sig3(0.104), sig3(17.04), sig3(1234.5)],
            ["0.0123", "0.104", "17.0", "1234"]
        );
    }
}
