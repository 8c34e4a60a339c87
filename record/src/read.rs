//! Reading a recording back (for `tamp render` and tests): the scene per tick, the layout,
//! the search trees. Tolerates files cut short by a killed process: everything up to the
//! last complete chunk is read and `truncated` says what stopped the scan.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::Value;

use super::TreeRecord;
use super::topics;

/// An error reading a recording.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not an MCAP file ({detail})")]
    NotMcap { path: PathBuf, detail: String },
    #[error("{path}: not a tamp recording: {detail}")]
    NotTamp { path: PathBuf, detail: String },
}

/// The road geometry a recording was made in (`/world/layout`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
pub struct LayoutInfo {
    pub dt: f32,
    pub lane_width: f32,
    pub box_x: [f32; 2],
    pub box_y: [f32; 2],
    pub section: [[f32; 2]; 2],
    pub surface_lat: [[f32; 2]; 2],
    pub stop_region: [[f32; 2]; 2],
    pub vehicle_length: f32,
    pub vehicle_width: f32,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub rules: Vec<String>,
}

/// One vehicle of one tick (`/vehicles`).
#[derive(Clone, Debug, PartialEq)]
pub struct VehicleFrame {
    pub slot: usize,
    /// "ego", "traffic" or "parked".
    pub kind: String,
    /// Footprint centre, m, heading, rad, and speed, m/s.
    pub cx: f32,
    pub cy: f32,
    pub theta: f32,
    pub v: f32,
}

/// The vehicles (and the ego's planned path) of one tick.
#[derive(Clone, Debug, PartialEq)]
pub struct TickFrame {
    pub time_ns: u64,
    pub vehicles: Vec<VehicleFrame>,
    pub planned_path: Option<Vec<(f32, f32)>>,
}

/// A recording read back.
#[derive(Clone, Debug)]
pub struct Recording {
    pub path: PathBuf,
    pub layout: LayoutInfo,
    pub info: BTreeMap<String, String>,
    /// `/vehicles`, in log-time order.
    pub frames: Vec<TickFrame>,
    /// `/ego/state` messages as JSON, in log-time order.
    pub ego: Vec<Value>,
    /// `/plan/tree`: (time_s, tree) per planning step, in step order.
    pub trees: Vec<(f64, TreeRecord)>,
    /// Messages per topic.
    pub counts: BTreeMap<String, usize>,
    /// Why the scan stopped early (a file cut short), if it did.
    pub truncated: Option<String>,
}

fn f(v: &Value) -> f32 {
    v.as_f64().unwrap_or(0.0) as f32
}

fn parse_vehicles(msg: &Value) -> Vec<VehicleFrame> {
    msg["vehicles"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|v| VehicleFrame {
            slot: v["slot"].as_u64().unwrap_or(0) as usize,
            kind: v["kind"].as_str().unwrap_or("traffic").to_string(),
            cx: f(&v["cx"]),
            cy: f(&v["cy"]),
            theta: f(&v["theta"]),
            v: f(&v["v"]),
        })
        .collect()
}

fn parse_path(msg: &Value) -> Option<Vec<(f32, f32)>> {
    let line = msg["entities"].get(0)?["lines"].get(0)?;
    Some(
        line["points"]
            .as_array()?
            .iter()
            .map(|p| (f(&p["x"]), f(&p["y"])))
            .collect(),
    )
}

impl Recording {
    /// Reads every message of a recording.
    pub fn open(path: impl AsRef<Path>) -> Result<Recording, ReadError> {
        let path = path.as_ref().to_path_buf();
        let bytes = std::fs::read(&path).map_err(|source| ReadError::Io {
            path: path.clone(),
            source,
        })?;
        if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
            return Err(ReadError::NotMcap {
                path,
                detail: "no MCAP magic at the start".into(),
            });
        }
        // Chunk CRCs first (the reader checks a chunk's CRC only after yielding its
        // messages): a damaged chunk is an error, not frames of garbage.
        let options = mcap::read::Options::IgnoreEndMagic | mcap::read::Options::ValidateChunkCrcs;
        if let Ok(all) = mcap::MessageStream::new_with_options(&bytes, options) {
            for m in all {
                match m {
                    Err(e @ mcap::McapError::BadChunkCrc { .. }) => {
                        return Err(ReadError::NotMcap {
                            path,
                            detail: format!("a damaged chunk ({e})"),
                        });
                    }
                    Err(_) => break,
                    Ok(_) => {}
                }
            }
        }
        let stream =
            mcap::MessageStream::new_with_options(&bytes, options).map_err(|e| ReadError::NotMcap {
                path: path.clone(),
                detail: e.to_string(),
            })?;
        let mut layout = None;
        let mut info = BTreeMap::new();
        let mut frames = Vec::new();
        let mut paths: BTreeMap<u64, Option<Vec<(f32, f32)>>> = BTreeMap::new();
        let mut ego = Vec::new();
        let mut trees = Vec::new();
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let mut truncated = None;
        for m in stream {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    truncated = Some(e.to_string());
                    break;
                }
            };
            let topic = m.channel.topic.as_str();
            *counts.entry(topic.to_string()).or_default() += 1;
            let wanted = [
                topics::LAYOUT,
                topics::INFO,
                topics::VEHICLE_STATES,
                topics::PLANNED_PATH,
                topics::EGO,
                topics::TREE,
            ];
            if !wanted.contains(&topic) {
                continue;
            }
            let v: Value = serde_json::from_slice(&m.data).map_err(|e| ReadError::NotTamp {
                path: path.clone(),
                detail: format!("message on {topic} at {} ns is not JSON: {e}", m.log_time),
            })?;
            match topic {
                topics::LAYOUT => {
                    layout =
                        Some(
                            serde_json::from_value::<LayoutInfo>(v).map_err(|e| ReadError::NotTamp {
                                path: path.clone(),
                                detail: format!("bad {} message: {e}", topics::LAYOUT),
                            })?,
                        )
                }
                topics::INFO => {
                    if let Some(o) = v.as_object() {
                        for (k, val) in o {
                            info.insert(k.clone(), val.as_str().unwrap_or_default().to_string());
                        }
                    }
                }
                topics::VEHICLE_STATES => frames.push(TickFrame {
                    time_ns: m.log_time,
                    vehicles: parse_vehicles(&v),
                    planned_path: None,
                }),
                topics::PLANNED_PATH => {
                    paths.insert(m.log_time, parse_path(&v));
                }
                topics::EGO => ego.push(v),
                topics::TREE => {
                    let time_s = v["time_s"].as_f64().unwrap_or(0.0);
                    let tree = parse_tree(&v).ok_or_else(|| ReadError::NotTamp {
                        path: path.clone(),
                        detail: format!("bad {} message at {} ns", topics::TREE, m.log_time),
                    })?;
                    trees.push((time_s, tree));
                }
                _ => {}
            }
        }
        let Some(layout) = layout else {
            return Err(ReadError::NotTamp {
                path,
                detail: match truncated {
                    Some(t) => format!("no {} message before the file breaks off ({t})", topics::LAYOUT),
                    None => format!("no {} message", topics::LAYOUT),
                },
            });
        };
        frames.sort_by_key(|f| f.time_ns);
        ego.sort_by(|a, b| {
            a["tick"]
                .as_u64()
                .unwrap_or(0)
                .cmp(&b["tick"].as_u64().unwrap_or(0))
        });
        for fr in &mut frames {
            if let Some(p) = paths.get(&fr.time_ns) {
                fr.planned_path = p.clone();
            }
        }
        Ok(Recording {
            path,
            layout,
            info,
            frames,
            ego,
            trees,
            counts,
            truncated,
        })
    }
}

fn parse_tree(v: &Value) -> Option<TreeRecord> {
    let mut nodes = Vec::new();
    for n in v["nodes"].as_array()? {
        nodes.push(super::TreeNode {
            parent: n["parent"].as_u64().map(|p| p as usize),
            option: n["option"].as_str()?.to_string(),
            visits: n["visits"].as_u64()? as u32,
            value: n["value"].as_f64().map_or(f32::NAN, |x| x as f32),
            terminal: n["terminal"].as_str().map(str::to_string),
        });
    }
    let chosen_path = v["chosen_path"]
        .as_array()?
        .iter()
        .filter_map(|x| x.as_u64().map(|x| x as usize))
        .collect();
    Some(TreeRecord { nodes, chosen_path })
}
