//! The `drape` Python module: drape inside DCC tools and pipeline code (issue 16 §3).
//!
//! ```python
//! import drape
//! for f in drape.drape("walk.bvh", "t-shirt", frames="0..60", with_body=True):
//!     f.garment          # numpy float32 [N, 3], metres, Y up (f.normals, f.body [V, 3])
//! summary = drape.run_job("job.toml")   # a whole `drape batch` job, resumable
//! ```
//!
//! The graph runs on its own threads; the iterator waits for frames with the GIL released and checks
//! for Ctrl-C every 100 ms (a `KeyboardInterrupt` cancels the graph: nothing partial is written).
//! Bad settings raise `ValueError` naming the setting; a failed sequence, file or frame raises
//! `drape.DrapeError` with drape's message (file, frame and field).

use std::path::PathBuf;
use std::sync::Mutex;
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, bounded};
use drape_stages::batch::{Job, run_batch};
use drape_stages::config::{DrapeSettings, RunConfig, check_samples};
use drape_stages::frame::DrapedFrame;
use drape_stages::garment::GarmentSpec;
use drape_stages::graph_file::{GraphFile, GraphShape};
use drape_stages::output::Output;
use drape_stages::pipeline::{CancelToken, PipelineError, RunReport};
use drape_stages::read_motion::SharedLog;
use drape_stages::sequence::{FrameRange, RateChange, SequenceSpec};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

pyo3::create_exception!(
    drape,
    DrapeError,
    pyo3::exceptions::PyRuntimeError,
    "A drape run failed: the message names the file, frame and field."
);

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn drape_error(e: impl std::fmt::Display) -> PyErr {
    DrapeError::new_err(e.to_string())
}

/// `[n][3]` points as a numpy float32 array `[n, 3]`.
fn points<'py>(py: Python<'py>, p: &[[f32; 3]]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f32> = p.iter().flatten().copied().collect();
    Ok(PyArray1::from_vec(py, flat).reshape([p.len(), 3])?.into_any())
}

/// One draped frame.
#[pyclass(module = "drape", frozen)]
struct Frame {
    /// The sequence's name (`walk_t-shirt`).
    #[pyo3(get)]
    sequence: String,
    /// The motion's frame number.
    #[pyo3(get)]
    frame: usize,
    /// Seconds from the motion's first frame.
    #[pyo3(get)]
    time: f64,
    #[pyo3(get)]
    garment: Py<PyAny>,
    #[pyo3(get)]
    normals: Py<PyAny>,
    #[pyo3(get)]
    body: Py<PyAny>,
}

#[pymethods]
impl Frame {
    fn __repr__(&self) -> String {
        format!("<drape.Frame {} frame {}>", self.sequence, self.frame)
    }
}

/// The running graph behind an iterator.
struct Running {
    frames: Receiver<DrapedFrame>,
    cancel: CancelToken,
    thread: Option<JoinHandle<Result<RunReport, PipelineError>>>,
    log: SharedLog,
}

impl Running {
    /// Cancel (unless it ended) and wait for the graph's threads: its result.
    fn join(&mut self, cancel: bool) -> Option<Result<RunReport, PipelineError>> {
        if cancel {
            self.cancel.cancel();
        }
        let thread = self.thread.take()?;
        // Frames still queued would hold the graph's sink: let them go, until the graph is done. One
        // drain is not enough: a sink that had a frame in hand when the cancel came sends it after the
        // drain and blocks on the full channel (capacity 4), and the join then never returned (seen:
        // a Ctrl-C'd Python process hung at exit).
        loop {
            match self.frames.recv_timeout(Duration::from_millis(20)) {
                Ok(_) => {}
                Err(RecvTimeoutError::Timeout) if !thread.is_finished() => {}
                Err(_) => break, // the graph's sender is gone, or its thread has ended
            }
        }
        Some(thread.join().unwrap_or(Err(PipelineError::Cancelled)))
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.join(true);
    }
}

/// Iterates over the draped frames of a run, in order, while the graph runs on its own threads.
#[pyclass(module = "drape")]
struct Stream {
    run: Mutex<Option<Running>>,
    /// The garment's triangles `[F, 3]` (uint32) and the body's, once the first frame came.
    #[pyo3(get)]
    garment_faces: Option<Py<PyAny>>,
    #[pyo3(get)]
    body_faces: Option<Py<PyAny>>,
}

fn faces<'py>(py: Python<'py>, f: &[[u32; 3]]) -> PyResult<Py<PyAny>> {
    let flat: Vec<u32> = f.iter().flatten().copied().collect();
    Ok(PyArray1::from_vec(py, flat).reshape([f.len(), 3])?.into_any().unbind())
}

#[pymethods]
impl Stream {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<Frame>> {
        loop {
            // Ctrl-C is checked before every frame too: frames that keep coming never time out.
            if let Err(e) = py.check_signals() {
                let run = self.run.lock().map_err(drape_error)?.take();
                if let Some(mut run) = run {
                    py.detach(|| run.join(true));
                }
                return Err(e);
            }
            let got = {
                let guard = self.run.lock().map_err(drape_error)?;
                let Some(run) = guard.as_ref() else { return Ok(None) };
                let rx = run.frames.clone();
                drop(guard);
                py.detach(move || rx.recv_timeout(Duration::from_millis(100)))
            };
            match got {
                Ok(f) => {
                    if self.garment_faces.is_none() {
                        self.garment_faces = Some(faces(py, &f.seq.garment.faces)?);
                        self.body_faces = Some(faces(py, &f.seq.assets.model.faces)?);
                    }
                    return Ok(Some(Frame {
                        sequence: f.seq.name().to_string(),
                        frame: f.motion_frame,
                        time: (f.motion_frame - f.seq.frames.start) as f64 / f.seq.fps,
                        garment: points(py, &f.garment)?.unbind(),
                        normals: points(py, &f.normals)?.unbind(),
                        body: points(py, &f.body)?.unbind(),
                    }));
                }
                Err(RecvTimeoutError::Timeout) => {} // the signal check above, then wait again
                Err(RecvTimeoutError::Disconnected) => {
                    let run = self.run.lock().map_err(drape_error)?.take();
                    let Some(mut run) = run else { return Ok(None) };
                    let result = py.detach(|| run.join(false));
                    let failed: Vec<String> = run
                        .log
                        .lock()
                        .map(|l| l.failed.iter().map(|f| f.to_string()).collect())
                        .unwrap_or_default();
                    return match (result, failed.first()) {
                        (Some(Err(PipelineError::Cancelled)), _) => {
                            Err(PyKeyboardInterrupt::new_err("drape: cancelled"))
                        }
                        (Some(Err(e)), _) => Err(drape_error(e)),
                        (_, Some(f)) => Err(drape_error(f)),
                        _ => Ok(None),
                    };
                }
            }
        }
    }

    /// Stop the run (frames not yet read are dropped; outputs of unfinished sequences are not left).
    fn close(&mut self, py: Python<'_>) -> PyResult<()> {
        let run = self.run.lock().map_err(drape_error)?.take();
        if let Some(mut run) = run {
            py.detach(|| run.join(true));
        }
        Ok(())
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __exit__(&mut self, py: Python<'_>, _t: Py<PyAny>, _v: Py<PyAny>, _tb: Py<PyAny>) -> PyResult<bool> {
        self.close(py)?;
        Ok(false)
    }
}

/// Drape `garment` (a built-in kind such as "t-shirt" or "trousers:fitted", or a garment OBJ) over
/// `motion` (AMASS .npz, BVH, DeepMimic .txt, glTF, CLOTH3D .mat) and iterate over the frames. The
/// settings are `drape run`'s flags, with the same bounds; `out` writes caches as well (.usdc .usda
/// .usd .glb .pc2 .obj .png), `config` takes a graph file.
#[pyfunction]
#[pyo3(signature = (motion, garment, *, frames=None, out=Vec::new(), model=None, baseline=false, levels=None,
                    betas=Vec::new(), body=None, with_body=false, seed=0, push_out=true, push_out_mm=4.0,
                    fps=None, retime=false, device="cpu".to_string(), config=None))]
#[allow(clippy::too_many_arguments)]
fn drape(
    motion: PathBuf,
    garment: String,
    frames: Option<String>,
    out: Vec<PathBuf>,
    model: Option<PathBuf>,
    baseline: bool,
    levels: Option<usize>,
    betas: Vec<f32>,
    body: Option<PathBuf>,
    with_body: bool,
    seed: u64,
    push_out: bool,
    push_out_mm: f32,
    fps: Option<f64>,
    retime: bool,
    device: String,
    config: Option<PathBuf>,
) -> PyResult<Stream> {
    if !motion.is_file() {
        return Err(value_error(format!("motion {}: no such file", motion.display())));
    }
    let garment = GarmentSpec::parse(&garment).map_err(value_error)?;
    let frames = match frames {
        Some(s) => FrameRange::parse(&s).map_err(value_error)?,
        None => FrameRange::default(),
    };
    let outputs = out
        .into_iter()
        .map(Output::new)
        .collect::<Result<Vec<_>, _>>()
        .map_err(value_error)?;
    let rate = fps.map(|fps| RateChange { fps, retime });
    let stem = motion
        .file_stem()
        .map_or_else(|| "motion".into(), |s| s.to_string_lossy().into_owned());
    let drape = DrapeSettings {
        baseline,
        model,
        levels,
        body,
        betas,
        with_body,
        push_out,
        push_out_mm,
        ..DrapeSettings::default()
    };
    let mut config_ = RunConfig {
        sequences: vec![SequenceSpec {
            name: format!("{stem}_{}", garment.name()),
            motion,
            garment,
            frames,
            seed,
            outputs,
            rate,
        }],
        drape,
        device,
        thresholds: Default::default(),
        clean_temporaries: true,
        graph: GraphShape::default(),
    };
    if let Some(g) = &config {
        GraphFile::read(g)
            .map_err(value_error)?
            .apply(&mut config_)
            .map_err(value_error)?;
    }
    check_samples(1, config_.drape.baseline).map_err(value_error)?;
    let prepared = config_.prepare().map_err(value_error)?;
    let (tx, rx) = bounded(4);
    let graph_opts = drape_stages::drape::GraphOptions {
        tap: Some(tx),
        ..prepared.graph
    };
    let built = drape_stages::drape::build(config_.sequences, prepared.run, &graph_opts, None).map_err(drape_error)?;
    let cancel = CancelToken::new();
    let (c2, graph) = (cancel.clone(), built.graph);
    let thread = std::thread::spawn(move || graph.run_with(&c2, |_| {}));
    Ok(Stream {
        run: Mutex::new(Some(Running {
            frames: rx,
            cancel,
            thread: Some(thread),
            log: built.log,
        })),
        garment_faces: None,
        body_faces: None,
    })
}

/// Run a `drape batch` job file (resumable: items complete from an earlier run are skipped unless
/// `force`). Returns {"items", "skipped", "draped", "failed": {item: message}, "report"}; raises
/// `DrapeError` when the run broke, `ValueError` for a bad job file. Ctrl-C cancels.
#[pyfunction]
#[pyo3(signature = (job, *, force=false))]
fn run_job<'py>(py: Python<'py>, job: PathBuf, force: bool) -> PyResult<Bound<'py, PyDict>> {
    let job = Job::read(&job).map_err(value_error)?;
    let prepared = job
        .config
        .prepare()
        .map_err(|e| value_error(format!("{}: {e}", job.file.display())))?;
    let cancel = CancelToken::new();
    let c2 = cancel.clone();
    let job2 = job.clone();
    let worker = std::thread::spawn(move || run_batch(&job2, force, prepared, |_, _| {}, |g| g.run_with(&c2, |_| {})));
    // Wait with the GIL released, checking for Ctrl-C.
    let outcome = loop {
        if worker.is_finished() {
            break worker.join().map_err(|_| drape_error("the batch thread panicked"))?;
        }
        py.detach(|| std::thread::sleep(Duration::from_millis(50)));
        if let Err(e) = py.check_signals() {
            cancel.cancel();
            let _ = py.detach(|| worker.join());
            return Err(e);
        }
    }
    .map_err(drape_error)?;
    if let Err(e) = &outcome.run {
        return Err(drape_error(e));
    }
    let d = PyDict::new(py);
    d.set_item("items", outcome.items)?;
    d.set_item(
        "skipped",
        outcome.skipped.iter().map(|m| m.item.clone()).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "draped",
        outcome.done.iter().map(|c| c.name.clone()).collect::<Vec<_>>(),
    )?;
    let failed = PyDict::new(py);
    for f in &outcome.failed {
        failed.set_item(&f.sequence, &f.message)?;
    }
    d.set_item("failed", failed)?;
    match &outcome.report {
        None => d.set_item("report", py.None())?,
        Some(Ok(r)) => d.set_item("report", if r.pass { "pass" } else { "fail" })?,
        Some(Err(e)) => return Err(drape_error(e)),
    }
    Ok(d)
}

#[pymodule]
#[pyo3(name = "drape")]
fn drape_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(drape, m)?)?;
    m.add_function(wrap_pyfunction!(run_job, m)?)?;
    m.add_class::<Frame>()?;
    m.add_class::<Stream>()?;
    m.add("DrapeError", m.py().get_type::<DrapeError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
