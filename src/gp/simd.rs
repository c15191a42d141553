//! Which instruction set the GP's hot loops run in: AVX2 where the CPU has it (checked at run
//! time, so one binary runs on any x86-64), the baseline (SSE2) otherwise.
//!
//! The loops are written once and compiled twice ([`avx2_or_baseline`]): a copy for AVX2
//! (`#[target_feature]`) and one for the baseline, the dispatch choosing at each call. Every value
//! is the same bit for bit in either: the loops use only additions, multiplications and
//! comparisons, which IEEE 754 rounds alike in a wide register and a narrow one, and Rust never
//! fuses a multiply and an add unless asked (`mul_add`, which the loops do not use); only the
//! number of lanes an instruction works on changes. `tests/gp_exact.rs` holds the two copies to
//! each other.

use std::cell::Cell;

use wide::f64x4;

thread_local! {
    static BASELINE: Cell<bool> = const { Cell::new(false) };
}

/// Whether the AVX2 copies run on this thread: the CPU has AVX2 and [`baseline`] is not in force.
#[inline]
pub fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        !BASELINE.with(Cell::get) && std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `f` with the baseline copies on this thread (for the tests that hold the two copies to each
/// other; what it returns is the same either way).
pub fn baseline<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            BASELINE.with(|b| b.set(self.0));
        }
    }
    let _restore = Restore(BASELINE.with(|b| b.replace(true)));
    f()
}

/// `fn NAME(ARGS) = BODY;` (or `fn NAME(ARGS) -> RET = BODY;`) defines NAME, which runs
/// `BODY(ARGS)` compiled for AVX2 where the CPU has it ([`avx2`]) and for the baseline otherwise.
/// BODY must be `#[inline(always)]` (and so must what it calls in its loops), so that each copy
/// is compiled for its own instructions.
macro_rules! avx2_or_baseline {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) = $body:path;) => {
        $crate::gp::simd::avx2_or_baseline! {
            $(#[$m])* $vis fn $name($($arg: $ty),*) -> () = $body;
        }
    };
    (
        $(#[$m:meta])*
        $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty = $body:path;
    ) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) -> $ret {
                    $body($($arg),*)
                }
                if $crate::gp::simd::avx2() {
                    // SAFETY: AVX2 is all `avx2` needs of the CPU, and `simd::avx2` found it.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}
pub(crate) use avx2_or_baseline;

/// The first four values of `x` as one vector (`x` has at least four).
#[inline(always)]
pub(crate) fn four(x: &[f64]) -> f64x4 {
    f64x4::new(std::array::from_fn(|k| x[k]))
}
