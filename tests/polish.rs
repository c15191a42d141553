//! Contract: the polish's memo ([`fcps::learner::optimise`]) changes no number — an objective
//! that keeps work with its values ends every polish at the same point, bit for bit, as one that
//! keeps nothing — and it computes no point's gradient twice. Every `grad_after` also checks that
//! it got the work kept at its own point (argmin asks for a gradient only where it last asked for
//! a value, so this guards the memo's key against a future solver rather than today's).

use std::cell::Cell;

use fcps::learner::optimise::{Objective, SearchBox, polish_one, polish_plain};

/// A tilted bowl with ripples over 3-D; counts its gradients, and keeps (when `keeps`) the point
/// itself with each value, so `grad_after` can check that it got the kept work of its own point.
struct Bowl {
    keeps: bool,
    values: Cell<usize>,
    grads: Cell<usize>,
}

impl Bowl {
    fn new(keeps: bool) -> Self {
        Self {
            keeps,
            values: Cell::new(0),
            grads: Cell::new(0),
        }
    }

    fn f(x: &[f64]) -> f64 {
        -(x[0] - 0.3).powi(2) + 0.3 * (3.0 * x[0]).sin()
            - (x[1] - 0.2).powi(2)
            - 0.25 * (x[2] - 4.0).powi(2)
            + 0.2 * x[2].sin()
    }

    fn grad(x: &[f64]) -> Vec<f64> {
        vec![
            -2.0 * (x[0] - 0.3) + 0.3 * (3.0 * x[0]).cos() * 3.0,
            -2.0 * (x[1] - 0.2),
            -0.5 * (x[2] - 4.0) + 0.2 * (x[2]).cos(),
        ]
    }
}

impl Objective for Bowl {
    fn values(&self, p: &[f64]) -> Vec<f64> {
        self.values.set(self.values.get() + p.len() / 3);
        p.chunks_exact(3).map(Self::f).collect()
    }

    fn value_grad(&self, x: &[f64]) -> (f64, Vec<f64>) {
        self.grads.set(self.grads.get() + 1);
        (Self::f(x), Self::grad(x))
    }

    fn value_kept(&self, x: &[f64]) -> (f64, Option<Vec<f64>>) {
        let v = self.values(x)[0];
        (v, self.keeps.then(|| x.to_vec()))
    }

    fn grad_after(&self, x: &[f64], kept: &[f64]) -> Vec<f64> {
        assert!(self.keeps);
        let same =
            kept.len() == x.len() && kept.iter().zip(x).all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "the memo handed over the work of {kept:?} for {x:?}");
        self.grads.set(self.grads.get() + 1);
        Self::grad(x)
    }
}

#[test]
fn kept_work_changes_no_polish_and_no_gradient_is_computed_twice() {
    let sbox = SearchBox {
        lo: vec![0.0, -3.0, 1.0],
        hi: vec![1.0, 3.0, 8.0],
        periodic: vec![false, false, false],
    };
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    // Starts inside, on the edge and where the unconstrained polish leaves the box.
    for start in [
        vec![0.5, 0.5, 3.0],
        vec![0.0, 2.9, 7.9],
        vec![0.95, -2.5, 1.2],
    ] {
        for polish in [polish_one, polish_plain] {
            let (plain, kept) = (Bowl::new(false), Bowl::new(true));
            let (xa, va) = polish(&plain, &sbox, start.clone(), 30);
            let (xb, vb) = polish(&kept, &sbox, start.clone(), 30);
            assert_eq!(bits(&xa), bits(&xb), "from {start:?}");
            assert_eq!(va.to_bits(), vb.to_bits(), "from {start:?}");
            // The line search asks for the gradient at each point it valued, and L-BFGS again at
            // the point it accepts: without the memo there are more gradients than values.
            for b in [&plain, &kept] {
                assert!(b.grads.get() > 0, "from {start:?}");
                assert!(
                    b.grads.get() <= b.values.get(),
                    "from {start:?}: {} gradients for {} values",
                    b.grads.get(),
                    b.values.get()
                );
            }
        }
    }
}
