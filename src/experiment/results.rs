//! Result files of a run, written atomically (to a temporary name, then renamed), so a file that
//! exists is complete: `result.json` (config, every episode, every checkpoint, the oracle),
//! `episodes.csv` and `checkpoints.csv` (tidy, one row per episode / checkpoint). The oracle of a
//! world is cached beside the runs, keyed by a hash of the world, the grid and the physics.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::RunResult;
use super::oracle::OracleTarget;

/// Writes `bytes` to `path` atomically. Each call writes its own temporary file (process id and a
/// per-process counter), so writers of the same path in parallel (two sweep points that share a
/// world's oracle) never rename each other's file away; the last rename wins, and both wrote the
/// same bytes.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension(format!(
        "{}.tmp-{}-{}",
        path.extension().and_then(|e| e.to_str()).unwrap_or(""),
        std::process::id(),
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let temporary = crate::temporaries::register(&tmp);
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    temporary.keep();
    Ok(())
}

/// Removes the temporary files of [`write_atomic`] (`NAME.EXT.tmp-PID-N`) in `dir` that a process
/// no longer running left behind (one stopped mid-write); a live writer's are kept. Returns how many
/// were removed. Only where a process's liveness can be seen (`/proc`); elsewhere none.
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let proc_fs = Path::new("/proc/self");
    if !proc_fs.exists() {
        return 0;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let Some(name) = p.file_name().and_then(|n| n.to_str()) else {
                return false;
            };
            let Some((_, rest)) = name.rsplit_once(".tmp-") else {
                return false;
            };
            let Some((pid, n)) = rest.split_once('-') else {
                return false;
            };
            let (Ok(pid), Ok(_)) = (pid.parse::<u32>(), n.parse::<u64>()) else {
                return false;
            };
            pid != std::process::id()
                && !Path::new("/proc").join(pid.to_string()).exists()
                && p.is_file()
        })
        .filter(|p| std::fs::remove_file(p).is_ok())
        .count()
}

/// The directory of one run under `out`.
pub fn run_dir(out: &Path, result: &RunResult) -> PathBuf {
    let c = &result.config;
    out.join(format!(
        "{}-seed{}-{}-{}-{}",
        result.world,
        c.world_seed,
        c.method.as_str(),
        c.settings.name(),
        c.physics.name()
    ))
}

/// Writes the run's three files; returns the directory.
pub fn write_run(out: &Path, result: &RunResult) -> std::io::Result<PathBuf> {
    let dir = run_dir(out, result);
    let json = serde_json::to_vec_pretty(result).map_err(std::io::Error::other)?;
    write_atomic(&dir.join("result.json"), &json)?;
    let mut ep = String::from(
        "episode,initial,target_x_m,target_y_m,env,elevation_rad,azimuth_rad,speed_mps,realised_elevation_rad,outcome,impact_x_m,impact_y_m,impact_z_m,flight_secs,reward\n",
    );
    for e in &result.episodes {
        ep.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            e.episode,
            e.initial,
            e.target.x_m,
            e.target.y_m,
            e.env
                .0
                .iter()
                .map(f64::to_string)
                .collect::<Vec<_>>()
                .join(";"),
            e.commanded.elevation_rad,
            e.commanded.azimuth_rad,
            e.commanded.speed_mps,
            e.realised.elevation_rad,
            e.outcome.name(),
            e.impact_in_world[0],
            e.impact_in_world[1],
            e.impact_in_world[2],
            e.flight_secs,
            e.reward
        ));
    }
    write_atomic(&dir.join("episodes.csv"), ep.as_bytes())?;
    let mut cp = String::from("episode,mean_reward,mean_regret\n");
    for c in &result.checkpoints {
        let regret = c.mean_regret.map(|r| r.to_string()).unwrap_or_default();
        cp.push_str(&format!("{},{},{}\n", c.episode, c.mean_reward, regret));
    }
    write_atomic(&dir.join("checkpoints.csv"), cp.as_bytes())?;
    Ok(dir)
}

/// Reads a cached oracle, if present and readable.
pub fn read_oracle(path: &Path) -> Option<Vec<OracleTarget>> {
    let text = std::fs::read(path).ok()?;
    serde_json::from_slice(&text).ok()
}

/// Caches an oracle.
pub fn write_oracle(path: &Path, oracle: &[OracleTarget]) -> std::io::Result<()> {
    let json = serde_json::to_vec_pretty(oracle).map_err(std::io::Error::other)?;
    write_atomic(path, &json)
}

#[cfg(test)]
mod tests {
    /// A temporary file of a process that is gone is removed; this process's and other files stay.
    #[test]
    fn stale_temporaries_are_removed_live_ones_kept() {
        if !std::path::Path::new("/proc/self").exists() {
            return; // no way to see a process's liveness here; nothing is removed (checked above)
        }
        let dir = std::env::temp_dir().join(format!("fcps-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        assert!(std::fs::create_dir_all(&dir).is_ok());
        // Above the kernel's largest pid (2^22): never a live process.
        let dead = dir.join("run.json.tmp-4999999-0");
        let live = dir.join(format!("run.json.tmp-{}-3", std::process::id()));
        let other = dir.join("run.json");
        let odd = dir.join("notes.tmp-abc-1");
        for p in [&dead, &live, &other, &odd] {
            assert!(std::fs::write(p, b"x").is_ok());
        }
        assert_eq!(super::remove_stale_temporaries(&dir), 1);
        assert!(!dead.exists() && live.exists() && other.exists() && odd.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Floats read back bit-identical (serde_json's default parser can be 1 ulp off, and a
    /// warm-cache run then differed in the last bit from a cold one).
    #[test]
    fn oracle_floats_round_trip_bit_for_bit() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut draw = || -> f64 {
            let m: f64 = rng.random_range(-1.0..1.0);
            m * 10f64.powi(rng.random_range(-20..20))
        };
        let oracle: Vec<super::OracleTarget> = (0..2000)
            .map(|_| super::OracleTarget {
                target: crate::task::TargetContext {
                    x_m: draw(),
                    y_m: draw(),
                },
                launch: crate::task::Launch {
                    elevation_rad: draw(),
                    azimuth_rad: draw(),
                    speed_mps: draw(),
                },
                reward_analytic: draw(),
                flat_ground_reward: Some(draw()),
                reward: draw(),
            })
            .collect();
        let dir = std::env::temp_dir().join(format!("fcps-roundtrip-{}", std::process::id()));
        let path = dir.join("oracle.json");
        assert!(super::write_oracle(&path, &oracle).is_ok());
        let back = super::read_oracle(&path).unwrap_or_default();
        let bits = |o: &[super::OracleTarget]| -> Vec<u64> {
            o.iter()
                .flat_map(|t| {
                    [
                        t.target.x_m,
                        t.target.y_m,
                        t.launch.elevation_rad,
                        t.launch.azimuth_rad,
                        t.launch.speed_mps,
                        t.reward_analytic,
                        t.reward,
                    ]
                })
                .map(f64::to_bits)
                .collect()
        };
        let (a, b) = (bits(&back), bits(&oracle));
        assert_eq!(a.len(), b.len());
        let changed = a.iter().zip(&b).filter(|(x, y)| x != y).count();
        assert_eq!(
            changed,
            0,
            "{changed} of {} floats read back changed",
            a.len()
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn parallel_writers_of_one_path_all_succeed() {
        let dir = std::env::temp_dir().join(format!("fcps-atomic-{}", std::process::id()));
        let path = dir.join("same.json");
        let results: Vec<std::io::Result<()>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|_| {
                    let path = &path;
                    s.spawn(move || {
                        (0..20).try_for_each(|_| super::write_atomic(path, b"same bytes"))
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err(std::io::Error::other("panicked")))
                })
                .collect()
        });
        for r in results {
            assert!(r.is_ok(), "{r:?}");
        }
        assert_eq!(
            std::fs::read(&path).ok().as_deref(),
            Some(&b"same bytes"[..])
        );
        let left: Vec<_> = std::fs::read_dir(&dir)
            .map(|d| d.filter_map(|e| e.ok()).map(|e| e.file_name()).collect())
            .unwrap_or_default();
        assert_eq!(left.len(), 1, "temporary files left: {left:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
