//! The default layout a recording carries (its blueprint), written from the blueprint archetypes
//! so that views get the properties the SDK's builder does not offer in 0.36: the 3-D view's
//! starting eye, the curves' legend corners, the posterior panels' visible bounds.
//!
//! Views and containers get fixed ids (their order in the tree), so the same run writes the same
//! layout.

use re_sdk::RecordingStream;
use re_sdk::external::re_log_types::{BlueprintActivationCommand, LogMsg};
use re_sdk_types::blueprint::archetypes::{
    ContainerBlueprint, EntityBehavior, EyeControls3D, PanelBlueprint, PlotLegend,
    TimePanelBlueprint, ViewBlueprint, ViewContents, ViewportBlueprint, VisualBounds2D,
};
use re_sdk_types::blueprint::components::{
    ColumnShare, ContainerKind, Corner2D, Eye3DKind, IncludedContent, PanelState, PlayState,
    QueryExpression, RootContainer, RowShare, TimelineName, ViewClass,
};
use re_sdk_types::components::{Name, Visible};
use re_sdk_types::datatypes::{Float32, Range1D, Range2D};
use re_sdk_types::{Archetype, AsComponents, SerializedComponentBatch};

use super::paths;
use crate::learner::SurfaceSpec;
use crate::world::World;

/// One node of the layout: a container of nodes, or a view.
pub(super) enum Node {
    /// A container.
    Container {
        /// Horizontal, vertical or tabs.
        kind: ContainerKind,
        /// Children, in order.
        children: Vec<Node>,
        /// Relative widths (horizontal) or heights (vertical) of the children.
        shares: Vec<f32>,
    },
    /// A view.
    View(View),
}

/// A view: its class (`3D`, `2D`, `TimeSeries`, `TextDocument`, `TextLog`), title, origin,
/// contents and properties.
pub(super) struct View {
    /// The viewer's class identifier.
    pub class: &'static str,
    /// Its title.
    pub title: String,
    /// Its origin entity.
    pub origin: String,
    /// Its entity queries (`$origin/**` when empty).
    pub contents: Vec<String>,
    /// Its properties and per-entity overrides: (blueprint path under the view's, the
    /// archetype's components).
    pub parts: Vec<(String, Vec<SerializedComponentBatch>)>,
}

impl View {
    fn new(class: &'static str, title: impl Into<String>, origin: impl Into<String>) -> View {
        View {
            class,
            title: title.into(),
            origin: origin.into(),
            contents: Vec::new(),
            parts: Vec::new(),
        }
    }

    /// `archetype` for `entity` in this view only (where the viewer reads entity behaviour).
    fn entity_override(mut self, entity: &str, archetype: &dyn AsComponents) -> View {
        self.parts.push((
            format!("ViewContents/overrides/{entity}/visualizers"),
            archetype.as_serialized_batches(),
        ));
        self
    }

    fn contents(mut self, entities: &[&str]) -> View {
        self.contents = entities.iter().map(|e| format!("/{e}")).collect();
        self
    }

    /// A view property, under the archetype's own name (where the viewer looks for it).
    fn property<A: Archetype + AsComponents>(mut self, archetype: &A) -> View {
        self.parts.push((
            A::name().short_name().to_string(),
            archetype.as_serialized_batches(),
        ));
        self
    }
}

fn container(kind: ContainerKind, children: Vec<Node>, shares: &[f32]) -> Node {
    Node::Container {
        kind,
        children,
        shares: shares.to_vec(),
    }
}

/// The `k`-th id of a layout as a UUID (version 4 bits set, so the viewer parses it).
fn uuid_bytes(k: usize) -> [u8; 16] {
    let mut b = [0u8; 16];
    b[8..].copy_from_slice(&(k as u64).to_be_bytes());
    b[6] = 0x40;
    b[8] |= 0x80;
    b
}

fn uuid_string(b: &[u8; 16]) -> String {
    let h: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    )
}

/// Where the 3-D view starts: looking at the cannon and the nearer half of the target square
/// from behind and above, Z up.
pub(super) fn eye(world: &World) -> ([f32; 3], [f32; 3]) {
    let [cx, cy, cz] = world.ball_start_in_world();
    let (x, y) = (world.targets.x_m, world.targets.y_m);
    let (sx, sy) = (0.5 * (x.min + x.max), 0.5 * (y.min + y.max));
    let half_diagonal = 0.5 * (x.max - x.min).hypot(y.max - y.min);
    let reach = (sx - cx).hypot(sy - cy).max(half_diagonal);
    let look = [0.5 * (cx + sx), 0.5 * (cy + sy), cz + 0.05 * reach];
    let d = 0.75 * reach;
    let position = [look[0] - 0.45 * d, look[1] - 0.7 * d, look[2] + 0.55 * d];
    (position.map(|v| v as f32), look.map(|v| v as f32))
}

/// A posterior panel's visible bounds, in image pixels (x right, y down), with room for the axes,
/// the title and the colour bar drawn around the image.
pub(super) fn posterior_bounds(grid: &super::PosteriorGrid) -> Range2D {
    let (w, h) = (grid.width as f64, grid.height as f64);
    Range2D {
        x_range: Range1D([-0.2 * w, 1.3 * w]),
        y_range: Range1D([-0.3 * h, 1.25 * h]),
    }
}

/// The default layout: the 3-D scene over the learning curves and the run's notes on the left;
/// on the right one panel per learner surface when posterior images are taken (none otherwise);
/// the time panel folded to its controls, following the latest episode; the blueprint and
/// selection panels folded away (the viewer's menu opens them).
pub(super) fn default_layout(
    world: &World,
    surfaces: &[SurfaceSpec],
    options: &super::RecordOptions,
) -> Node {
    let (position, look) = eye(world);
    let scene = View::new("3D", "scene", paths::WORLD)
        .property(
            &EyeControls3D::new()
                .with_kind(Eye3DKind::Orbital)
                .with_position(position)
                .with_look_target(look)
                .with_eye_up([0.0f32, 0.0, 1.0]),
        )
        // The ground is not picked by the pointer: hovering shows the shots and targets on it.
        .entity_override(
            paths::TERRAIN,
            &EntityBehavior::new().with_interactive(false),
        );
    let reward = View::new("TimeSeries", "grid reward vs oracle", "curves")
        .contents(&[paths::GRID_REWARD, paths::ORACLE_REWARD])
        .property(&PlotLegend::new().with_corner(Corner2D::RightBottom));
    let regret = View::new("TimeSeries", "mean regret", "curves")
        .contents(&[paths::REGRET])
        .property(&PlotLegend::new().with_visible(false));
    let notes = container(
        ContainerKind::Tabs,
        vec![
            Node::View(View::new("TextDocument", "run", paths::INFO)),
            Node::View(View::new("TextLog", "log", paths::LOG)),
            Node::View(
                View::new("TimeSeries", "training reward", "curves")
                    .contents(&[paths::TRAINING_REWARD])
                    .property(&PlotLegend::new().with_visible(false)),
            ),
        ],
        &[],
    );
    let left = container(
        ContainerKind::Vertical,
        vec![
            Node::View(scene),
            container(
                ContainerKind::Horizontal,
                vec![Node::View(reward), Node::View(regret), notes],
                &[1.0, 1.0, 1.0],
            ),
        ],
        &[2.6, 1.5],
    );
    if options.posterior_every == 0 || surfaces.is_empty() {
        return container(ContainerKind::Horizontal, vec![left], &[]);
    }
    let bounds = posterior_bounds(&options.grid);
    let panels = surfaces
        .iter()
        .map(|s| {
            Node::View(
                View::new("2D", s.title, format!("{}/{}", paths::POSTERIOR, s.name))
                    .property(&VisualBounds2D::new(bounds)),
            )
        })
        .collect();
    container(
        ContainerKind::Horizontal,
        vec![left, container(ContainerKind::Vertical, panels, &[])],
        &[1.9, 1.0],
    )
}

/// Logs `node` and its children into the blueprint stream `bp`; returns its blueprint path.
fn log_node(
    bp: &RecordingStream,
    node: &Node,
    next: &mut usize,
) -> re_sdk::RecordingStreamResult<String> {
    let id = uuid_bytes(*next);
    *next += 1;
    match node {
        Node::View(v) => {
            let path = format!("view/{}", uuid_string(&id));
            let queries: Vec<String> = if v.contents.is_empty() {
                vec!["$origin/**".into()]
            } else {
                v.contents.clone()
            };
            bp.log(
                format!("{path}/ViewContents"),
                &ViewContents::new(queries.into_iter().map(|q| QueryExpression(q.into()))),
            )?;
            bp.log(
                path.as_str(),
                &ViewBlueprint::new(ViewClass(v.class.into()))
                    .with_display_name(Name(v.title.clone().into()))
                    .with_space_origin(v.origin.clone())
                    .with_visible(Visible(true.into())),
            )?;
            for (part, batches) in &v.parts {
                bp.log_serialized_batches(
                    format!("{path}/{part}"),
                    false,
                    batches.iter().cloned(),
                )?;
            }
            Ok(path)
        }
        Node::Container {
            kind,
            children,
            shares,
        } => {
            let path = format!("container/{}", uuid_string(&id));
            let mut child_paths = Vec::with_capacity(children.len());
            for c in children {
                child_paths.push(IncludedContent(log_node(bp, c, next)?.into()));
            }
            let mut arch = ContainerBlueprint::new(*kind).with_contents(child_paths);
            if !shares.is_empty() {
                let s = shares.iter().map(|&s| Float32(s));
                arch = match kind {
                    ContainerKind::Vertical => arch.with_row_shares(s.map(RowShare)),
                    _ => arch.with_col_shares(s.map(ColumnShare)),
                };
            }
            bp.log(path.as_str(), &arch)?;
            Ok(path)
        }
    }
}

/// The layout `root` as blueprint messages for the application `app_id`, with the panels set.
fn messages(
    app_id: &'static str,
    name: &str,
    root: &Node,
) -> re_sdk::RecordingStreamResult<Vec<LogMsg>> {
    let (bp, storage) = re_sdk::RecordingStreamBuilder::new(app_id)
        .recording_id(format!("{name}-layout"))
        .blueprint()
        .memory()?;
    bp.set_time_sequence("blueprint", 0);
    let mut next = 0;
    log_node(&bp, root, &mut next)?;
    bp.log(
        "viewport",
        &ViewportBlueprint::new()
            .with_root_container(RootContainer(re_sdk_types::datatypes::Uuid {
                bytes: uuid_bytes(0),
            }))
            .with_auto_layout(false)
            .with_auto_views(false),
    )?;
    bp.log(
        "blueprint_panel",
        &PanelBlueprint::new().with_state(PanelState::Collapsed),
    )?;
    bp.log(
        "selection_panel",
        &PanelBlueprint::new().with_state(PanelState::Collapsed),
    )?;
    bp.log(
        "time_panel",
        &TimePanelBlueprint::new()
            .with_state(PanelState::Collapsed)
            .with_timeline(TimelineName::from("episode"))
            .with_play_state(PlayState::Following),
    )?;
    Ok(storage.take())
}

/// Sends `root` to `rec` as the application's default layout (a layout the user changed and the
/// viewer kept stays active until reset).
pub(super) fn send(
    rec: &RecordingStream,
    name: &str,
    root: &Node,
) -> re_sdk::RecordingStreamResult<()> {
    let msgs = messages("fcps", name, root)?;
    let Some(LogMsg::SetStoreInfo(info)) = msgs.first() else {
        return Ok(());
    };
    let cmd = BlueprintActivationCommand {
        blueprint_id: info.info.store_id.clone(),
        make_active: false,
        make_default: true,
    };
    rec.send_blueprint(msgs, cmd);
    Ok(())
}

#[cfg(test)]
mod tests {
    /// The scene starts near the cannon and looking past it: the cannon lies within 20° of the
    /// line of sight, nearer the eye than the target square is wide, and the eye is above it.
    #[test]
    fn the_eye_looks_at_the_cannon_from_above() {
        for seed in [1, 3] {
            let w = crate::world::World::load("random", seed).expect("loads");
            let (eye, look) = super::eye(&w);
            let c = w.ball_start_in_world().map(|v| v as f32);
            let sight: Vec<f32> = (0..3).map(|k| look[k] - eye[k]).collect();
            let to_cannon: Vec<f32> = (0..3).map(|k| c[k] - eye[k]).collect();
            let norm = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt();
            let cos = sight
                .iter()
                .zip(&to_cannon)
                .map(|(a, b)| a * b)
                .sum::<f32>()
                / (norm(&sight) * norm(&to_cannon));
            assert!(cos > 20f32.to_radians().cos(), "seed {seed}: {cos}");
            let width = (w.targets.x_m.max - w.targets.x_m.min) as f32;
            assert!(
                norm(&to_cannon) < width,
                "seed {seed}: {}",
                norm(&to_cannon)
            );
            assert!(eye[2] > c[2] + 1.0, "seed {seed}: {eye:?}");
        }
    }

    #[test]
    fn ids_are_uuids() {
        let s = super::uuid_string(&super::uuid_bytes(5));
        assert_eq!(s, "00000000-0000-4000-8000-000000000005");
    }
}
