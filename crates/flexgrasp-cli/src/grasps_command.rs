//! `flexgrasp grasps MESH …` and `flexgrasp bench grasps`: grasp candidates of the analytical
//! planner. (Being built: see issue 6.)

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

/// Arguments of `flexgrasp grasps`.
#[derive(Debug, Args)]
pub struct GraspsArgs {
    /// The mesh file (OBJ, OFF, STL).
    pub mesh: PathBuf,
}

/// Arguments of `flexgrasp bench grasps`.
#[derive(Debug, Args)]
pub struct BenchGraspsArgs {
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub(crate) fn run(_args: &GraspsArgs, _out: &mut dyn Write) -> anyhow::Result<()> {
    anyhow::bail!("grasps: not built yet")
}

pub(crate) fn run_bench(_args: &BenchGraspsArgs, _out: &mut dyn Write) -> anyhow::Result<()> {
    anyhow::bail!("bench grasps: not built yet")
}
