//! Reading a recording back with Rerun's own decoder: its chunks, and a summary of what it holds
//! (`fcps recording FILE`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

pub use re_sdk::log::Chunk;
use re_sdk::log::LogMsg;

/// A recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened.
    #[error("opening {path}: {source}")]
    Open {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The bytes are not a valid recording.
    #[error("{path} is not a readable .rrd recording: {why}")]
    Decode {
        /// The file.
        path: String,
        /// Why.
        why: String,
    },
}

/// Every data chunk of the recording in `path` (the recording's own store, not the layout's
/// blueprint), in file order.
pub fn chunks(path: &Path) -> Result<Vec<Chunk>, ReadError> {
    Ok(chunks_by_store(path)?.0)
}

/// The chunks of the recording in `path`: its data and its layout (the blueprint store), each in
/// file order.
pub fn chunks_by_store(path: &Path) -> Result<(Vec<Chunk>, Vec<Chunk>), ReadError> {
    let shown = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| ReadError::Open {
        path: shown.clone(),
        source,
    })?;
    let decode = |why: String| ReadError::Decode {
        path: shown.clone(),
        why,
    };
    let messages = re_log_encoding::DecoderApp::decode_eager(std::io::BufReader::new(file))
        .map_err(|e| decode(e.to_string()))?;
    let (mut data, mut layout) = (Vec::new(), Vec::new());
    let mut seen = 0usize;
    for msg in messages {
        seen += 1;
        if let LogMsg::ArrowMsg(store, arrow) = msg.map_err(|e| decode(e.to_string()))? {
            let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| decode(e.to_string()))?;
            if store.is_blueprint() {
                layout.push(chunk);
            } else {
                data.push(chunk);
            }
        }
    }
    if seen == 0 {
        return Err(decode("it holds no Rerun messages".into()));
    }
    Ok((data, layout))
}

/// Whether the file at `path` ends with an RRD stream footer, as a finished recording does (a
/// truncated file, or one still being written, does not; `rerun rrd verify` rejects it).
pub fn has_footer(path: &Path) -> Result<bool, ReadError> {
    use re_log_encoding::{Decodable as _, StreamFooter};
    use std::io::{Read as _, Seek as _, SeekFrom};
    let open = |source| ReadError::Open {
        path: path.display().to_string(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(open)?;
    let len = file.metadata().map_err(open)?.len();
    let n = StreamFooter::ENCODED_SIZE_BYTES as u64;
    if len < n {
        return Ok(false);
    }
    file.seek(SeekFrom::End(-(n as i64))).map_err(open)?;
    let mut tail = vec![0u8; n as usize];
    file.read_exact(&mut tail).map_err(open)?;
    Ok(StreamFooter::from_rrd_bytes(&tail).is_ok())
}

/// What a recording holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Summary {
    /// Rows per entity path (static rows included).
    pub rows: BTreeMap<String, usize>,
    /// The distinct `episode` values each entity was logged at.
    pub episodes: BTreeMap<String, BTreeSet<i64>>,
}

/// Summarises chunks.
pub fn summarise(chunks: &[Chunk]) -> Summary {
    let mut s = Summary::default();
    let episode = re_sdk::TimelineName::from("episode");
    for c in chunks {
        let path = c.entity_path().to_string();
        let path = path.strip_prefix('/').unwrap_or(&path).to_string();
        *s.rows.entry(path.clone()).or_default() += c.num_rows();
        if let Some(col) = c.timelines().get(&episode) {
            s.episodes.entry(path).or_default().extend(col.times_raw());
        }
    }
    s
}

/// The first value of `component` in chunk `c`, as `text` renders it (empty if it has none).
fn first_text<C: re_sdk::Component>(
    c: &Chunk,
    component: re_sdk::ComponentIdentifier,
    text: impl Fn(&C) -> String,
) -> String {
    c.iter_component::<C>(component)
        .find_map(|b| b.iter().next().map(&text))
        .unwrap_or_default()
}

/// One view of a recording's layout, as the viewer will open it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct LayoutView {
    /// The view's class (`3D`, `2D`, `TimeSeries`, `TextDocument`, `TextLog`).
    pub class: String,
    /// Its title.
    pub title: String,
    /// Its origin entity.
    pub origin: String,
    /// The view properties it sets (archetype names: `EyeControls3D`, `PlotLegend`, …).
    pub properties: BTreeSet<String>,
}

/// The views of a recording's layout (its blueprint chunks), in the order of their ids (for a
/// layout fcps wrote: the tree's, depth first).
pub fn layout_views(layout: &[Chunk]) -> Vec<LayoutView> {
    use re_sdk_types::blueprint::archetypes::ViewBlueprint;
    use re_sdk_types::blueprint::components::{ViewClass, ViewOrigin};
    use re_sdk_types::components::Name;
    let mut views: Vec<(String, LayoutView)> = Vec::new();
    let mut properties: Vec<(String, String)> = Vec::new();
    for c in layout {
        let path = c.entity_path().to_string();
        let parts: Vec<&str> = path.trim_start_matches('/').split('/').collect();
        match parts.as_slice() {
            ["view", id] => {
                let class = first_text(
                    c,
                    ViewBlueprint::descriptor_class_identifier().component,
                    |v: &ViewClass| v.0.to_string(),
                );
                let title = first_text(
                    c,
                    ViewBlueprint::descriptor_display_name().component,
                    |v: &Name| v.0.to_string(),
                );
                let origin = first_text(
                    c,
                    ViewBlueprint::descriptor_space_origin().component,
                    |v: &ViewOrigin| v.0.to_string(),
                );
                views.push((
                    id.to_string(),
                    LayoutView {
                        class,
                        title,
                        origin: origin.trim_start_matches('/').to_string(),
                        properties: BTreeSet::new(),
                    },
                ));
            }
            ["view", id, property] if *property != "ViewContents" => {
                properties.push((id.to_string(), property.to_string()));
            }
            _ => {}
        }
    }
    for (id, p) in properties {
        if let Some((_, v)) = views.iter_mut().find(|(i, _)| *i == id) {
            v.properties.insert(p);
        }
    }
    // fcps writes its layout's ids in tree order (depth first), so sorted ids are that order.
    views.sort_by(|a, b| a.0.cmp(&b.0));
    views.into_iter().map(|(_, v)| v).collect()
}
