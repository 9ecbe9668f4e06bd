//! `flexgrasp plan-joints` and `flexgrasp bench plan`: joint-space motion planning.
//! (Being built: see issue 5.)

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

/// Arguments of `flexgrasp plan-joints`.
#[derive(Debug, Args)]
pub struct PlanJointsArgs {
    /// The mesh file (OBJ, OFF, STL).
    pub mesh: PathBuf,
}

/// Arguments of `flexgrasp bench plan`.
#[derive(Debug, Args)]
pub struct BenchPlanArgs {
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub(crate) fn run(_args: &PlanJointsArgs, _out: &mut dyn Write) -> anyhow::Result<()> {
    anyhow::bail!("plan-joints: not built yet")
}

pub(crate) fn run_bench(_args: &BenchPlanArgs, _out: &mut dyn Write) -> anyhow::Result<()> {
    anyhow::bail!("bench plan: not built yet")
}
