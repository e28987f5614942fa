//! `drape graph check GRAPH.toml`: read a graph file, check it and print the graph it builds (stages,
//! workers, capacities, process stages). The format is documented in drape_stages::graph_file.

use std::path::PathBuf;

use drape_stages::graph_file::GraphFile;

use super::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: GraphCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum GraphCommand {
    /// Check a graph file and print its stages, workers and capacities (exit status 1 if it is bad).
    Check {
        /// The graph file (samples/graphs/drape.toml is the default graph).
        graph: PathBuf,
    },
}

pub fn run(a: Args, ctx: &Ctx) -> anyhow::Result<()> {
    match a.command {
        GraphCommand::Check { graph } => {
            let g = GraphFile::read(&graph)?;
            if !ctx.quiet {
                print!("{}", g.describe());
            }
            Ok(())
        }
    }
}
