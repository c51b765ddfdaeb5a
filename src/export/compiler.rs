//! The system C compiler, run at export time.

use std::path::Path;
use std::process::Command;

use super::ExportError;

/// The compilers tried, in order: `$CC` when set, then `cc`, then `gcc`.
fn candidates() -> Vec<String> {
    let mut out: Vec<String> = std::env::var("CC")
        .ok()
        .filter(|c| !c.trim().is_empty())
        .into_iter()
        .collect();
    out.extend(["cc".to_owned(), "gcc".to_owned()]);
    out
}

/// Compiles the C `sources` into the shared library `out` (`-std=c99 -O2 -shared -fPIC`, linked
/// with `-lm`), the headers looked up in the sources' directory, with the first compiler of
/// `$CC`, `cc`, `gcc` that can be run. A compiler that fails gives its first error line.
pub fn compile_shared(sources: &[&Path], out: &Path) -> Result<(), ExportError> {
    let mut tried = Vec::new();
    for cc in candidates() {
        let run = Command::new(&cc)
            .args(["-std=c99", "-O2", "-shared", "-fPIC", "-o"])
            .arg(out)
            .args(sources)
            .arg("-lm")
            .output();
        match run {
            Err(e) => tried.push(format!("{cc}: {e}")),
            Ok(o) if o.status.success() => return Ok(()),
            Ok(o) => {
                let err = String::from_utf8_lossy(&o.stderr);
                let first = err
                    .lines()
                    .find(|l| l.contains("error"))
                    .or_else(|| err.lines().next())
                    .unwrap_or("no message");
                return Err(ExportError::Compiler(format!(
                    "{cc} could not build the FMU's binary ({}): {first}",
                    o.status
                )));
            }
        }
    }
    Err(ExportError::Compiler(format!(
        "no C compiler to build the FMU's binary with (tried {}): install one (gcc, say) or set CC",
        tried.join("; ")
    )))
}
