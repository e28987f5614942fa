//! `drape farm openjd`: a farm job as an Open Job Description job bundle, the job format of AWS
//! Deadline Cloud (`deadline bundle submit BUNDLE/`) that `openjd run` also runs locally.
//!
//! ```text
//! BUNDLE/template.yaml          specificationVersion jobtemplate-2023-09: job parameters, the steps
//! BUNDLE/parameter_values.yaml  the values the bundle was made with (Deadline's parameterValues)
//! BUNDLE/asset_references.yaml  the job file, motions, garments, body and model in; the output folder out
//! ```
//! Steps: `Drape` (tasks: item × chunk, as the associated task parameters `(Item, Frames)`, each
//! `drape chunk`), `Stitch` (depends on it; a task per item, `drape stitch --item`), `Summary` (depends
//! on the stitch; `drape stitch --summary`). OpenJD caps a task parameter at 1024 values, so a larger
//! job gets more drape and stitch steps (`Drape-2`, `Stitch-2`, ...), each holding whole items, and
//! each stitch step depends only on the drape step of its items: a failed chunk holds back the stitch
//! of its own group alone.
//!
//! Job parameters are what a wrangler changes at submit time: the job file and the output folder (PATH
//! parameters, so a farm's path mapping applies), the `drape` command on the workers and the device.
//! The item list and chunk size are the template's: they come from the job file when the bundle is
//! made (change the job, make the bundle again).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::yaml::{Yaml, list, map, s};
use super::{FarmError, FarmJob};

/// OpenJD's limit on the values of one task parameter.
pub const MAX_TASKS_PER_STEP: usize = 1024;

/// What was written.
#[derive(Clone, Debug, PartialEq)]
pub struct Bundle {
    pub dir: PathBuf,
    pub files: Vec<PathBuf>,
    /// Tasks of the drape (or simulate) steps.
    pub tasks: usize,
    pub steps: usize,
    /// The job parameter values the bundle was made with (parameter_values.yaml).
    pub values: Vec<(String, String)>,
}

impl Bundle {
    /// The `openjd run` command line that runs the whole job here with the bundle's values.
    pub fn local_run(&self) -> String {
        let mut c = format!("openjd run {}", self.files[0].display());
        for (k, v) in &self.values {
            c.push_str(&format!(" -p '{k}={v}'"));
        }
        c
    }
}

/// The bundle's job parameters beyond the job file and output folder.
#[derive(Clone, Debug)]
pub struct BundleOptions {
    /// The `drape` command on the workers (default parameter value).
    pub drape_command: String,
    /// Tasks per drape step, at most [`MAX_TASKS_PER_STEP`].
    pub max_tasks_per_step: usize,
}

fn abs(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

fn path_str(p: &Path) -> String {
    abs(p).display().to_string()
}

/// The job parameters every bundle has: the job file, the output folder, the drape command. The two
/// paths have no default: OpenJD joins a PATH default to the template's folder and refuses one outside
/// it, so their values are in parameter_values.yaml (what `deadline bundle submit` reads) and
/// `openjd run` takes them as `-p NAME=VALUE` ([`Bundle::local_run`]).
pub(crate) fn common_parameters(drape: &str, what: &str) -> Vec<Yaml> {
    vec![
        map([
            ("name", s("JobFile")),
            ("type", s("PATH")),
            ("objectType", s("FILE")),
            ("dataFlow", s("IN")),
            (
                "description",
                s(format!("The {what} job file (TOML); its paths are relative to it.")),
            ),
            (
                "userInterface",
                map([
                    ("control", s("CHOOSE_INPUT_FILE")),
                    ("label", s("Job file")),
                    (
                        "fileFilters",
                        Yaml::List(vec![map([
                            ("label", s("drape job files")),
                            ("patterns", list(["*.toml"])),
                        ])]),
                    ),
                ]),
            ),
        ]),
        map([
            ("name", s("OutDir")),
            ("type", s("PATH")),
            ("objectType", s("DIRECTORY")),
            ("dataFlow", s("OUT")),
            ("description", s("Output folder (replaces the job file's `out`).")),
            (
                "userInterface",
                map([("control", s("CHOOSE_DIRECTORY")), ("label", s("Output folder"))]),
            ),
        ]),
        map([
            ("name", s("DrapeCommand")),
            ("type", s("STRING")),
            ("default", s(drape)),
            (
                "description",
                s("The drape executable on the workers (a path, or a name on their PATH)."),
            ),
            ("minLength", Yaml::Int(1)),
        ]),
    ]
}

/// A step's action: `{{Param.DrapeCommand}} ARGS`. drape stops cleanly on SIGTERM (partial files
/// discarded, exit 130), so a cancel notifies first.
fn action(args: Vec<String>, timeout_s: Option<i64>) -> Yaml {
    let mut on_run = vec![
        ("command".to_string(), s("{{Param.DrapeCommand}}")),
        ("args".to_string(), list(args)),
        (
            "cancelation".to_string(),
            map([
                ("mode", s("NOTIFY_THEN_TERMINATE")),
                ("notifyPeriodInSeconds", Yaml::Int(30)),
            ]),
        ),
    ];
    if let Some(t) = timeout_s {
        on_run.push(("timeout".into(), Yaml::Int(t)));
    }
    map([("actions", map([("onRun", Yaml::Map(on_run))]))])
}

fn depends_on(names: &[String]) -> Yaml {
    Yaml::List(names.iter().map(|n| map([("dependsOn", s(n.clone()))])).collect())
}

/// The step name of group `g` (0-based): `Drape`, `Drape-2`, ...
fn step_name(base: &str, g: usize) -> String {
    if g == 0 {
        base.into()
    } else {
        format!("{base}-{}", g + 1)
    }
}

/// Write the bundle of a drape farm job into `dir` (made if missing; its three files replaced).
pub fn write_drape_bundle(farm: &FarmJob, dir: &Path, o: &BundleOptions) -> Result<Bundle, FarmError> {
    let job = &farm.job;
    let per_step = o.max_tasks_per_step.clamp(1, MAX_TASKS_PER_STEP);
    // Items grouped whole into steps of at most `per_step` chunk tasks.
    let mut groups: Vec<Vec<(String, Vec<String>)>> = vec![Vec::new()];
    let mut in_group = 0;
    let mut tasks = 0;
    for item in job.items() {
        let range = farm.item_frames(item)?;
        let chunks: Vec<String> = farm
            .chunks(&range)
            .iter()
            .map(|c| format!("{}..{}", c.start, c.end))
            .collect();
        if chunks.len() > per_step {
            return Err(FarmError::Item {
                item: item.name.clone(),
                message: format!(
                    "{} chunks of {} frames: more than the {per_step} tasks a step holds; raise --chunk-frames",
                    chunks.len(),
                    farm.chunk_frames
                ),
            });
        }
        if in_group + chunks.len() > per_step {
            groups.push(Vec::new());
            in_group = 0;
        }
        in_group += chunks.len();
        tasks += chunks.len();
        groups.last_mut().expect("a group").push((item.name.clone(), chunks));
    }
    let chunk = farm.chunk_frames.to_string();
    let common = |cmd: &str| -> Vec<String> {
        [
            cmd,
            "{{Param.JobFile}}",
            "--out",
            "{{Param.OutDir}}",
            "--chunk-frames",
            &chunk,
        ]
        .map(String::from)
        .to_vec()
    };
    let mut steps = Vec::new();
    let mut stitch_steps = Vec::new();
    for (g, group) in groups.iter().enumerate() {
        let (items, frames): (Vec<String>, Vec<String>) = group
            .iter()
            .flat_map(|(name, chunks)| chunks.iter().map(move |c| (name.clone(), c.clone())))
            .unzip();
        let drape = step_name("Drape", g);
        let mut args = common("chunk");
        args.extend(
            [
                "--device",
                "{{Param.Device}}",
                "--item",
                "{{Task.Param.Item}}",
                "--frames",
                "{{Task.Param.Frames}}",
            ]
            .map(String::from),
        );
        steps.push(map([
            ("name", s(drape.clone())),
            (
                "description",
                s(format!(
                    "Drape {} items in chunks of {} frames: each task writes one chunk's USD value clip and PC2 pieces.",
                    group.len(),
                    farm.chunk_frames
                )),
            ),
            (
                "parameterSpace",
                map([
                    (
                        "taskParameterDefinitions",
                        Yaml::List(vec![
                            map([("name", s("Item")), ("type", s("STRING")), ("range", list(items))]),
                            map([("name", s("Frames")), ("type", s("STRING")), ("range", list(frames))]),
                        ]),
                    ),
                    ("combination", s("(Item, Frames)")),
                ]),
            ),
            ("script", action(args, None)),
        ]));
        let stitch = step_name("Stitch", g);
        let mut args = common("stitch");
        args.extend(["--item", "{{Task.Param.Item}}"].map(String::from));
        steps.push(map([
            ("name", s(stitch.clone())),
            (
                "description",
                s("Per item: check its chunks, write the USD manifest and clip-set layers, assemble the PC2 pieces, write its manifest."),
            ),
            ("dependencies", depends_on(&[drape])),
            (
                "parameterSpace",
                map([(
                    "taskParameterDefinitions",
                    Yaml::List(vec![map([
                        ("name", s("Item")),
                        ("type", s("STRING")),
                        ("range", list(group.iter().map(|(n, _)| n.clone()))),
                    ])]),
                )]),
            ),
            ("script", action(args, None)),
        ]));
        stitch_steps.push(stitch);
    }
    let mut args = common("stitch");
    args.push("--summary".into());
    steps.push(map([
        ("name", s("Summary")),
        (
            "description",
            s("The job's summary (summary.json) and, with [report], its quality report (report.json)."),
        ),
        ("dependencies", depends_on(&stitch_steps)),
        ("script", action(args, None)),
    ]));
    let mut params = common_parameters(&o.drape_command, "drape batch");
    params.push(map([
        ("name", s("Device")),
        ("type", s("STRING")),
        ("default", s(job.config.device.clone())),
        ("allowedValues", list(["cpu", "gpu"])),
        (
            "description",
            s("Where the network runs (gpu: a drape built with the wgpu feature)."),
        ),
        (
            "userInterface",
            map([("control", s("DROPDOWN_LIST")), ("label", s("Device"))]),
        ),
    ]));
    let stem = job
        .file
        .file_stem()
        .map_or_else(|| "job".into(), |s| s.to_string_lossy().into_owned());
    let template = map([
        ("specificationVersion", s("jobtemplate-2023-09")),
        ("name", s(format!("drape {stem}"))),
        (
            "description",
            Yaml::Block(format!(
                "drape: {} items in chunks of {} frames ({tasks} drape tasks), then a stitch per item and a summary.\n\
                 Made by `drape farm openjd` from {}.\n",
                job.items().len(),
                farm.chunk_frames,
                path_str(&job.file)
            )),
        ),
        ("parameterDefinitions", Yaml::List(params)),
        ("steps", Yaml::List(steps)),
    ]);
    let values = vec![
        ("JobFile", path_str(&job.file)),
        ("OutDir", path_str(&job.out)),
        ("DrapeCommand", o.drape_command.clone()),
        ("Device", job.config.device.clone()),
    ];
    let (inputs, dirs) = drape_inputs(farm);
    write_bundle(
        dir,
        &template,
        &values,
        &inputs,
        &dirs,
        &job.out,
        tasks,
        groups.len() * 2 + 1,
    )
}

/// The files and folders a drape job reads: the job file, motions, garment OBJs (and their
/// `.garment.json`), the body, the model folder.
fn drape_inputs(farm: &FarmJob) -> (Vec<PathBuf>, Vec<PathBuf>) {
    let job = &farm.job;
    let mut files = BTreeSet::new();
    files.insert(abs(&job.file));
    for item in job.items() {
        files.insert(abs(&item.motion));
        if let crate::garment::GarmentSpec::Obj(p) = &item.garment {
            files.insert(abs(p));
            let side = p.with_extension("garment.json");
            if side.is_file() {
                files.insert(abs(&side));
            }
        }
    }
    if let Some(b) = &job.config.drape.body {
        files.insert(abs(b));
    }
    let dirs = job.config.drape.model.iter().map(|m| abs(m)).collect();
    (files.into_iter().collect(), dirs)
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn write_bundle(
    dir: &Path,
    template: &Yaml,
    values: &[(&str, String)],
    inputs: &[PathBuf],
    input_dirs: &[PathBuf],
    out: &Path,
    tasks: usize,
    steps: usize,
) -> Result<Bundle, FarmError> {
    std::fs::create_dir_all(dir).map_err(|e| FarmError::io(dir, e))?;
    let values_in = values;
    let values = map([(
        "parameterValues",
        Yaml::List(
            values
                .iter()
                .map(|(k, v)| map([("name", s(*k)), ("value", s(v.clone()))]))
                .collect(),
        ),
    )]);
    let strs = |v: &[PathBuf]| list(v.iter().map(|p| p.display().to_string()));
    let assets = map([(
        "assetReferences",
        map([
            (
                "inputs",
                map([("filenames", strs(inputs)), ("directories", strs(input_dirs))]),
            ),
            ("outputs", map([("directories", strs(&[abs(out)]))])),
            ("referencedPaths", Yaml::List(vec![])),
        ]),
    )]);
    let mut files = Vec::new();
    for (name, doc) in [
        ("template.yaml", template),
        ("parameter_values.yaml", &values),
        ("asset_references.yaml", &assets),
    ] {
        let path = dir.join(name);
        let text = format!(
            "# Made by `drape farm openjd`; see `drape farm openjd --help`.\n{}",
            doc.to_document()
        );
        write_atomic(&path, text.as_bytes())?;
        files.push(path);
    }
    Ok(Bundle {
        dir: dir.to_path_buf(),
        files,
        tasks,
        steps,
        values: values_in.iter().map(|(k, v)| (k.to_string(), v.clone())).collect(),
    })
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FarmError> {
    drape_formats::atomic::write_bytes(path, bytes)
        .map_err(|e| FarmError::io(path, format!("{}: {}", e.what, e.source)))
}
