//! The flexgrasp command-line tool: argument parsing and JSON output over `flexgrasp-core`.
//!
//! Each subcommand reads files, calls the core, and prints a human summary or, with `--json`,
//! exactly one JSON object on stdout. Errors go to stderr with a non-zero exit code (see `main.rs`).

mod bench;
mod grasps_command;
mod mesh_command;
mod plan_command;
mod render_command;
mod robot_commands;
mod task_command;

use std::ffi::OsString;
use std::io::Write;

use clap::{Parser, Subcommand};

/// flexgrasp: robotic grasp planning, headless.
#[derive(Debug, Parser)]
#[command(name = "flexgrasp", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Load a mesh (OBJ + MTL, OFF, STL), optionally preprocess and export it, and summarise it.
    Mesh(mesh_command::MeshArgs),
    /// Forward kinematics: the pose of a robot frame for a joint configuration.
    Fk(robot_commands::FkArgs),
    /// Inverse kinematics: configurations for a file of target poses of one frame.
    Ik(robot_commands::IkArgs),
    /// Grasp candidates on a mesh for a gripper (analytical planner), with their quality.
    Grasps(grasps_command::GraspsArgs),
    /// Joint-space motion planning: collision-free paths for start/goal queries in a scene.
    PlanJoints(plan_command::PlanJointsArgs),
    /// Plan a whole pick and place: grasp, inverse kinematics, every stage's path.
    Plan(task_command::PlanArgs),
    /// Generate a grasp dataset for a mesh and a gripper (thesis 4.2).
    Dataset(task_command::DatasetArgs),
    /// Reproduce the thesis's timing tables 5.1-5.7 and 6.1 on the built-in objects and scenes.
    Experiment(task_command::ExperimentArgs),
    /// Render a mesh off screen (grid, axes, red forbidden faces) into a PNG.
    Render(render_command::RenderArgs),
    /// Run a benchmark and report timings.
    Bench {
        #[command(subcommand)]
        which: bench::BenchCommand,
    },
}

/// Runs the tool with `args` (the first being the program name), writing results to `out`.
pub fn run<I, T>(args: I, out: &mut dyn Write) -> anyhow::Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = Cli::try_parse_from(args)?;
    match cli.command {
        Command::Mesh(args) => mesh_command::run(&args, out),
        Command::Fk(args) => robot_commands::run_fk(&args, out),
        Command::Ik(args) => robot_commands::run_ik(&args, out),
        Command::Grasps(args) => grasps_command::run(&args, out),
        Command::PlanJoints(args) => plan_command::run(&args, out),
        Command::Plan(args) => task_command::run_plan(&args, out),
        Command::Dataset(args) => task_command::run_dataset(&args, out),
        Command::Experiment(args) => task_command::run_experiment(&args, out),
        Command::Render(args) => render_command::run(&args, out),
        Command::Bench { which } => bench::run(&which, out),
    }
}

/// The most threads a `--threads` option starts (each is an OS thread with its own stack).
pub(crate) const MAX_THREADS: usize = 256;

/// A rayon pool of `threads` threads (all cores for `None`), refusing 0 and more than
/// [`MAX_THREADS`].
pub(crate) fn thread_pool(threads: Option<usize>) -> anyhow::Result<rayon::ThreadPool> {
    if let Some(threads) = threads
        && !(1..=MAX_THREADS).contains(&threads)
    {
        anyhow::bail!("--threads {threads}: must be 1 to {MAX_THREADS}");
    }
    Ok(rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()?)
}

/// The core's pieces of work ([`flexgrasp_core::workers::Workers`]) on a rayon pool's threads.
/// The caller's thread does the serial work (small meshes never leave it); each split hands its
/// two pieces to the pool ([`rayon::ThreadPool::join`]), where the pieces' own splits stay.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RayonWorkers<'p>(pub(crate) &'p rayon::ThreadPool);

impl flexgrasp_core::workers::Workers for RayonWorkers<'_> {
    fn threads(&self) -> usize {
        self.0.current_num_threads()
    }

    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        self.0.join(a, b);
    }
}

/// Milliseconds since `start`, for timings in JSON.
pub(crate) fn elapsed_ms(start: std::time::Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

/// The most any input file may hold (1 GiB: some 20 million mesh faces or 5 million dataset
/// rows): a larger file, or a device that never ends (`/dev/zero`), is an error instead of
/// filling the memory.
pub(crate) const MAX_INPUT_BYTES: u64 = 1 << 30;

/// Reads `path` whole, refusing more than [`MAX_INPUT_BYTES`].
pub(crate) fn read_file(path: &std::path::Path) -> std::io::Result<Vec<u8>> {
    read_limited(
        path,
        MAX_INPUT_BYTES,
        "larger than 1 GiB, the most an input file may be",
    )
}

/// The metadata of `path` when it can be read as an input: an error for a missing path, a
/// folder, a named pipe or a socket (a named pipe with no writer would block the open forever:
/// only regular files are read, and character devices such as /dev/zero, which the size limit
/// stops).
pub(crate) fn readable(path: &std::path::Path) -> std::io::Result<std::fs::Metadata> {
    let metadata = std::fs::metadata(path)?;
    if metadata.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "is a directory",
        ));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt as _;
        if metadata.file_type().is_fifo() || metadata.file_type().is_socket() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "a named pipe or socket, not a file",
            ));
        }
    }
    Ok(metadata)
}

/// Reads `path` whole, refusing more than `limit` bytes with `too_large` as the message.
fn read_limited(path: &std::path::Path, limit: u64, too_large: &str) -> std::io::Result<Vec<u8>> {
    use std::io::Read as _;
    let metadata = readable(path)?;
    let mut bytes = Vec::with_capacity(usize::try_from(metadata.len().min(limit)).unwrap_or(0));
    std::fs::File::open(path)?
        .take(limit.saturating_add(1))
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            too_large.to_owned(),
        ));
    }
    Ok(bytes)
}

/// A `--seed` value: a whole number from 0 to 2^64 - 1, with a message saying so for anything
/// else (clap's own would read "-1" as an unknown flag, or say "invalid digit").
pub(crate) fn parse_seed(text: &str) -> Result<u64, String> {
    text.trim().parse::<u64>().map_err(|_| {
        format!(
            "a seed is a whole number from 0 to {} (the same seed gives the same result)",
            u64::MAX
        )
    })
}

/// [`read_file`] as UTF-8 text.
pub(crate) fn read_text(path: &std::path::Path) -> std::io::Result<String> {
    String::from_utf8(read_file(path)?)
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file up to the limit is read; one byte more, or a device that never ends, is refused.
    #[test]
    fn inputs_are_read_up_to_the_limit() {
        let path = std::env::temp_dir().join(format!("flexgrasp-limit-{}", std::process::id()));
        std::fs::write(&path, b"0123456789").expect("write");
        assert_eq!(read_limited(&path, 10, "big").expect("fits").len(), 10);
        let error = read_limited(&path, 9, "too big").expect_err("one byte more");
        assert_eq!(error.kind(), std::io::ErrorKind::InvalidData);
        assert_eq!(error.to_string(), "too big");
        std::fs::remove_file(&path).ok();
        let zero = std::path::Path::new("/dev/zero");
        if zero.exists() {
            assert!(read_limited(zero, 4096, "endless").is_err());
        }
        // A named pipe with no writer is refused, not waited on.
        let fifo = std::env::temp_dir().join(format!("flexgrasp-fifo-{}", std::process::id()));
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            let error = read_limited(&fifo, 4096, "big").expect_err("a pipe");
            assert_eq!(error.kind(), std::io::ErrorKind::InvalidInput);
            std::fs::remove_file(&fifo).ok();
        }
        let error = read_limited(&std::env::temp_dir(), 4096, "big").expect_err("a folder");
        assert_eq!(error.to_string(), "is a directory");
    }
}
