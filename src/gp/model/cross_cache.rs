//! K(X, x) columns of one GP at the points several searches evaluate, each computed once: FCPS-BO's
//! 64 greedy searches of a checkpoint run DIRECT on 64 posterior means over one factor, and DIRECT
//! samples the centres of a trisection lattice, so the searches meet at the same points again and
//! again (about 60 % of their evaluations in paper world 3). A column depends on its point alone,
//! so one taken from the cache is the one [`Gp::cross_raw`] makes, bit for bit, and so is every
//! mean computed from it ([`Gp::means_for_cross`]).

use std::cell::RefCell;
use std::collections::HashMap;

use nalgebra::DMatrix;

use super::{Gp, Outputs, predict::means_from_cross};
use crate::gp::GpError;

/// The kernel columns of `gp` at the raw points asked for so far, up to a byte budget; points
/// beyond it are computed every time.
pub struct CrossCache<'a> {
    gp: &'a Gp,
    /// The most columns kept (each n values).
    max_columns: usize,
    kept: RefCell<Kept>,
}

/// Inputs of at most this many dimensions are kept (θ and a few environment contexts); a GP of
/// more computes every column.
const MAX_DIM: usize = 8;

type Key = [u64; MAX_DIM];

#[derive(Default)]
struct Kept {
    /// A point's raw coordinates (their bits, zero after the last) → its column's slot.
    slots: HashMap<Key, usize>,
    /// The columns, n values each, in slot order.
    columns: Vec<f64>,
}

impl<'a> CrossCache<'a> {
    /// A cache for `gp` holding at most `max_bytes` of columns (at least none).
    pub fn new(gp: &'a Gp, max_bytes: usize) -> Self {
        let column_bytes = gp.len().max(1) * std::mem::size_of::<f64>();
        Self {
            gp,
            max_columns: max_bytes / column_bytes,
            kept: RefCell::new(Kept::default()),
        }
    }

    /// K(X, X*) (n × m) at m raw points (row-major m × d): [`Gp::cross_raw`] at those points, bit
    /// for bit, the points not kept computed in one batch and kept while the budget lasts.
    pub fn cross_raw(&self, xs_raw: &[f64]) -> Result<DMatrix<f64>, GpError> {
        let d = self.gp.dim;
        if d == 0 || d > MAX_DIM || !xs_raw.len().is_multiple_of(d) {
            // The GP's own check names what is wrong.
            return self.gp.cross_raw(xs_raw);
        }
        let n = self.gp.len();
        let m = xs_raw.len() / d;
        let keys: Vec<Key> = xs_raw
            .chunks_exact(d)
            .map(|x| {
                let mut k = [0; MAX_DIM];
                for (b, v) in k.iter_mut().zip(x) {
                    *b = v.to_bits();
                }
                k
            })
            .collect();
        let mut kept = self.kept.borrow_mut();
        let found: Vec<Option<usize>> = keys.iter().map(|k| kept.slots.get(k).copied()).collect();
        let missing: Vec<usize> = (0..m).filter(|&j| found[j].is_none()).collect();
        let fresh = if missing.is_empty() {
            DMatrix::zeros(n, 0)
        } else {
            let pts: Vec<f64> = missing
                .iter()
                .flat_map(|&j| xs_raw[j * d..(j + 1) * d].iter().copied())
                .collect();
            self.gp.cross_raw(&pts)?
        };
        let mut kt = DMatrix::zeros(n, m);
        for (j, slot) in found.iter().enumerate() {
            if let Some(s) = slot {
                kt.column_mut(j)
                    .copy_from_slice(&kept.columns[s * n..(s + 1) * n]);
            }
        }
        for (f, &j) in missing.iter().enumerate() {
            let col = fresh.column(f);
            kt.set_column(j, &col);
            let slots = kept.slots.len();
            if slots < self.max_columns && !kept.slots.contains_key(&keys[j]) {
                kept.columns.extend(col.iter());
                kept.slots.insert(keys[j], slots);
            }
        }
        Ok(kt)
    }

    /// How many columns are kept.
    pub fn len(&self) -> usize {
        self.kept.borrow().slots.len()
    }

    /// True when no column is kept.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl Gp {
    /// Posterior means (t × m) of `outputs` from K(X, X*) of [`Gp::cross_raw`] (or a
    /// [`CrossCache`]): [`Gp::mean_for`] at those points, bit for bit (each column alone).
    pub fn means_for_cross(
        &self,
        outputs: &Outputs,
        kt: &DMatrix<f64>,
    ) -> Result<DMatrix<f64>, GpError> {
        self.check_alpha(&outputs.alpha_t)?;
        self.check_n("K(X, X*) rows", kt.nrows())?;
        Ok(means_from_cross(kt, &outputs.means, &outputs.alpha_t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::{GpSpec, InputScaling, PriorMean, Profile, Stationary};

    fn gp() -> Gp {
        let spec = GpSpec {
            kernel: Stationary::new(Profile::SquaredExp, vec![0.4, 0.7, 1.1], 1.3)
                .with_period(1, std::f64::consts::TAU),
            noise_sd: 0.1,
            mean: PriorMean::Zero,
            scaling: InputScaling::identity(3),
        };
        let x: Vec<f64> = (0..60).map(|i| ((i * 37 % 101) as f64) * 0.05).collect();
        let y = DMatrix::from_fn(20, 2, |i, c| (i as f64 * 0.3 + c as f64).sin());
        Gp::new(spec, &x, y).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Columns and means from the cache equal fresh ones bit for bit, whether a point was kept
    /// before, is new, repeats within a batch, or falls beyond the budget; the budget is kept.
    #[test]
    fn cached_columns_are_the_fresh_ones() {
        let gp = gp();
        let n = gp.len();
        // Room for 5 columns.
        let cache = CrossCache::new(&gp, 5 * n * 8);
        let batches: [&[f64]; 3] = [
            &[0.1, 0.2, 0.3, 1.0, 2.0, 3.0, 0.5, 6.0, 1.5],
            &[1.0, 2.0, 3.0, 0.7, 0.1, 0.9, 0.7, 0.1, 0.9, 2.0, 5.5, 0.2],
            &[0.1, 0.2, 0.3, 4.0, 4.0, 4.0, 0.5, 6.0, 1.5, 1.0, 2.0, 3.0],
        ];
        let outputs = gp.outputs_ref().clone();
        for (b, xs) in batches.iter().enumerate() {
            let cached = cache.cross_raw(xs).unwrap_or_else(|e| panic!("{e}"));
            let fresh = gp.cross_raw(xs).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(cached.as_slice(), fresh.as_slice(), "batch {b}");
            let means = gp
                .means_for_cross(&outputs, &cached)
                .unwrap_or_else(|e| panic!("{e}"));
            let direct = gp.mean_for(&outputs, xs).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(means.as_slice(), direct.as_slice(), "means, batch {b}");
        }
        // Distinct points asked: 3, then 2 more (one twice), then 1 more: 6, of which 5 kept.
        assert_eq!(cache.len(), 5);
        assert!(cache.cross_raw(&[1.0, 2.0]).is_err(), "a partial point");
    }

    /// A budget below one column keeps nothing and still answers.
    #[test]
    fn a_cache_without_room_keeps_nothing() {
        let gp = gp();
        let cache = CrossCache::new(&gp, 8);
        let xs = [0.3, 0.3, 0.3];
        let a = cache.cross_raw(&xs).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a, gp.cross_raw(&xs).unwrap_or_else(|e| panic!("{e}")));
        assert!(cache.is_empty());
    }
}
