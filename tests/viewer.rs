use std::collections::BTreeSet;

use fcps::experiment::{NoObserver, Observer, Proposal, RunConfig, Tee};
use fcps::learner::{Inspection, Learner, REWARD_SURFACES, Settings};
use fcps::sim::Physics;
use fcps::viewer::read::{Chunk, chunks, summarise};
use fcps::viewer::{Finished, PosteriorGrid, RecordOptions, Recorder, Sink, colormap, paths};
use re_sdk_types::archetypes::{Image, Mesh3D, Points3D, Tensor};
use re_sdk_types::components::{ImageBuffer, Position3D, TensorData};
use re_sdk_types::datatypes::TensorBuffer;

use crate::common::{FLAT_RUN, fcps, flat_run, method, run_builtin, scratch_dir, world};

fn config(episodes: usize) -> RunConfig {
    RunConfig {
        method: method("fcps"),
        settings: Settings::Authors,
        episodes,
        initial: 9,
        eval_every: 10,
        grid: 8,
        physics: Physics::Rapier,
        world_seed: 2,
        learner_seed: 0,
        repeat: 0,
        overrides: Default::default(),
    }
}

/// Pixel launches, computed here from the documented layout (not with the library's helper).
fn documented_thetas(w: &fcps::world::World, grid: PosteriorGrid, speed: f64) -> Vec<f64> {
    let (az, el) = (w.launch.azimuth_rad, w.launch.elevation_rad);
    let mut out = Vec::new();
    for i in 0..grid.height {
        for j in 0..grid.width {
            out.push(el.max - (i as f64 + 0.5) * (el.max - el.min) / grid.height as f64);
            out.push(az.min + (j as f64 + 0.5) * (az.max - az.min) / grid.width as f64);
            out.push(speed);
        }
    }
    out
}

/// Takes the learner's posterior over the whole documented grid at every 10th proposal.
struct Capture {
    world: fcps::world::World,
    grid: PosteriorGrid,
    seen: Vec<(usize, Inspection)>,
}

impl Observer for Capture {
    fn on_proposal(&mut self, p: &Proposal<'_>, learner: &dyn Learner) {
        if !p.initial && p.episode.is_multiple_of(10) {
            let thetas = documented_thetas(&self.world, self.grid, p.commanded.speed_mps);
            match learner.inspect(p.ctx, &thetas) {
                Ok(ins) => self.seen.push((p.episode, ins)),
                Err(e) => panic!("inspect: {e}"),
            }
        }
    }
}

fn at_path<'a>(all: &'a [Chunk], path: &str) -> Vec<&'a Chunk> {
    all.iter()
        .filter(|c| c.entity_path().to_string().trim_start_matches('/') == path)
        .collect()
}

/// The batch of one component an entity was logged with at `episode`.
fn batch_at<C: re_sdk::Component + Clone>(
    all: &[Chunk],
    path: &str,
    component: re_sdk::ComponentIdentifier,
    episode: usize,
) -> Vec<C> {
    let timeline = re_sdk::TimelineName::from("episode");
    for c in at_path(all, path) {
        let times = c
            .iter_component_indices(timeline, component)
            .map(|(t, _)| t.as_i64());
        for (t, batch) in times.zip(c.iter_component::<C>(component)) {
            if t == episode as i64 {
                return batch.to_vec();
            }
        }
    }
    panic!("{path} has no {component} at episode {episode}")
}

#[test]
fn recording_holds_the_scene_the_episodes_and_the_learners_posterior() {
    let w = world("random", 2);
    let dir = scratch_dir("viewer-file-sink");
    let path = dir.join("run.rrd");
    let options = RecordOptions::default();
    let grid = options.grid;
    let mut recorder = Recorder::open(
        &w,
        &config(20),
        REWARD_SURFACES,
        &Sink::Save(path.clone()),
        options,
        None,
    )
    .expect("recorder opens");
    let mut capture = Capture {
        world: w.clone(),
        grid,
        seen: Vec::new(),
    };
    let result =
        run_builtin(&w, &config(20), None, &mut Tee(&mut recorder, &mut capture)).expect("run");
    assert_eq!(recorder.finish(), Finished::Saved(path.clone()));
    assert!(!dir.join("run.rrd.partial").exists());

    let all = chunks(&path).expect("the rerun decoder reads the file back");
    let summary = summarise(&all);
    let mut expected: Vec<String> = [
        paths::WORLD,
        paths::TERRAIN,
        paths::CANNON,
        paths::BARREL,
        paths::TARGET_SQUARE,
        paths::SHOT_TARGET,
        paths::SHOT_TRAJECTORY,
        paths::SHOT_BALL,
        paths::SHOT_IMPACT,
        paths::SHOT_INTENDED,
        paths::EVAL_TARGETS,
        paths::EVAL_IMPACTS,
        paths::EVAL_MISSES,
        paths::TRAINING_REWARD,
        paths::GRID_REWARD,
        paths::INFO,
        paths::LOG,
        "world/cannon/base",
        "world/cannon/barrel/model",
        "world/targets/grid",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for s in REWARD_SURFACES.iter().map(|s| s.name) {
        for leaf in ["image", "values", "chosen"] {
            expected.push(format!("{}/{s}/{leaf}", paths::POSTERIOR));
        }
    }
    for p in &expected {
        assert!(
            summary.rows.contains_key(p),
            "missing entity {p}: {:?}",
            summary.rows.keys()
        );
    }
    let episodes = |p: &str| summary.episodes.get(p).cloned().unwrap_or_default();
    // No oracle was given: the regret and oracle series have only their static style.
    assert!(episodes(paths::REGRET).is_empty());
    assert!(episodes(paths::ORACLE_REWARD).is_empty());
    assert_eq!(episodes(paths::GRID_REWARD), BTreeSet::from([10, 20]));
    assert_eq!(
        episodes(paths::SHOT_IMPACT),
        (1..=20).collect::<BTreeSet<i64>>()
    );
    assert_eq!(episodes(paths::SHOT_TRAJECTORY).len(), 20);
    assert_eq!(episodes(paths::EVAL_TARGETS), BTreeSet::from([10, 20]));
    assert_eq!(episodes("posterior/mean/image"), BTreeSet::from([10, 20]));
    assert_eq!(summary.rows[paths::SHOT_IMPACT], 20);
    // The ball has one row per trajectory sample of every flight.
    assert!(summary.rows[paths::SHOT_BALL] > 20 * 10);

    // The posterior images are the learner's posterior at the documented pixel launches.
    assert_eq!(capture.seen.len(), 2);
    for (ep, ins) in &capture.seen {
        assert_eq!(ins.values.len(), REWARD_SURFACES.len());
        for (name, want) in REWARD_SURFACES.iter().map(|s| s.name).zip(&ins.values) {
            let base = format!("{}/{name}", paths::POSTERIOR);
            let t: Vec<TensorData> = batch_at(
                &all,
                &format!("{base}/values"),
                Tensor::descriptor_data().component,
                *ep,
            );
            let got: Vec<f32> = match &t[0].0.buffer {
                TensorBuffer::F32(b) => b.to_vec(),
                other => panic!("{name} values are {:?}, not f32", other.dtype()),
            };
            assert_eq!(
                t[0].0.shape.to_vec(),
                vec![grid.height as u64, grid.width as u64]
            );
            assert_eq!(got.len(), want.len());
            for (k, (g, v)) in got.iter().zip(want.iter()).enumerate() {
                assert_eq!(*g, *v as f32, "{name} pixel {k} at episode {ep}");
            }
            let img: Vec<ImageBuffer> = batch_at(
                &all,
                &format!("{base}/image"),
                Image::descriptor_buffer().component,
                *ep,
            );
            let bytes: &[u8] = &img[0].0.0;
            let [lo, hi] = colormap::value_range(want);
            for k in [
                0,
                1,
                37,
                grid.width * 7 + 11,
                want.len() / 2,
                want.len() - 1,
            ] {
                let rgb = colormap::viridis(colormap::unit(want[k], lo, hi));
                assert_eq!(&bytes[3 * k..3 * k + 3], &rgb, "{name} image pixel {k}");
            }
        }
    }
    // The recorded run is the run: as many training rewards as episodes.
    assert_eq!(result.episodes.len(), 20);

    // The drawn ground is the whole terrain, so every impact lies on it (a mesh of only the
    // target square and a margin left misses running into the void).
    let half = w.terrain.half_extent_m() as f32;
    let mesh: Vec<Position3D> = at_path(&all, paths::TERRAIN)
        .iter()
        .flat_map(|c| {
            c.iter_component::<Position3D>(Mesh3D::descriptor_vertex_positions().component)
        })
        .flat_map(|b| b.to_vec())
        .collect();
    let extent = |k: usize| {
        mesh.iter()
            .map(|p| p.0[k])
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    assert_eq!(extent(0), (-half, half));
    assert_eq!(extent(1), (-half, half));
    for ep in [10, 20] {
        let impacts: Vec<Position3D> = batch_at(
            &all,
            paths::EVAL_IMPACTS,
            Points3D::descriptor_positions().component,
            ep,
        );
        assert_eq!(impacts.len(), 64);
        assert!(
            impacts
                .iter()
                .all(|p| p.0[0].abs() <= half && p.0[1].abs() <= half)
        );
    }
}

#[test]
fn recording_does_not_change_the_run() {
    let w = world("random", 2);
    let dir = scratch_dir("viewer-same-run");
    let mut recorder = Recorder::open(
        &w,
        &config(20),
        REWARD_SURFACES,
        &Sink::Save(dir.join("r.rrd")),
        RecordOptions::default(),
        None,
    )
    .expect("recorder opens");
    let recorded = run_builtin(&w, &config(20), None, &mut recorder).expect("run");
    recorder.finish();
    let plain = run_builtin(&w, &config(20), None, &mut NoObserver).expect("run");
    assert_eq!(recorded.episodes, plain.episodes);
    assert_eq!(recorded.checkpoints, plain.checkpoints);
}

#[test]
fn main_run_saves_beside_its_results_and_says_how_to_open_it() {
    let dir = scratch_dir("viewer-main-run");
    let out = dir.to_str().expect("utf-8 path");
    let o = fcps(&flat_run("12", out, &[]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let file = dir.join(format!("{FLAT_RUN}.rrd"));
    assert!(
        stdout.contains(&format!(
            "recording: {} (open it with: rerun ",
            file.display()
        )),
        "{stdout}"
    );
    assert!(file.exists());
    assert!(dir.join(format!("{FLAT_RUN}/result.json")).exists());
    let s = fcps(&["recording", file.to_str().expect("utf-8")]);
    assert!(s.status.success());
    let listing = String::from_utf8_lossy(&s.stdout);
    assert!(listing.contains("world/terrain"), "{listing}");
    assert!(listing.contains("world/shot/impact"), "{listing}");

    // --no-record writes no recording.
    let quiet = dir.join("no-record");
    let q = quiet.to_str().expect("utf-8");
    let o = fcps(&flat_run("12", q, &["--no-record"]));
    assert!(o.status.success());
    assert!(!quiet.join(format!("{FLAT_RUN}.rrd")).exists());
    assert!(quiet.join(format!("{FLAT_RUN}/result.json")).exists());
}

#[test]
fn experiment_records_each_run_when_asked() {
    let dir = scratch_dir("viewer-experiment");
    let out = dir.join("exp");
    let rec = dir.join("rec");
    let o = fcps(&[
        "experiment",
        "--worlds",
        "1",
        "--episodes",
        "10",
        "--methods",
        "fcps:authors",
        "--physics",
        "analytic",
        "--quiet",
        "--out",
        out.to_str().expect("utf-8"),
        "--record",
        rec.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("recordings: 1 in "), "{stdout}");
    let files: Vec<_> = std::fs::read_dir(&rec)
        .expect("record dir")
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().to_string()))
        .collect();
    assert_eq!(
        files,
        vec!["paper-seed1-fcps-authors-analytic.rrd".to_string()],
        "{files:?}"
    );
}

#[test]
#[ignore = "needs the `rerun` command (pip install rerun-sdk==0.36.3); .ci/run installs it and runs this test"]
fn the_rerun_command_line_verifies_a_recording() {
    let version = match std::process::Command::new("rerun")
        .arg("--version")
        .output()
    {
        Ok(o) => String::from_utf8_lossy(&o.stdout).to_string(),
        Err(e) => panic!("no `rerun` command on the PATH ({e}): pip install rerun-sdk==0.36.3"),
    };
    assert!(version.contains("0.36.3"), "rerun --version: {version}");
    let dir = scratch_dir("viewer-rerun-cli");
    let file = dir.join("verify.rrd");
    let o = fcps(&[
        "--world",
        "random",
        "--seed",
        "4",
        "--episodes",
        "20",
        "--no-oracle",
        "--quiet",
        "--out",
        dir.to_str().expect("utf-8"),
        "--save",
        file.to_str().expect("utf-8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = std::process::Command::new("rerun")
        .args(["rrd", "verify"])
        .arg(&file)
        .output()
        .expect("rerun rrd verify runs");
    assert!(
        v.status.success(),
        "rerun rrd verify: {}{}",
        String::from_utf8_lossy(&v.stdout),
        String::from_utf8_lossy(&v.stderr)
    );
}

/// A learner that models impacts puts, at every checkpoint, its predicted impact of each greedy
/// shot beside the actual one; a learner of rewards has none to show.
#[test]
fn recording_shows_predicted_against_actual_impacts_for_the_outcome_model() {
    let w = world("random", 2);
    let dir = scratch_dir("viewer-predicted");
    for (name, settings, expect) in [
        ("outcome", Settings::Tuned, true),
        ("fcps", Settings::Authors, false),
    ] {
        let c = RunConfig {
            method: method(name),
            settings,
            physics: Physics::Analytic,
            ..config(20)
        };
        let learner = c
            .learner(&fcps::learner::registry::Registry::builtin(), &w)
            .expect("learner");
        let path = dir.join(format!("{name}.rrd"));
        let mut recorder = Recorder::open(
            &w,
            &c,
            learner.surfaces(),
            &Sink::Save(path.clone()),
            RecordOptions::default(),
            None,
        )
        .expect("recorder opens");
        let result = fcps::experiment::run(&w, &c, learner, None, &mut recorder).expect("run");
        assert_eq!(recorder.finish(), Finished::Saved(path.clone()));
        let summary = summarise(&chunks(&path).expect("reads back"));
        let episodes = |p: &str| summary.episodes.get(p).cloned().unwrap_or_default();
        if expect {
            assert_eq!(episodes(paths::EVAL_PREDICTED), BTreeSet::from([10, 20]));
            assert_eq!(
                episodes(paths::EVAL_PREDICTION_ERRORS),
                BTreeSet::from([10, 20])
            );
            assert!(summary.rows.contains_key("posterior/miss/image"));
        } else {
            assert!(!summary.rows.contains_key(paths::EVAL_PREDICTED));
        }
        assert_eq!(result.checkpoints.len(), 2);
    }
}

/// An active learner's recording shows p_opt of its entropy search beside the posterior images,
/// at the episodes the learner chose (10 and 20 here).
#[test]
fn recording_shows_p_opt_for_the_active_learners() {
    let w = world("random", 2);
    let dir = scratch_dir("viewer-p-opt");
    for name in ["fcps-active", "aces"] {
        let c = RunConfig {
            method: method(name),
            physics: Physics::Analytic,
            eval_every: 0,
            ..config(20)
        };
        let learner = c
            .learner(&fcps::learner::registry::Registry::builtin(), &w)
            .expect("learner");
        let path = dir.join(format!("{name}.rrd"));
        let mut recorder = Recorder::open(
            &w,
            &c,
            learner.surfaces(),
            &Sink::Save(path.clone()),
            RecordOptions::default(),
            None,
        )
        .expect("recorder opens");
        fcps::experiment::run(&w, &c, learner, None, &mut recorder).expect("run");
        assert_eq!(recorder.finish(), Finished::Saved(path.clone()));
        let summary = summarise(&chunks(&path).expect("reads back"));
        let episodes = |p: &str| summary.episodes.get(p).cloned().unwrap_or_default();
        assert_eq!(
            episodes("posterior/p_opt/image"),
            BTreeSet::from([10, 20]),
            "{name}"
        );
        assert!(summary.rows.contains_key("posterior/mean/image"));
    }
}

/// `--posterior-every N` images the learner-chosen episodes that are multiples of N (not every
/// N-th chosen episode), and warns when no episode of the run is one.
#[test]
fn posterior_images_at_multiples_of_n() {
    let dir = scratch_dir("viewer-posterior-every");
    let out = dir.to_str().expect("utf-8 path");
    for (n, want, warns) in [
        ("3", BTreeSet::from([12, 15, 18]), false),
        ("10", BTreeSet::from([10, 20]), false),
        ("25", BTreeSet::new(), true),
    ] {
        let file = dir.join(format!("every-{n}.rrd"));
        let o = fcps(&flat_run(
            "20",
            out,
            &[
                "--save",
                file.to_str().expect("utf-8"),
                "--posterior-every",
                n,
            ],
        ));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert_eq!(err.contains("no posterior images"), warns, "{n}: {err}");
        let summary = summarise(&chunks(&file).expect("reads back"));
        let got = summary
            .episodes
            .get("posterior/mean/image")
            .cloned()
            .unwrap_or_default();
        assert_eq!(got, want, "--posterior-every {n}");
    }
}

/// The layout a recording carries: the scene starts at an eye on the cannon, the curves set their
/// legends, one 2-D panel per learner surface with its visible bounds and, around each image, its
/// axes, colour bar, values and title; with `--posterior-every 0` no posterior panel and no
/// posterior entity at all.
#[test]
fn the_layout_frames_the_scene_and_gives_each_posterior_its_scale() {
    let dir = scratch_dir("viewer-layout");
    let out = dir.to_str().expect("utf-8 path");
    let read = |file: &std::path::Path| {
        let (data, layout) = fcps::viewer::read::chunks_by_store(file).expect("reads");
        (summarise(&data), fcps::viewer::read::layout_views(&layout))
    };
    let with = dir.join("with.rrd");
    let o = fcps(&flat_run(
        "20",
        out,
        &["--save", with.to_str().expect("utf-8")],
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (summary, views) = read(&with);
    let find = |class: &str, title: &str| {
        views
            .iter()
            .find(|v| v.class == class && v.title == title)
            .unwrap_or_else(|| panic!("no {class} view `{title}` in {views:?}"))
    };
    let scene = find("3D", "scene");
    assert_eq!(scene.origin, paths::WORLD);
    assert!(scene.properties.contains("EyeControls3D"), "{scene:?}");
    for title in ["grid reward vs oracle", "mean regret"] {
        assert!(find("TimeSeries", title).properties.contains("PlotLegend"));
    }
    assert_eq!(find("TextDocument", "run").origin, paths::INFO);
    let panels: Vec<_> = views.iter().filter(|v| v.class == "2D").collect();
    assert_eq!(panels.len(), REWARD_SURFACES.len(), "{views:?}");
    for s in REWARD_SURFACES {
        let base = format!("{}/{}", paths::POSTERIOR, s.name);
        let panel = find("2D", s.title);
        assert_eq!(panel.origin, base);
        assert!(panel.properties.contains("VisualBounds2D"), "{panel:?}");
        for leaf in ["axes", "ticks", "colour_bar"] {
            assert!(
                summary.rows.contains_key(&format!("{base}/{leaf}")),
                "{base}/{leaf}"
            );
        }
        for leaf in ["scale", "title", "image"] {
            assert_eq!(
                summary.episodes.get(&format!("{base}/{leaf}")),
                Some(&BTreeSet::from([10, 20])),
                "{base}/{leaf}"
            );
        }
    }
    assert!(summary.rows.contains_key(paths::CANNON_MARK));

    let without = dir.join("without.rrd");
    let o = fcps(&flat_run(
        "20",
        out,
        &[
            "--save",
            without.to_str().expect("utf-8"),
            "--posterior-every",
            "0",
        ],
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (summary, views) = read(&without);
    assert!(views.iter().all(|v| v.class != "2D"), "{views:?}");
    assert!(views.iter().any(|v| v.class == "3D"), "{views:?}");
    assert!(
        summary
            .rows
            .keys()
            .all(|p| !p.starts_with(paths::POSTERIOR)),
        "{:?}",
        summary.rows.keys()
    );
}
