//! External-process stages (`kind = "process"` in a graph file): a user's program, in any language,
//! runs as a stage of the drape graph on the posed garment. Each worker of the stage is one process;
//! frames go over its stdin and come back over its stdout in the protocol below.
//!
//! # Protocol `drape-plugin`, version 1
//!
//! Every message is a little-endian `u32` byte length, a UTF-8 JSON header of that length, then the
//! arrays the header lists under `"arrays"` (`[{"name", "dtype": "f32"|"u32", "shape": [..]}]`), each
//! little-endian in C order, one after the other. drape sends:
//!
//! 1. `{"type": "hello", "protocol": "drape-plugin", "version": 1, "stage", "worker", "workers"}`; the
//!    plugin answers `{"type": "hello", "version": 1}`.
//! 2. Before a worker's first frame of each sequence, `{"type": "sequence", "id", "name", "fps",
//!    "garment", "arrays": [faces u32 [F, 3], rest f32 [N, 3]]}` (the garment's triangles and its rest
//!    vertices, metres); no answer.
//! 3. Per frame, `{"type": "frame", "sequence", "frame", "time", "arrays": [garment f32 [N, 3],
//!    normals f32 [N, 3], body f32 [V, 3]]}` (world space, metres, Y up; `frame` the motion's frame
//!    number, `time` in seconds); the plugin answers `{"type": "frame", "frame", "arrays": [garment
//!    f32 [N, 3]]}` with the new garment points (normals are recomputed from them).
//!
//! At the end drape closes stdin and the plugin exits with status 0. Frames reach a stage's workers
//! in any order (each carries its sequence and frame); a stage of one worker sees each sequence's
//! frames from one process. A plugin that crashes, exits, hangs past the timeout, answers another
//! frame, a wrong shape or non-finite points stops the graph with an error naming the stage, the
//! frame and the end of the plugin's stderr; the sinks then leave no output of an unfinished
//! sequence. `samples/plugins/drape_plugin.py` implements the protocol for Python.

use std::collections::VecDeque;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, bounded};
use drape_body::garment::mesh::vertex_normals;
use drape_pipeline::{CancelToken, FrameMeta, StageError, Transform};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::frame::DrapedFrame;

pub const PROTOCOL: &str = "drape-plugin";
pub const VERSION: u32 = 1;
/// The most of a plugin's stderr an error quotes (its end).
const STDERR_TAIL: usize = 2000;
/// A header longer than this is not a header (a plugin printing text to stdout, say).
const MAX_HEADER: u32 = 1 << 20;

/// A process stage as a graph file gives it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// Names the stage in the graph, messages and the progress table.
    pub name: String,
    /// The program and its arguments (run in `dir`).
    pub command: Vec<String>,
    /// Processes (one per worker).
    #[serde(default = "one")]
    pub workers: usize,
    /// Seconds to wait for each answer (and for the exit at the end).
    #[serde(default = "thirty")]
    pub timeout_s: f64,
    /// The folder the program runs in: the graph file's (set when the file is read).
    #[serde(skip)]
    pub dir: PathBuf,
}

fn one() -> usize {
    1
}
fn thirty() -> f64 {
    30.0
}

impl ProcessSpec {
    pub fn validate(&self) -> Result<(), PluginError> {
        if self.command.is_empty() || self.command[0].is_empty() {
            return Err(PluginError::NoProgram);
        }
        if self.workers == 0 || self.workers > 64 {
            return Err(PluginError::Workers(self.workers));
        }
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0 && self.timeout_s <= 3600.0) {
            return Err(PluginError::Timeout(self.timeout_s));
        }
        Ok(())
    }

    fn timeout(&self) -> Duration {
        Duration::from_secs_f64(self.timeout_s)
    }

    fn program(&self) -> String {
        self.command.join(" ")
    }
}

/// What went wrong with a plugin: how it was given, started, talked or ended. The stage adds its
/// name, worker, frame and the plugin's stderr (`ProcessStage::fail`).
#[derive(Debug, thiserror::Error)]
pub enum PluginError {
    #[error("`command` names no program")]
    NoProgram,
    #[error("workers {0} is not in 1..=64")]
    Workers(usize),
    #[error("timeout_s {0} is not in (0, 3600] seconds")]
    Timeout(f64),
    #[error("cannot start `{program}` in {}: {source}", dir.display())]
    Start {
        program: String,
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("reading its stdout: {0}")]
    Read(#[source] std::io::Error),
    #[error("a header of {len} bytes (the first bytes were {first:?}: text printed to stdout? print to stderr)")]
    HeaderTooLong { len: u32, first: String },
    #[error("a header cut short: {0}")]
    HeaderCut(#[source] std::io::Error),
    #[error("a header that is not JSON: {0}")]
    HeaderJson(#[source] serde_json::Error),
    #[error("array shape: {0}")]
    ArrayShape(#[source] serde_json::Error),
    #[error("array dtype {0}: expected \"f32\" or \"u32\"")]
    ArrayDtype(String),
    #[error("an array too large for a frame")]
    ArrayTooLarge,
    #[error("arrays cut short ({bytes} bytes announced): {source}")]
    ArraysCut {
        bytes: usize,
        #[source]
        source: std::io::Error,
    },
    #[error("closed its stdout")]
    ClosedStdout,
    #[error("its stdin is closed")]
    StdinClosed,
    #[error("writing to its stdin: {source} ({status})")]
    Write {
        status: String,
        #[source]
        source: std::io::Error,
    },
    /// A read error or the end of its stdout, with whether it has exited.
    #[error("{error} ({status})")]
    Reply { error: Box<PluginError>, status: String },
    #[error("no answer within {0} s")]
    NoAnswer(f64),
    #[error("the run was cancelled while it was waited for")]
    Cancelled,
    #[error("its stdout ended ({0})")]
    StdoutEnded(String),
    #[error("answered the hello with {0} (expected {{\"type\": \"hello\", \"version\": {VERSION}}})")]
    Hello(Value),
    #[error(
        "answered frame {frame} with a header of type {kind} for frame {answered} (expected a frame answer for {frame})"
    )]
    WrongFrame { frame: usize, kind: Value, answered: Value },
    #[error("answered with arrays {got} (expected [{want}])")]
    WrongArrays { got: Value, want: Value },
    #[error("answered garment point {index} = {point:?}, not finite")]
    NotFinite { index: usize, point: [f32; 3] },
    #[error("exited with {0} after the last frame")]
    ExitStatus(std::process::ExitStatus),
    #[error("did not exit within {0} s of its stdin closing")]
    NoExit(f64),
    #[error("waiting for it: {0}")]
    Wait(#[source] std::io::Error),
}

/// One message: its header and its arrays' bytes.
struct Message {
    header: Value,
    payload: Vec<u8>,
}

/// An array of a message: (name, dtype, shape) and its bytes.
fn array_header(name: &str, dtype: &str, shape: &[usize]) -> Value {
    json!({"name": name, "dtype": dtype, "shape": shape})
}

fn write_message(
    w: &mut impl Write,
    mut header: Value,
    arrays: &[(&str, &str, Vec<usize>, &[u8])],
) -> std::io::Result<()> {
    header["arrays"] = arrays
        .iter()
        .map(|(n, d, s, _)| array_header(n, d, s))
        .collect::<Vec<_>>()
        .into();
    let text = header.to_string();
    w.write_all(&(text.len() as u32).to_le_bytes())?;
    w.write_all(text.as_bytes())?;
    for (_, _, _, bytes) in arrays {
        w.write_all(bytes)?;
    }
    w.flush()
}

/// Reads one message; `Ok(None)` at a clean end of the stream.
fn read_message(r: &mut impl Read) -> Result<Option<Message>, PluginError> {
    let mut len = [0u8; 4];
    match r.read_exact(&mut len) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(None),
        Err(e) => return Err(PluginError::Read(e)),
    }
    let n = u32::from_le_bytes(len);
    if n > MAX_HEADER {
        return Err(PluginError::HeaderTooLong {
            len: n,
            first: String::from_utf8_lossy(&len).into_owned(),
        });
    }
    let mut text = vec![0u8; n as usize];
    r.read_exact(&mut text).map_err(PluginError::HeaderCut)?;
    let header: Value = serde_json::from_slice(&text).map_err(PluginError::HeaderJson)?;
    let mut bytes = 0usize;
    for a in header["arrays"].as_array().map(Vec::as_slice).unwrap_or_default() {
        let shape: Vec<usize> = serde_json::from_value(a["shape"].clone()).map_err(PluginError::ArrayShape)?;
        let size = match a["dtype"].as_str() {
            Some("f32" | "u32") => 4,
            other => return Err(PluginError::ArrayDtype(format!("{other:?}"))),
        };
        let count = shape
            .iter()
            .try_fold(1usize, |p, &d| p.checked_mul(d))
            .filter(|&c| c <= 1 << 28);
        bytes += count.ok_or(PluginError::ArrayTooLarge)? * size;
    }
    let mut payload = vec![0u8; bytes];
    r.read_exact(&mut payload)
        .map_err(|source| PluginError::ArraysCut { bytes, source })?;
    Ok(Some(Message { header, payload }))
}

/// `[n][3]` f32 from little-endian bytes (a `Vec<u8>` need not be aligned for a cast).
fn points_of(bytes: &[u8]) -> Vec<[f32; 3]> {
    bytes
        .chunks_exact(12)
        .map(|c| std::array::from_fn(|k| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().expect("4 bytes"))))
        .collect()
}

/// A running plugin process.
struct Plugin {
    child: Child,
    stdin: Option<BufWriter<ChildStdin>>,
    replies: Receiver<Result<Message, PluginError>>,
    stderr: Arc<Mutex<VecDeque<u8>>>,
}

impl Plugin {
    fn start(spec: &ProcessSpec, worker: usize, cancel: &CancelToken) -> Result<Plugin, PluginError> {
        let mut child = Command::new(&spec.command[0])
            .args(&spec.command[1..])
            .current_dir(&spec.dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|source| PluginError::Start {
                program: spec.program(),
                dir: spec.dir.clone(),
                source,
            })?;
        let mut stdout = BufReader::new(child.stdout.take().expect("piped"));
        let (tx, replies) = bounded(1);
        std::thread::spawn(move || {
            loop {
                let m = read_message(&mut stdout);
                let end = !matches!(m, Ok(Some(_)));
                let sent = match m {
                    Ok(Some(m)) => tx.send(Ok(m)),
                    Ok(None) => tx.send(Err(PluginError::ClosedStdout)),
                    Err(e) => tx.send(Err(e)),
                };
                if end || sent.is_err() {
                    return;
                }
            }
        });
        let stderr = Arc::new(Mutex::new(VecDeque::new()));
        let mut err = child.stderr.take().expect("piped");
        let tail = stderr.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = err.read(&mut buf) {
                if n == 0 {
                    return;
                }
                let mut t = tail.lock().unwrap_or_else(|e| e.into_inner());
                t.extend(&buf[..n]);
                while t.len() > STDERR_TAIL {
                    t.pop_front();
                }
            }
        });
        let stdin = Some(BufWriter::new(child.stdin.take().expect("piped")));
        let mut p = Plugin {
            child,
            stdin,
            replies,
            stderr,
        };
        p.send(
            json!({"type": "hello", "protocol": PROTOCOL, "version": VERSION, "stage": spec.name,
                   "worker": worker, "workers": spec.workers}),
            &[],
        )?;
        let hello = p.reply(spec.timeout(), cancel)?;
        if hello.header["type"] != "hello" || hello.header["version"] != VERSION {
            return Err(PluginError::Hello(hello.header));
        }
        Ok(p)
    }

    fn send(&mut self, header: Value, arrays: &[(&str, &str, Vec<usize>, &[u8])]) -> Result<(), PluginError> {
        let w = self.stdin.as_mut().ok_or(PluginError::StdinClosed)?;
        write_message(w, header, arrays).map_err(|source| PluginError::Write {
            status: self.status(),
            source,
        })
    }

    /// The next message, within `timeout`; a cancel of the run ends the wait at once (Ctrl-C must not
    /// wait out a stalled plugin's timeout; the process is killed when the stage drops it).
    fn reply(&mut self, timeout: Duration, cancel: &CancelToken) -> Result<Message, PluginError> {
        let got = crossbeam_channel::select! {
            recv(self.replies) -> m => m,
            recv(cancel.wake()) -> _ => return Err(PluginError::Cancelled),
            default(timeout) => return Err(PluginError::NoAnswer(timeout.as_secs_f64())),
        };
        match got {
            Ok(Ok(m)) => Ok(m),
            Ok(Err(e)) => Err(PluginError::Reply {
                error: Box::new(e),
                status: self.status(),
            }),
            Err(_) => Err(PluginError::StdoutEnded(self.status())),
        }
    }

    /// The exit status if it has exited (waiting a moment for a process that is closing).
    fn status(&mut self) -> String {
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(500) {
            if let Ok(Some(s)) = self.child.try_wait() {
                return format!("it exited with {s}");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        "it is still running".into()
    }

    fn stderr_tail(&self) -> String {
        let t = self.stderr.lock().unwrap_or_else(|e| e.into_inner());
        let (a, b) = t.as_slices();
        let text = String::from_utf8_lossy(&[a, b].concat()).trim().to_string();
        if text.is_empty() {
            "its stderr is empty".into()
        } else {
            format!("its stderr ends:\n{text}")
        }
    }

    /// Close stdin and wait for the exit: `Ok` on status 0.
    fn close(&mut self, timeout: Duration) -> Result<(), PluginError> {
        self.stdin = None;
        let t0 = Instant::now();
        loop {
            match self.child.try_wait() {
                Ok(Some(s)) if s.success() => return Ok(()),
                Ok(Some(s)) => return Err(PluginError::ExitStatus(s)),
                Ok(None) if t0.elapsed() < timeout => std::thread::sleep(Duration::from_millis(5)),
                Ok(None) => {
                    let _ = self.child.kill();
                    let _ = self.child.wait();
                    return Err(PluginError::NoExit(timeout.as_secs_f64()));
                }
                Err(e) => return Err(PluginError::Wait(e)),
            }
        }
    }
}

impl Drop for Plugin {
    fn drop(&mut self) {
        // A run that failed or was cancelled: the process goes with it.
        self.stdin = None;
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// One worker of a process stage.
pub struct ProcessStage {
    spec: Arc<ProcessSpec>,
    worker: usize,
    cancel: CancelToken,
    plugin: Option<Plugin>,
    /// The sequence this worker's process was last told about.
    told: Option<u64>,
}

impl ProcessStage {
    /// Worker `worker` of the stage; `cancel` is the run's (a cancel ends a wait for the process).
    pub fn new(spec: Arc<ProcessSpec>, worker: usize, cancel: CancelToken) -> ProcessStage {
        ProcessStage {
            spec,
            worker,
            cancel,
            plugin: None,
            told: None,
        }
    }

    fn fail(&self, what: &str, e: PluginError) -> StageError {
        let tail = self
            .plugin
            .as_ref()
            .map(|p| p.stderr_tail())
            .unwrap_or_else(|| "it did not start".into());
        StageError::new(format!(
            "process stage `{}` (`{}`, worker {}): {what}: {e}; {tail}",
            self.spec.name,
            self.spec.program(),
            self.worker
        ))
    }

    fn run_frame(&mut self, f: &DrapedFrame) -> Result<Vec<[f32; 3]>, PluginError> {
        let spec = self.spec.clone();
        if self.plugin.is_none() {
            self.plugin = Some(Plugin::start(&spec, self.worker, &self.cancel)?);
        }
        let seq = &f.seq;
        let p = self.plugin.as_mut().expect("started above");
        if self.told != Some(seq.id) {
            let rest: Vec<[f32; 3]> = seq.garment.rest.iter().map(|v| v.to_array()).collect();
            p.send(
                json!({"type": "sequence", "id": seq.id, "name": seq.name(), "fps": seq.fps,
                       "garment": seq.spec.garment.to_string()}),
                &[
                    (
                        "faces",
                        "u32",
                        vec![seq.garment.faces.len(), 3],
                        bytemuck::cast_slice(&seq.garment.faces),
                    ),
                    ("rest", "f32", vec![rest.len(), 3], bytemuck::cast_slice(&rest)),
                ],
            )?;
            self.told = Some(seq.id);
        }
        let n = f.garment.len();
        p.send(
            json!({"type": "frame", "sequence": seq.id, "frame": f.motion_frame,
                   "time": f.motion_frame as f64 / seq.fps}),
            &[
                ("garment", "f32", vec![n, 3], bytemuck::cast_slice(&f.garment)),
                (
                    "normals",
                    "f32",
                    vec![f.normals.len(), 3],
                    bytemuck::cast_slice(&f.normals),
                ),
                ("body", "f32", vec![f.body.len(), 3], bytemuck::cast_slice(&f.body)),
            ],
        )?;
        let m = p.reply(spec.timeout(), &self.cancel)?;
        let h = &m.header;
        if h["type"] != "frame" || h["frame"] != f.motion_frame {
            return Err(PluginError::WrongFrame {
                frame: f.motion_frame,
                kind: h["type"].clone(),
                answered: h["frame"].clone(),
            });
        }
        let arrays = h["arrays"].as_array().map(Vec::as_slice).unwrap_or_default();
        let want = array_header("garment", "f32", &[n, 3]);
        if arrays.len() != 1 || arrays[0] != want {
            return Err(PluginError::WrongArrays {
                got: Value::from(arrays.to_vec()),
                want,
            });
        }
        let points = points_of(&m.payload);
        if let Some(i) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(PluginError::NotFinite {
                index: i,
                point: points[i],
            });
        }
        Ok(points)
    }
}

impl Transform for ProcessStage {
    type In = DrapedFrame;
    type Out = DrapedFrame;

    fn apply(&mut self, _meta: &FrameMeta, mut f: DrapedFrame) -> Result<DrapedFrame, StageError> {
        let what = format!("frame {} of {}", f.motion_frame, f.seq.name());
        let points = self.run_frame(&f).map_err(|e| self.fail(&what, e))?;
        let v: Vec<glam::Vec3> = points.iter().map(|&p| p.into()).collect();
        f.normals = vertex_normals(&v, &f.seq.garment.faces)
            .iter()
            .map(|n| n.to_array())
            .collect();
        f.garment = points;
        Ok(f)
    }

    fn finish(&mut self) -> Result<(), StageError> {
        let timeout = self.spec.timeout();
        match self.plugin.as_mut().map(|p| p.close(timeout)) {
            None | Some(Ok(())) => Ok(()),
            Some(Err(e)) => Err(self.fail("at the end", e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip_and_bad_ones_are_named() {
        let mut buf = Vec::new();
        let pts = [[1.0f32, 2.0, 3.0], [4.0, 5.0, 6.0]];
        write_message(
            &mut buf,
            json!({"type": "frame", "frame": 7}),
            &[("garment", "f32", vec![2, 3], bytemuck::cast_slice(&pts))],
        )
        .unwrap();
        let m = read_message(&mut &buf[..]).unwrap().unwrap();
        assert_eq!(m.header["frame"], 7);
        assert_eq!(m.header["arrays"][0], array_header("garment", "f32", &[2, 3]));
        assert_eq!(points_of(&m.payload), pts);
        assert!(read_message(&mut &[][..]).unwrap().is_none(), "a clean end");
        let e = read_message(&mut &buf[..buf.len() - 4]).err().unwrap();
        assert!(matches!(e, PluginError::ArraysCut { bytes: 24, .. }), "{e}");
        let e = read_message(&mut &b"hello world\n"[..]).err().unwrap();
        assert!(
            matches!(e, PluginError::HeaderTooLong { .. }) && e.to_string().contains("stdout"),
            "{e}"
        );
        let mut bad = Vec::new();
        write_message(&mut bad, json!({"type": "frame"}), &[("g", "f64", vec![1], &[0u8; 8])]).unwrap();
        let e = read_message(&mut &bad[..]).err().unwrap();
        assert!(matches!(&e, PluginError::ArrayDtype(d) if d == "Some(\"f64\")"), "{e}");
    }

    #[test]
    fn specs_are_bounded() {
        let ok = ProcessSpec {
            name: "smooth".into(),
            command: vec!["python3".into()],
            workers: 1,
            timeout_s: 30.0,
            dir: ".".into(),
        };
        assert!(ok.validate().is_ok());
        for bad in [
            ProcessSpec {
                command: vec![],
                ..ok.clone()
            },
            ProcessSpec {
                workers: 0,
                ..ok.clone()
            },
            ProcessSpec {
                timeout_s: f64::NAN,
                ..ok.clone()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
