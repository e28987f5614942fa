//! `drape chunk JOB.toml --item ITEM --frames A..B --chunk-frames N`: a farm task, one chunk of one item
//! of a batch job: its USD value clip and PC2 pieces, then its record (drape_stages::farm). A chunk
//! complete from an earlier run is left as it is; a re-run of a failed one replaces only its files.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::Context as _;
use drape_stages::drape::{self, ChunkWindow, GraphOptions};
use drape_stages::farm::{ChunkRecord, FarmJob};
use drape_stages::sequence::FrameRange;

use super::Ctx;
use crate::progress::run_graph;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The batch job file (TOML).
    pub job: PathBuf,
    /// The item (MOTION_GARMENT[_sK], as `drape batch` names it).
    #[arg(long)]
    pub item: String,
    /// The chunk's frames `A..B`: one of the item's chunks of --chunk-frames frames from its first.
    #[arg(long)]
    pub frames: String,
    /// Frames per chunk (default the job's `clip_frames`, else 100); the same for every task and the
    /// stitch of a job.
    #[arg(long)]
    pub chunk_frames: Option<usize>,
    /// The output folder, instead of the job file's `out`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where the network runs, instead of the job file's `device`: cpu or gpu.
    #[arg(long)]
    pub device: Option<String>,
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut farm = FarmJob::read(&a.job, a.out.as_deref(), a.chunk_frames)?;
    if let Some(d) = &a.device {
        farm.job.config.device = d.clone();
    }
    let item = farm.item(&a.item)?.clone();
    let range = FrameRange::parse(&a.frames)
        .map_err(anyhow::Error::msg)
        .context("--frames")?;
    let (Some(start), Some(end)) = (range.start, range.end) else {
        anyhow::bail!("--frames {}: give both ends, A..B", a.frames);
    };
    let task = farm.task(&item, start..end)?;
    let what = format!(
        "{}: chunk {} (frames {}..{})",
        item.name, task.chunk, task.frames.start, task.frames.end
    );
    match farm.check_chunk(&task) {
        Ok(_) => {
            if !ctx.quiet {
                println!("{what}: complete from an earlier run, nothing to do");
            }
            return Ok(());
        }
        Err(why) if !ctx.quiet => eprintln!("{what}: draping ({why})"),
        Err(_) => {}
    }
    // The record goes first: until the new one is written the chunk is not complete.
    let record_path = farm.record_path(&item.name, task.chunk);
    match std::fs::remove_file(&record_path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(e).with_context(|| format!("removing {}", record_path.display()));
        }
        _ => {}
    }
    // Other hosts' live writers share the folder: the stitch cleans instead.
    farm.job.config.clean_temporaries = false;
    let prepared = farm
        .job
        .config
        .prepare()
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.job.display()))?;
    if let (Some(w), false) = (&prepared.warning, ctx.quiet) {
        eprintln!("warning: {w}");
    }
    let graph_opts = GraphOptions {
        chunk: Some(ChunkWindow {
            frames: task.frames.clone(),
            clip: task.chunk,
        }),
        ..prepared.graph
    };
    let written: Arc<Mutex<Option<ChunkRecord>>> = Arc::new(Mutex::new(None));
    let hook: drape::OnComplete = {
        let (farm, task, written) = (farm.clone(), task.clone(), written.clone());
        Box::new(move |seq, done| {
            let r = farm.write_record(&task, seq, done)?;
            *written.lock().map_err(|_| "record lock")? = Some(r);
            Ok(())
        })
    };
    let spec = farm.chunk_spec(&task);
    let run = drape::build(vec![spec], prepared.run, &graph_opts, Some(hook))?;
    let ready = started.elapsed();
    let report = run_graph(run.graph, ctx, "chunk")?;
    let log = run.log.lock().expect("run log");
    if let Some(e) = log.failed.first() {
        anyhow::bail!("{what}: {e}");
    }
    let record = written
        .lock()
        .expect("record")
        .take()
        .context("no record was written")?;
    if !ctx.quiet {
        for f in &record.files {
            println!("wrote {}", farm.job.out.join(&f.path).display());
        }
        println!("wrote {}", record_path.display());
        // What a wrangler sizes chunks by: the fixed cost of a task against its per-frame cost.
        println!(
            "{what}: draped with the {}; set-up {:.0} ms (start, job, body, model), {} frames in {:.0} ms \
             ({:.1} frames/s, {} context frames), total {:.0} ms",
            record.draped_with,
            ready.as_secs_f64() * 1e3,
            task.frames.len(),
            report.wall.as_secs_f64() * 1e3,
            report.frames_per_second(),
            report.frames.saturating_sub(task.frames.len() as u64),
            started.elapsed().as_secs_f64() * 1e3
        );
    }
    Ok(())
}
