//! The `flexgrasp` binary: parses arguments and reports errors; the work is in the library.

use std::io::Write as _;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut stdout = std::io::stdout().lock();
    match flexgrasp_cli::run(std::env::args_os(), &mut stdout) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            // clap's own errors (usage, --help) print themselves with their own exit code.
            if let Some(clap_error) = error.downcast_ref::<clap::Error>() {
                let _ = clap_error.print();
                return ExitCode::from(u8::try_from(clap_error.exit_code()).unwrap_or(2));
            }
            // Not eprintln!: it panics when stderr is closed (`2>&1 | head -1`).
            let _ = writeln!(std::io::stderr(), "error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
