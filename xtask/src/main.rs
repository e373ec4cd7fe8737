//! `cargo xtask <task>`: the project's own setup and CI entry points.
//!
//! * `setup`: fetch MuJoCo 3.17.0's shared library from the PyPI wheel `mujoco==3.17.0`,
//!   check its sha256 and lay it out as `.deps/mujoco/lib/libmujoco.so` for `mujoco-rs`.
//!   Idempotent: a second run only re-checks the hash.
//! * `test`: `setup`, then every test of the workspace.

mod setup;

use std::process::{Command, ExitCode};

use anyhow::{Context, Result, bail};

const HELP: &str = "\
cargo xtask <task>

Tasks:
  setup   fetch MuJoCo 3.17.0 (PyPI wheel) into .deps/mujoco/lib, verified by sha256
  test    setup, then run every test of the workspace
  help    this text
";

fn main() -> ExitCode {
    let task = std::env::args().nth(1).unwrap_or_default();
    let result = match task.as_str() {
        "setup" => setup::run().map(|_| ()),
        "test" => run_tests(),
        "help" | "--help" | "-h" => {
            print!("{HELP}");
            Ok(())
        }
        other => {
            eprint!("unknown task '{other}'\n\n{HELP}");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask {task}: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The README's test command: everything a clean clone needs, then every test.
fn run_tests() -> Result<()> {
    setup::run()?;
    cargo(&["test", "--workspace", "--all-targets"])?;
    cargo(&["test", "--workspace", "--doc"])?;
    Ok(())
}

fn cargo(args: &[&str]) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(&cargo)
        .args(args)
        .current_dir(setup::workspace_root())
        .status()
        .with_context(|| format!("could not start `{cargo}`"))?;
    if !status.success() {
        bail!("`cargo {}` failed ({status})", args.join(" "));
    }
    Ok(())
}
