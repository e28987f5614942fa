//! One file per subcommand: its clap `Args` and a `run` that builds, runs and reports. Domain logic
//! lives in the library crates; these files only parse, wire and print (DESIGN.md §4).

pub mod batch;
pub mod body;
pub mod chunk;
pub mod dataset;
pub mod demo;
pub mod eval;
pub mod farm;
pub mod garment;
pub mod graph;
pub mod model;
pub mod preview;
pub mod run;
pub mod simulate;
pub mod stitch;
pub mod train;
pub mod uv;

use drape_stages::pipeline::CancelToken;

/// What every subcommand gets from the top level.
pub struct Ctx {
    /// `--quiet`: no progress bar, no summary tables; errors still go to stderr.
    pub quiet: bool,
    /// Cancelled by Ctrl-C; pass it to every graph run.
    pub cancel: CancelToken,
}

/// How a model brings each level's prediction up to the next resolution.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Upscale {
    /// The trained upscalers (the paper's).
    #[default]
    Learned,
    /// A deterministic push-pull fill of the background, then the same bilinear resize: no
    /// network, for the cost of a few box averages.
    Fill,
}

/// A run whose outputs are complete but whose quality report failed a threshold: the exit status is 3,
/// apart from errors (1) and Ctrl-C (130), so a farm step can tell a bad shot from a broken run.
#[derive(Debug)]
pub struct QualityFailed(pub String);

impl std::fmt::Display for QualityFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for QualityFailed {}

/// Write a quality report, say its verdict (unless quiet) and turn a failed one into
/// [`QualityFailed`].
/// An input file named by `flag`, checked before any work: it exists and is a file, or the error says
/// why not in the OS's words (a missing motion must not first build a graph and print its table).
pub fn check_input_file(flag: &str, path: &std::path::Path) -> anyhow::Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => anyhow::bail!("{flag} {}: is a folder, not a file", path.display()),
        Ok(_) => Ok(()),
        Err(e) => anyhow::bail!("{flag} {}: cannot read: {e}", path.display()),
    }
}

pub fn write_report(
    r: &drape_stages::report::QualityReport,
    path: &std::path::Path,
    quiet: bool,
) -> anyhow::Result<()> {
    drape_stages::sim::dataset::write_json_atomic(path, r)?;
    judged(r, path, quiet)
}

/// Say a written report's verdict (unless quiet) and turn a failed one into [`QualityFailed`].
pub fn judged(r: &drape_stages::report::QualityReport, path: &std::path::Path, quiet: bool) -> anyhow::Result<()> {
    if !quiet {
        println!(
            "quality report {}: {}",
            path.display(),
            if r.pass { "pass" } else { "FAIL" }
        );
    }
    anyhow::ensure!(
        r.pass,
        QualityFailed(format!(
            "quality verdict failed ({}; report in {})",
            r.failures().join("; "),
            path.display()
        ))
    );
    Ok(())
}
