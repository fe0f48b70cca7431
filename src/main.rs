//! The `ra6d` command line: parse, run, map the outcome to an exit status.
//!
//! Exit status: 0 success (and a closed stdout pipe), 1 the run completed but a check
//! failed (`validate` found problems), 2 bad usage, bad input or a runtime error.

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    let args = match cli::parse() {
        Ok(a) => a,
        Err(e) => {
            // --help and --version are "errors" to clap that print to stdout and exit 0.
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli::run(args) {
        Ok(status) => ExitCode::from(status as u8),
        Err(e) if cli::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", cli::error_message(&e));
            ExitCode::from(2)
        }
    }
}
