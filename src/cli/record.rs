//! The recording flags → a viewer sink and a recorder; what the user is told about it.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

use super::args::RecordArgs;
use crate::experiment::oracle::OracleTarget;
use crate::experiment::{NoObserver, Observer, RunConfig};
use crate::learner::SurfaceSpec;
use crate::viewer::{self, RecordOptions, Sink};
use crate::world::World;

/// Checks `--posterior-every` for runs of `episodes` episodes (the first `initial` of them random,
/// never imaged); warns, when the run `records`, that no episode would get an image.
pub(super) fn options(
    posterior_every: usize,
    episodes: usize,
    initial: usize,
    records: bool,
) -> Result<RecordOptions> {
    crate::experiment::limits::POSTERIOR_EVERY.check("--posterior-every", posterior_every)?;
    let imaged =
        posterior_every > 0 && (initial + 1..=episodes).any(|e| e.is_multiple_of(posterior_every));
    if records && posterior_every > 0 && !imaged {
        say!(
            "warning: --posterior-every {posterior_every}: no posterior images, no learner-chosen episode of the {episodes} is a multiple of it"
        );
    }
    Ok(RecordOptions {
        posterior_every,
        ..RecordOptions::default()
    })
}

/// The sink the flags ask for (`default_file` when none is named), or none.
pub(super) fn sink(a: &RecordArgs, default_file: PathBuf) -> Result<Option<Sink>> {
    let named = a.spawn.is_some() || a.connect.is_some() || a.save.is_some();
    if !viewer::AVAILABLE {
        if named {
            bail!(
                "--spawn, --connect and --save need the viewer: this fcps was built without the `viewer` cargo feature (rebuild with default features)"
            );
        }
        return Ok(None);
    }
    if a.no_record {
        return Ok(None);
    }
    Ok(Some(if let Some(port) = a.spawn {
        Sink::Spawn { port }
    } else if let Some(addr) = &a.connect {
        Sink::connect(Some(addr))?
    } else {
        Sink::Save(a.save.clone().unwrap_or(default_file))
    }))
}

/// Checks a `--save` path before any work is done (see [`viewer::save_mode`]); says when its
/// directory will be created (`named`: the user gave the path).
pub(super) fn check(sink: Option<&Sink>, named: bool) -> Result<()> {
    if let Some(Sink::Save(path)) = sink {
        viewer::save_mode(path)?;
        if let Some(dir) = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty() && !d.exists())
            && named
        {
            say!("note: creating {} for the recording", dir.display());
        }
    }
    Ok(())
}

/// A run's recorder, if it records.
pub(super) struct Session {
    #[cfg(feature = "viewer")]
    recorder: Option<viewer::Recorder>,
    none: NoObserver,
}

impl Session {
    /// Opens `sink`, before the run. A viewer that cannot be spawned, or no viewer at the
    /// `--connect` address, falls back to saving `fallback`; a recording that cannot be opened at
    /// all (a `--save` file that cannot be created) is an error, so the run does not go ahead
    /// unrecorded (it once ran to the end and then said so).
    #[cfg_attr(not(feature = "viewer"), allow(unused_variables))]
    pub(super) fn open(
        world: &World,
        config: &RunConfig,
        surfaces: &'static [SurfaceSpec],
        sink: Option<Sink>,
        options: &RecordOptions,
        oracle: Option<&[OracleTarget]>,
        fallback: &Path,
    ) -> Result<Session> {
        #[cfg(feature = "viewer")]
        let recorder = match sink {
            None => None,
            Some(sink) => {
                let open = |s: &Sink| {
                    viewer::Recorder::open(world, config, surfaces, s, options.clone(), oracle)
                };
                let opened = match open(&sink) {
                    Err(e)
                        if matches!(sink, Sink::Spawn { .. })
                            || matches!(e, viewer::OpenError::NoViewer(_)) =>
                    {
                        let why = if matches!(sink, Sink::Spawn { .. }) {
                            format!("could not start a viewer ({e})")
                        } else {
                            e.to_string()
                        };
                        say!(
                            "warning: {why}; saving the recording to {} instead",
                            fallback.display()
                        );
                        open(&Sink::Save(fallback.to_path_buf()))
                    }
                    other => other,
                };
                Some(opened.map_err(|e| {
                    anyhow::anyhow!(
                        "cannot record: {e}; nothing was run (allowed: a recording file that can be created, or --no-record)"
                    )
                })?)
            }
        };
        Ok(Session {
            #[cfg(feature = "viewer")]
            recorder,
            none: NoObserver,
        })
    }

    /// The observer to run with.
    pub(super) fn observer(&mut self) -> &mut dyn Observer {
        #[cfg(feature = "viewer")]
        if let Some(r) = self.recorder.as_mut() {
            return r;
        }
        &mut self.none
    }

    /// Closes the recording; the line to print about it, and whether it is a warning.
    pub(super) fn finish(self) -> Option<(String, bool)> {
        #[cfg(feature = "viewer")]
        if let Some(r) = self.recorder {
            return Some(match r.finish() {
                viewer::Finished::Saved(p) if p.as_os_str() == "-" => (
                    "recording: written to standard output (`rerun -` reads it from a pipe)".into(),
                    false,
                ),
                viewer::Finished::Saved(p) => (
                    format!(
                        "recording: {} (open it with: rerun {})",
                        p.display(),
                        shell_quote(&p.display().to_string())
                    ),
                    false,
                ),
                viewer::Finished::Streamed(to) => (format!("recording streamed to {to}"), false),
                viewer::Finished::NotDelivered { to, why } => (
                    format!(
                        "warning: recording to {to} not delivered: {why}; the results are kept"
                    ),
                    true,
                ),
            });
        }
        None
    }
}

/// `s` quoted for a POSIX shell when it needs it.
#[cfg(feature = "viewer")]
fn shell_quote(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// `fcps recording FILE`.
#[cfg(feature = "viewer")]
pub(super) fn summary(file: &Path) -> Result<std::process::ExitCode> {
    use std::io::Write;
    let (chunks, layout) = viewer::read::chunks_by_store(file)?;
    if !viewer::read::has_footer(file)? {
        bail!(
            "{} is truncated: it has no RRD footer (a recording cut short, or still being written; `rerun rrd verify` rejects it); its {} data chunks were readable",
            file.display(),
            chunks.len()
        );
    }
    let s = viewer::read::summarise(&chunks);
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{}: {} data chunks (and {} of the viewer layout, not listed)",
        file.display(),
        chunks.len(),
        layout.len()
    )?;
    writeln!(out, "{:<40} {:>8}  episodes", "entity", "rows")?;
    for (path, rows) in &s.rows {
        let eps =
            s.episodes
                .get(path)
                .map_or("static".to_string(), |e| match (e.first(), e.last()) {
                    (Some(a), Some(b)) => format!("{} values, {a}..={b}", e.len()),
                    _ => "-".into(),
                });
        writeln!(out, "{path:<40} {rows:>8}  {eps}")?;
    }
    let views = viewer::read::layout_views(&layout);
    if !views.is_empty() {
        writeln!(out, "\nthe layout's views (class, origin, title):")?;
        for v in views {
            writeln!(out, "  {:<13} {:<28} {}", v.class, v.origin, v.title)?;
        }
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// `fcps recording FILE` without the viewer.
#[cfg(not(feature = "viewer"))]
pub(super) fn summary(_file: &Path) -> Result<std::process::ExitCode> {
    bail!(
        "reading recordings needs the viewer: this fcps was built without the `viewer` cargo feature"
    )
}
