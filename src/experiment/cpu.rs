//! The CPU time of the calling thread: what a run's learner spends, unmoved by other processes
//! competing for the machine (its wall time is moved by them). A run's learner works on the
//! thread that runs its episode loop, so the thread's clock is the learner's.

/// CPU-seconds the calling thread has used so far, where the platform has a per-thread clock
/// (POSIX `CLOCK_THREAD_CPUTIME_ID`); `None` elsewhere.
pub fn thread_cpu_secs() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec for the duration of the call, and
        // CLOCK_THREAD_CPUTIME_ID is a clock id every POSIX system defines.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        (rc == 0).then_some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// A sum of the calling thread's CPU time over timed sections ([`CpuMeter::time`]); it reads
/// `None` on a platform without a per-thread clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct CpuMeter {
    secs: f64,
    unavailable: bool,
}

impl CpuMeter {
    /// Runs `f`, adding the CPU time it took on this thread.
    pub fn time<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let start = thread_cpu_secs();
        let out = f();
        match (start, thread_cpu_secs()) {
            (Some(a), Some(b)) => self.secs += (b - a).max(0.0),
            _ => self.unavailable = true,
        }
        out
    }

    /// The CPU-seconds of the timed sections so far.
    pub fn secs(&self) -> Option<f64> {
        (!self.unavailable).then_some(self.secs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Work on this thread is counted; a sleep (no CPU) is not — a wall clock would count both.
    #[test]
    fn the_meter_counts_this_threads_work_not_its_sleep() {
        let Some(_) = thread_cpu_secs() else {
            return; // no per-thread clock on this platform: the meter reads None (checked below)
        };
        let mut m = CpuMeter::default();
        let mut x = 0u64;
        m.time(|| {
            for i in 0..30_000_000u64 {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
            }
        });
        std::hint::black_box(x);
        let worked = m.secs().unwrap_or(0.0);
        assert!(worked > 0.0, "work counted {worked}");
        m.time(|| std::thread::sleep(std::time::Duration::from_millis(300)));
        let slept = m.secs().unwrap_or(0.0) - worked;
        assert!(slept < 0.1, "a 0.3 s sleep counted {slept} CPU-s");
    }
}
