//! Graph files (`drape run --config GRAPH.toml`, `graph = "GRAPH.toml"` in a job file, `drape graph
//! check GRAPH.toml`): the drape graph's stages in order, their workers and parameters, and the sinks'
//! settings, in a file. `samples/graphs/drape.toml` is the graph `drape run` builds from its flags.
//!
//! ```toml
//! version = 1
//! capacity = 4                  # frames each edge holds
//!
//! [[stages]]
//! kind = "pose"                 # the body posed and the garment's transforms (first)
//! workers = 2
//!
//! [[stages]]
//! kind = "network"              # encode + one stage per pyramid level (model mode only)
//! workers = 2                   # the encode stage's; each level runs one worker
//! # levels = 2                  # only the first N levels; upscale = "fill"
//!
//! [[stages]]
//! kind = "skin"                 # the garment skinned to the posed body
//!
//! [[stages]]                    # any number of these after skin, in any order with post
//! kind = "process"              # an external program (crate::plugin's protocol)
//! name = "smooth"
//! command = ["python3", "smooth.py", "--strength", "0.5"]   # run in this file's folder
//! workers = 1
//! timeout_s = 30
//!
//! [[stages]]
//! kind = "post"                 # inside counts, push-out, normals (once, after skin)
//! workers = 2
//! push_out_mm = 4.0             # or push_out = false
//!
//! [sinks]
//! preview_frames = 8            # clip_frames = 250
//! ```

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::config::{DrapeSettings, RunConfig, Upscale};
use crate::custom::CustomStage;
use crate::plugin::ProcessSpec;

pub const GRAPH_VERSION: u32 = 1;

/// What runs after the skin stage, in order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AfterSkin {
    /// The built-in post-processing (push-out, normals).
    Post,
    /// An external-process stage.
    Process(ProcessSpec),
    /// A stage of a Rust program's own ([`crate::custom`]); never in a graph file.
    #[serde(skip_deserializing)]
    Custom(CustomStage),
}

impl AfterSkin {
    /// The stage's name in the graph.
    pub fn name(&self) -> &str {
        match self {
            AfterSkin::Post => "post",
            AfterSkin::Process(p) => &p.name,
            AfterSkin::Custom(c) => &c.name,
        }
    }
}

/// The default: post-processing only.
pub fn default_after_skin() -> Vec<AfterSkin> {
    vec![AfterSkin::Post]
}

/// Workers and capacities (not in the fingerprint: they change the speed, not the bytes).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GraphShape {
    pub capacity: usize,
    pub pose_workers: usize,
    pub encode_workers: usize,
    pub post_workers: usize,
}

impl Default for GraphShape {
    fn default() -> Self {
        GraphShape {
            capacity: 4,
            pose_workers: 2,
            encode_workers: 2,
            post_workers: 2,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSyntax {
    version: u32,
    #[serde(default = "four")]
    capacity: usize,
    stages: Vec<StageEntry>,
    #[serde(default)]
    sinks: SinksEntry,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum StageEntry {
    Pose {
        #[serde(default = "two")]
        workers: usize,
    },
    Network {
        #[serde(default = "two")]
        workers: usize,
        #[serde(default)]
        levels: Option<usize>,
        #[serde(default)]
        upscale: Upscale,
    },
    Skin {},
    Post {
        #[serde(default = "two")]
        workers: usize,
        #[serde(default = "yes")]
        push_out: bool,
        #[serde(default = "push_mm")]
        push_out_mm: f32,
    },
    Process {
        name: String,
        command: Vec<String>,
        #[serde(default = "one")]
        workers: usize,
        #[serde(default = "thirty")]
        timeout_s: f64,
    },
}

impl StageEntry {
    fn kind(&self) -> &'static str {
        match self {
            StageEntry::Pose { .. } => "pose",
            StageEntry::Network { .. } => "network",
            StageEntry::Skin {} => "skin",
            StageEntry::Post { .. } => "post",
            StageEntry::Process { .. } => "process",
        }
    }
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SinksEntry {
    #[serde(default)]
    clip_frames: Option<usize>,
    #[serde(default)]
    preview_frames: Option<usize>,
}

fn four() -> usize {
    4
}
fn two() -> usize {
    2
}
fn one() -> usize {
    1
}
fn yes() -> bool {
    true
}
fn push_mm() -> f32 {
    4.0
}
fn thirty() -> f64 {
    30.0
}

/// A graph file, read and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphFile {
    pub path: PathBuf,
    pub shape: GraphShape,
    /// Whether the file has a network stage (without one, it drapes the baseline).
    pub network: bool,
    pub levels: Option<usize>,
    pub upscale: Upscale,
    pub push_out: bool,
    pub push_out_mm: f32,
    pub clip_frames: Option<usize>,
    pub preview_frames: usize,
    pub after_skin: Vec<AfterSkin>,
}

/// Why a graph file cannot build a graph; names the file, the stage and the field.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct GraphFileError {
    pub path: PathBuf,
    pub message: String,
}

const BUILT_IN: [&str; 6] = ["read", "pose", "encode", "skin", "post", "metrics"];

impl GraphFile {
    pub fn read(path: &Path) -> Result<GraphFile, GraphFileError> {
        let fail = |message: String| GraphFileError {
            path: path.into(),
            message,
        };
        let text = drape_formats::limits::read_text_limited(path, "graph file", drape_formats::limits::SETTINGS_BYTES)
            .map_err(|e| fail(format!("cannot read: {e}")))?;
        let f: FileSyntax = toml::from_str(&text).map_err(|e| fail(e.to_string()))?;
        if f.version != GRAPH_VERSION {
            return Err(fail(format!(
                "version {}: this drape reads graph files of version {GRAPH_VERSION}",
                f.version
            )));
        }
        if f.capacity == 0 || f.capacity > 1024 {
            return Err(fail(format!("capacity {} is not in 1..=1024 frames", f.capacity)));
        }
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
            .to_path_buf();
        let dir = std::path::absolute(&dir).unwrap_or(dir);
        let mut g = GraphFile {
            path: path.into(),
            shape: GraphShape {
                capacity: f.capacity,
                ..GraphShape::default()
            },
            network: false,
            levels: None,
            upscale: Upscale::Learned,
            push_out: true,
            push_out_mm: 4.0,
            clip_frames: f.sinks.clip_frames,
            preview_frames: f.sinks.preview_frames.unwrap_or(8),
            after_skin: Vec::new(),
        };
        let workers = |stage: &str, w: usize| {
            if (1..=64).contains(&w) {
                Ok(w)
            } else {
                Err(fail(format!("stage {stage}: workers {w} is not in 1..=64")))
            }
        };
        // The built-in stages in their order: pose, then network (optional), then skin; after skin,
        // post once and any process stages.
        let mut at = 0; // 0: expecting pose, 1: network or skin, 2: after skin
        let mut names: Vec<String> = Vec::new();
        for (i, s) in f.stages.into_iter().enumerate() {
            let kind = s.kind();
            let misplaced = |want: &str| fail(format!("stages[{i}] (kind = \"{kind}\"): {want}"));
            match s {
                StageEntry::Pose { workers: w } if at == 0 => {
                    g.shape.pose_workers = workers("pose", w)?;
                    at = 1;
                }
                StageEntry::Pose { .. } => return Err(misplaced("pose is the first stage, once")),
                _ if at == 0 => return Err(misplaced("the first stage is pose")),
                StageEntry::Network {
                    workers: w,
                    levels,
                    upscale,
                } if at == 1 && !g.network => {
                    g.shape.encode_workers = workers("network", w)?;
                    g.network = true;
                    g.levels = levels;
                    g.upscale = upscale;
                }
                StageEntry::Network { .. } => {
                    return Err(misplaced("network comes once, between pose and skin"));
                }
                StageEntry::Skin {} if at == 1 => at = 2,
                StageEntry::Skin {} => return Err(misplaced("skin comes once, after pose and network")),
                _ if at == 1 => return Err(misplaced("skin comes before post and process stages")),
                StageEntry::Post {
                    workers: w,
                    push_out,
                    push_out_mm,
                } => {
                    if g.after_skin.contains(&AfterSkin::Post) {
                        return Err(misplaced("post comes once"));
                    }
                    g.shape.post_workers = workers("post", w)?;
                    g.push_out = push_out;
                    g.push_out_mm = push_out_mm;
                    g.after_skin.push(AfterSkin::Post);
                }
                StageEntry::Process {
                    name,
                    command,
                    workers,
                    timeout_s,
                } => {
                    if BUILT_IN.contains(&name.as_str()) || name.starts_with("level") || names.contains(&name) {
                        return Err(misplaced(&format!(
                            "the name `{name}` is taken (a built-in stage or another process)"
                        )));
                    }
                    drape_formats::names::check_file_name("stage name", &name)
                        .map_err(|e| misplaced(&e.to_string()))?;
                    let spec = ProcessSpec {
                        name: name.clone(),
                        command,
                        workers,
                        timeout_s,
                        dir: dir.clone(),
                    };
                    spec.validate().map_err(|e| misplaced(&format!("`{name}`: {e}")))?;
                    names.push(name);
                    g.after_skin.push(AfterSkin::Process(spec));
                }
            }
        }
        if at < 2 {
            return Err(fail("the stages need pose and skin (and post after skin)".into()));
        }
        if !g.after_skin.contains(&AfterSkin::Post) {
            return Err(fail(
                "no post stage: add [[stages]] kind = \"post\" after skin (push_out = false turns the push-out off)"
                    .into(),
            ));
        }
        // The settings' own bounds, named by the file.
        g.apply(&mut RunConfig::default_for_check())
            .map_err(|e| fail(format!("{}: {}", e.field, e.message)))?;
        Ok(g)
    }

    /// This graph's settings in `config` (its stage parameters replace the flags' or job's; a
    /// graph without a network stage drapes the baseline), then checked.
    pub fn apply(&self, config: &mut RunConfig) -> Result<(), crate::config::ConfigError> {
        let d = &mut config.drape;
        if !self.network {
            if d.model.is_some() {
                return Err(crate::config::ConfigError::new(
                    "model",
                    format!(
                        "the graph {} has no network stage, so it drapes the baseline",
                        self.path.display()
                    ),
                ));
            }
            d.baseline = true;
        }
        d.levels = self.levels;
        d.upscale = self.upscale;
        d.push_out = self.push_out;
        d.push_out_mm = self.push_out_mm;
        d.clip_frames = self.clip_frames;
        d.preview_frames = self.preview_frames;
        d.after_skin = self.after_skin.clone();
        config.graph = self.shape.clone();
        config.drape.validate()
    }

    /// The graph as `drape graph check` prints it: one line per stage.
    pub fn describe(&self) -> String {
        let s = &self.shape;
        let mut out = format!(
            "graph {} (version {GRAPH_VERSION}), every edge {} frames\n",
            self.path.display(),
            s.capacity
        );
        let mut line = |name: &str, what: String| out.push_str(&format!("  {name:<10} {what}\n"));
        line(
            "read",
            "source: motions and garments, one sequence after another".into(),
        );
        line("pose", format!("{} workers", s.pose_workers));
        if self.network {
            let levels = self.levels.map_or("every level of the model".to_string(), |n| {
                format!("the first {n} levels")
            });
            line(
                "encode",
                format!(
                    "{} workers (model mode; the condition images and code)",
                    s.encode_workers
                ),
            );
            line(
                "level0..",
                format!(
                    "1 worker each, {levels}, {} upscaling (model mode)",
                    match self.upscale {
                        Upscale::Learned => "learned",
                        Upscale::Fill => "push-pull fill",
                    }
                ),
            );
        } else {
            line(
                "(network)",
                "none: the garment is the skinned template (the baseline)".into(),
            );
        }
        line("skin", "1 worker".into());
        for a in &self.after_skin {
            match a {
                AfterSkin::Post => line(
                    "post",
                    format!(
                        "{} workers, {}",
                        s.post_workers,
                        if self.push_out {
                            format!("push-out to {} mm", self.push_out_mm)
                        } else {
                            "no push-out".into()
                        }
                    ),
                ),
                AfterSkin::Custom(c) => line(
                    &c.name,
                    format!("a stage of the program's own, {} worker(s)", c.workers),
                ),
                AfterSkin::Process(p) => line(
                    &p.name,
                    format!(
                        "process `{}` in {}, {} worker(s), {} s timeout",
                        p.command.join(" "),
                        p.dir.display(),
                        p.workers,
                        p.timeout_s
                    ),
                ),
            }
        }
        line("metrics", "sink: collisions, strain, jitter (always)".into());
        line(
            "cache",
            format!(
                "sink, when an output is .usdc .usda .usd .glb .pc2 or .obj{}",
                self.clip_frames
                    .map_or(String::new(), |n| format!("; USD value clips of {n} frames"))
            ),
        );
        line(
            "preview",
            format!("sink, when an output is .png; {} frames a sheet", self.preview_frames),
        );
        out
    }
}

impl RunConfig {
    /// An empty config to check a graph file's settings against.
    fn default_for_check() -> RunConfig {
        RunConfig {
            sequences: Vec::new(),
            drape: DrapeSettings::default(),
            device: "cpu".into(),
            thresholds: Default::default(),
            clean_temporaries: true,
            graph: GraphShape::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<GraphFile, String> {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("g.toml");
        std::fs::write(&p, text).unwrap();
        GraphFile::read(&p).map_err(|e| e.to_string())
    }

    const GOOD: &str = r#"
version = 1
capacity = 6
[[stages]]
kind = "pose"
workers = 3
[[stages]]
kind = "network"
levels = 2
[[stages]]
kind = "skin"
[[stages]]
kind = "process"
name = "smooth"
command = ["python3", "smooth.py"]
[[stages]]
kind = "post"
push_out_mm = 2.5
[sinks]
preview_frames = 4
"#;

    #[test]
    fn a_graph_file_gives_its_stages_in_order_and_their_settings() {
        let g = read(GOOD).unwrap();
        assert_eq!(
            (g.shape.capacity, g.shape.pose_workers, g.shape.encode_workers),
            (6, 3, 2)
        );
        assert_eq!(
            (g.network, g.levels, g.push_out_mm, g.preview_frames),
            (true, Some(2), 2.5, 4)
        );
        assert!(matches!(&g.after_skin[..], [AfterSkin::Process(p), AfterSkin::Post] if p.name == "smooth"));
        let text = g.describe();
        for want in [
            "pose       3 workers",
            "the first 2 levels",
            "process `python3 smooth.py`",
            "push-out to 2.5 mm",
        ] {
            assert!(text.contains(want), "{want}: {text}");
        }
    }

    #[test]
    fn bad_graph_files_say_which_stage_and_why() {
        let bad = |from: &str, to: &str, why: &str| {
            let e = read(&GOOD.replacen(from, to, 1)).unwrap_err();
            assert!(e.contains("g.toml") && e.contains(why), "{from} -> {to}: {e}");
        };
        bad("version = 1", "version = 2", "version 2");
        bad("kind = \"pose\"\nworkers = 3", "kind = \"post\"", "first stage is pose");
        bad("kind = \"network\"\nlevels = 2", "kind = \"post\"", "skin comes before");
        bad("name = \"smooth\"", "name = \"post\"", "is taken");
        bad("name = \"smooth\"", "name = \"a/b\"", "path separator");
        bad("command = [\"python3\", \"smooth.py\"]", "command = []", "no program");
        bad(
            "kind = \"post\"\npush_out_mm = 2.5",
            "kind = \"post\"\npush_out_mm = 2e3",
            "push_out_mm",
        );
        bad(
            "kind = \"post\"\npush_out_mm = 2.5",
            "kind = \"process\"\nname = \"x\"\ncommand = [\"a\"]",
            "no post stage",
        );
        bad("workers = 3", "workers = 0", "workers 0");
        bad("kind = \"skin\"", "kind = \"skin\"\nspeed = 2", "speed");
        bad("capacity = 6", "capacity = 0", "capacity 0");
    }
}
