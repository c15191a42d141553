//! Where the methods fail: each grid target's mean regret at the last checkpoint, per arm and for
//! the flat-ground reference (`regret_map.md`).

use super::Curve;
use crate::experiment::stored::StoredResult;

/// One grid target's mean regret at the last checkpoint (see [`Curve::target_regret`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetRegret {
    /// Target x, m.
    pub x_m: f64,
    /// Target y, m.
    pub y_m: f64,
    /// The arm's mean regret there.
    pub regret: f64,
    /// The flat-ground reference's mean regret there.
    pub flat_ground: f64,
}

/// The same coordinate (grid targets are computed alike in every run: equal bit for bit).
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

/// Per grid target, the mean regret over `runs` at their last checkpoint (and the flat-ground
/// reference's), targets in the order of the first run's oracle.
pub(super) fn target_regrets(runs: &[StoredResult]) -> Vec<TargetRegret> {
    let mut out: Vec<(TargetRegret, usize)> = Vec::new();
    for r in runs {
        let (Some(oracle), Some(cp)) = (&r.result.oracle, r.result.checkpoints.last()) else {
            continue;
        };
        for (o, reward) in oracle.iter().zip(&cp.rewards) {
            let regret = o.reward - reward;
            let flat = o.flat_ground_reward.map_or(f64::NAN, |f| o.reward - f);
            match out
                .iter_mut()
                .find(|(t, _)| same(t.x_m, o.target.x_m) && same(t.y_m, o.target.y_m))
            {
                Some((t, n)) => {
                    t.regret += regret;
                    t.flat_ground += flat;
                    *n += 1;
                }
                None => out.push((
                    TargetRegret {
                        x_m: o.target.x_m,
                        y_m: o.target.y_m,
                        regret,
                        flat_ground: flat,
                    },
                    1,
                )),
            }
        }
    }
    out.into_iter()
        .map(|(t, n)| TargetRegret {
            regret: t.regret / n as f64,
            flat_ground: t.flat_ground / n as f64,
            ..t
        })
        .collect()
}

/// `regret_map.md`: per arm, the mean regret of each grid target at the last checkpoint, as a map
/// (y down the rows from the top of the square, x across), and the flat-ground reference's map.
pub fn regret_map_md(curves: &[Curve]) -> String {
    let mut s = String::from(
        "# Regret per grid target at the last checkpoint, mean over worlds\n\n\
         Rows: target y from the top of the square down; columns: target x. Where the methods \
         fail: compare with the flat-ground reference (the ballistics known, the hills not), \
         whose regret is where the hills are in the way.\n",
    );
    let map =
        |s: &mut String, title: &str, t: &[TargetRegret], f: &dyn Fn(&TargetRegret) -> f64| {
            let mut xs: Vec<f64> = t.iter().map(|t| t.x_m).collect();
            let mut ys: Vec<f64> = t.iter().map(|t| t.y_m).collect();
            for v in [&mut xs, &mut ys] {
                v.sort_by(f64::total_cmp);
                v.dedup();
            }
            s.push_str(&format!("\n## {title}\n\n| y \\ x |"));
            for x in &xs {
                s.push_str(&format!(" {x:.1} |"));
            }
            s.push_str(&format!("\n|---|{}\n", "---|".repeat(xs.len())));
            for y in ys.iter().rev() {
                s.push_str(&format!("| {y:.1} |"));
                for x in &xs {
                    let v = t
                        .iter()
                        .find(|t| same(t.x_m, *x) && same(t.y_m, *y))
                        .map_or(f64::NAN, f);
                    s.push_str(&if v.is_finite() {
                        format!(" {v:.3} |")
                    } else {
                        " - |".to_string()
                    });
                }
                s.push('\n');
            }
        };
    for c in curves.iter().filter(|c| !c.target_regret.is_empty()) {
        map(&mut s, &c.label, &c.target_regret, &|t| t.regret);
    }
    if let Some(c) = curves.iter().find(|c| {
        c.target_regret.iter().all(|t| t.flat_ground.is_finite()) && !c.target_regret.is_empty()
    }) {
        let title = format!("flat-ground reference (worlds of {})", c.label);
        map(&mut s, &title, &c.target_regret, &|t| t.flat_ground);
    }
    s
}
