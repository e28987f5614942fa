//! A `drape dataset simulate` as a farm job: the job file and its OpenJD bundle.
//!
//! ```toml
//! [simulate]
//! motions = "../motions"          # a folder of motion files, or one file (relative to this file)
//! garments = ["t-shirt", "skirt"] # built-in kinds or garment OBJs
//! fabrics = ["cotton"]            # optional (cotton denim silk leather)
//! out = "../../out/dataset"       # the data set folder
//! # body = "my.dbody"
//! ```
//! A simulation steps frame after frame, so an item cannot be cut in time: one task per item. Steps:
//! `Garments` (one task: the shared templates), `Simulate` (a task per item; a step per 1024 items),
//! `Index` (the index of the items, verified). Each runs `drape dataset simulate` with the job's
//! settings and `--garments-only`, `--item ID` or `--index-only`.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::openjd::{Bundle, BundleOptions, MAX_TASKS_PER_STEP};
use super::yaml::{Yaml, list, map, s};
use super::{FarmError, openjd};
use crate::garment::GarmentSpec;

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct Wrapper {
    simulate: SimulateSpec,
}

/// The `[simulate]` table as written.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimulateSpec {
    pub motions: PathBuf,
    pub garments: Vec<String>,
    #[serde(default = "cotton")]
    pub fabrics: Vec<String>,
    pub out: PathBuf,
    #[serde(default)]
    pub body: Option<PathBuf>,
}

fn cotton() -> Vec<String> {
    vec!["cotton".into()]
}

/// A data-set job file with its paths resolved against its folder.
#[derive(Clone, Debug, PartialEq)]
pub struct SimulateJobFile {
    pub file: PathBuf,
    pub spec: SimulateSpec,
    /// The motion files, sorted.
    pub motion_files: Vec<PathBuf>,
    pub garments: Vec<GarmentSpec>,
    /// Item ids in plan order.
    pub items: Vec<String>,
}

/// Does the job file at `path` hold a `[simulate]` table (else it is a batch job)?
pub fn is_simulate_job(path: &Path) -> Result<bool, FarmError> {
    let text = std::fs::read_to_string(path).map_err(|e| FarmError::io(path, e))?;
    let v: toml::Table = toml::from_str(&text).map_err(|e| FarmError::io(path, e))?;
    Ok(v.contains_key("simulate"))
}

impl SimulateJobFile {
    pub fn read(path: &Path) -> Result<SimulateJobFile, FarmError> {
        let text = std::fs::read_to_string(path).map_err(|e| FarmError::io(path, e))?;
        let w: Wrapper = toml::from_str(&text).map_err(|e| FarmError::io(path, e))?;
        let field = |field, message: String| FarmError::Field {
            job: path.into(),
            field,
            message,
        };
        let base = path.parent().unwrap_or(Path::new(""));
        let abs = |p: &Path| {
            let p = if p.is_absolute() { p.to_path_buf() } else { base.join(p) };
            std::path::absolute(&p).unwrap_or(p)
        };
        let mut spec = w.simulate;
        spec.motions = abs(&spec.motions);
        spec.out = abs(&spec.out);
        spec.body = spec.body.as_deref().map(abs);
        if spec.garments.is_empty() {
            return Err(field("garments", "give at least one garment".into()));
        }
        if spec.fabrics.is_empty() {
            return Err(field("fabrics", "give at least one fabric".into()));
        }
        for f in &spec.fabrics {
            crate::simulate::fabric(f).map_err(|e| field("fabrics", e.to_string()))?;
        }
        let garments = spec
            .garments
            .iter()
            .map(|g| {
                GarmentSpec::parse(g)
                    .map(|g| match g {
                        GarmentSpec::Obj(p) => GarmentSpec::Obj(abs(&p)),
                        k => k,
                    })
                    .map_err(|e| field("garments", e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        // Absolute garment paths, so the CLI's `--garments` names the same files as the template.
        spec.garments = garments
            .iter()
            .map(|g| match g {
                GarmentSpec::Obj(p) => p.display().to_string(),
                k => k.to_string(),
            })
            .collect();
        let motion_files = crate::simulate::motion_files(&spec.motions).map_err(|e| field("motions", e.to_string()))?;
        let items = crate::simulate::item_ids(&motion_files, &garments, &spec.fabrics);
        Ok(SimulateJobFile {
            file: path.into(),
            spec,
            motion_files,
            garments,
            items,
        })
    }
}

/// Write the bundle of a data-set job into `dir`.
pub fn write_simulate_bundle(job: &SimulateJobFile, dir: &Path, o: &BundleOptions) -> Result<Bundle, FarmError> {
    let sp = &job.spec;
    let mut base: Vec<String> = vec![
        "dataset".into(),
        "simulate".into(),
        "--motions".into(),
        "{{Param.Motions}}".into(),
        "--garments".into(),
        sp.garments.join(","),
        "--fabric".into(),
        sp.fabrics.join(","),
        "--out".into(),
        "{{Param.OutDir}}".into(),
    ];
    if let Some(b) = &sp.body {
        base.extend(["--body".into(), b.display().to_string()]);
    }
    let with = |extra: &[&str]| {
        let mut a = base.clone();
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let action = |args: Vec<String>| {
        map([(
            "actions",
            map([(
                "onRun",
                map([
                    ("command", s("{{Param.DrapeCommand}}")),
                    ("args", list(args)),
                    (
                        "cancelation",
                        map([
                            ("mode", s("NOTIFY_THEN_TERMINATE")),
                            ("notifyPeriodInSeconds", Yaml::Int(30)),
                        ]),
                    ),
                ]),
            )]),
        )])
    };
    let per_step = o.max_tasks_per_step.clamp(1, MAX_TASKS_PER_STEP);
    let mut steps = vec![map([
        ("name", s("Garments")),
        ("description", s("Write the garment templates every item shares.")),
        ("script", action(with(&["--garments-only"]))),
    ])];
    let mut names = Vec::new();
    for (g, chunk) in job.items.chunks(per_step).enumerate() {
        let name = if g == 0 {
            "Simulate".to_string()
        } else {
            format!("Simulate-{}", g + 1)
        };
        steps.push(map([
            ("name", s(name.clone())),
            (
                "description",
                s("Simulate one item (motion × garment × fabric) per task."),
            ),
            ("dependencies", Yaml::List(vec![map([("dependsOn", s("Garments"))])])),
            (
                "parameterSpace",
                map([(
                    "taskParameterDefinitions",
                    Yaml::List(vec![map([
                        ("name", s("Item")),
                        ("type", s("STRING")),
                        ("range", list(chunk.iter().cloned())),
                    ])]),
                )]),
            ),
            (
                "script",
                action(with(&["--jobs", "1", "--item", "{{Task.Param.Item}}"])),
            ),
        ]));
        names.push(name);
    }
    steps.push(map([
        ("name", s("Index")),
        ("description", s("Write index.json of the items, each verified.")),
        (
            "dependencies",
            Yaml::List(names.iter().map(|n| map([("dependsOn", s(n.clone()))])).collect()),
        ),
        ("script", action(with(&["--index-only"]))),
    ]));
    let mut params = openjd::common_parameters(&o.drape_command, "data-set");
    params.push(map([
        ("name", s("Motions")),
        ("type", s("PATH")),
        ("objectType", s(if sp.motions.is_dir() { "DIRECTORY" } else { "FILE" })),
        ("dataFlow", s("IN")),
        ("description", s("The motions: a folder of motion files, or one file.")),
    ]));
    let stem = job
        .file
        .file_stem()
        .map_or_else(|| "dataset".into(), |s| s.to_string_lossy().into_owned());
    let template = map([
        ("specificationVersion", s("jobtemplate-2023-09")),
        ("name", s(format!("drape dataset {stem}"))),
        (
            "description",
            Yaml::Block(format!(
                "drape dataset simulate: {} items ({} motions × {} garments × {} fabrics), one task each.\n",
                job.items.len(),
                job.motion_files.len(),
                job.garments.len(),
                sp.fabrics.len()
            )),
        ),
        ("parameterDefinitions", Yaml::List(params)),
        ("steps", Yaml::List(steps)),
    ]);
    let values = vec![
        ("JobFile", job.file.display().to_string()),
        ("OutDir", sp.out.display().to_string()),
        ("DrapeCommand", o.drape_command.clone()),
        ("Motions", sp.motions.display().to_string()),
    ];
    let mut inputs: Vec<PathBuf> = vec![job.file.clone()];
    inputs.extend(job.motion_files.iter().cloned());
    for g in &job.garments {
        if let GarmentSpec::Obj(p) = g {
            inputs.push(p.clone());
        }
    }
    inputs.extend(sp.body.iter().cloned());
    let steps_n = names.len() + 2;
    openjd::write_bundle(dir, &template, &values, &inputs, &[], &sp.out, job.items.len(), steps_n)
}
