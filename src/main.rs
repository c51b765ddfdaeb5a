//! The `mmnarx` command line: argument parsing and printing only; every command is a thin call
//! into the library.

mod cli;

use std::io::Write;
use std::process::ExitCode;

fn main() -> ExitCode {
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // one readable line: the error and its causes, each cause once (an error whose
            // message already quotes its source is not followed by that source again)
            let mut line = format!("error: {e}");
            for cause in e.chain().skip(1) {
                let cause = cause.to_string();
                if !line.contains(&cause) {
                    line.push_str(&format!(": {cause}"));
                }
            }
            // a closed stderr must not turn the error into a panic
            let _ = writeln!(std::io::stderr().lock(), "{line}");
            // a plant ended by SIGINT/SIGTERM/SIGHUP: the status a shell expects of that signal
            match mmnarx::plants::protocol::interrupting_signal() {
                Some(signal) => ExitCode::from(u8::try_from(128 + signal).unwrap_or(1)),
                None => ExitCode::FAILURE,
            }
        }
    }
}
