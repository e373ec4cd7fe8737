//! The Python checks of the FMU: `tests/python` with pytest and fmpy, in the virtual
//! environment `.venv` at the workspace root (created, and fmpy, numpy and pytest installed into
//! it, on first use).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::setup::workspace_root;

const PACKAGES: [&str; 3] = ["fmpy", "numpy", "pytest"];

fn run(cmd: &mut Command, what: &str) -> Result<()> {
    let status = cmd.status().with_context(|| format!("could not start {what}"))?;
    if !status.success() {
        bail!("{what} failed ({status})");
    }
    Ok(())
}

/// The venv's python, after creating the venv and installing the packages if needed.
fn venv_python() -> Result<PathBuf> {
    let venv = workspace_root().join(".venv");
    let python = venv.join("bin/python");
    if !python.exists() {
        let probe = Command::new("python3").args(["-c", "import venv, ensurepip"]).output();
        match probe {
            Err(e) => bail!("python3 not found ({e}): the FMU's Python tests need Python 3 with the venv module"),
            Ok(out) if !out.status.success() => bail!(
                "python3 has no working venv module (`import venv, ensurepip` failed: {}); on Debian/Ubuntu install python3-venv",
                String::from_utf8_lossy(&out.stderr).trim()
            ),
            Ok(_) => {}
        }
        run(Command::new("python3").args(["-m", "venv"]).arg(&venv), "`python3 -m venv .venv`")?;
    }
    let has_packages = Command::new(&python)
        .args(["-c", "import fmpy, numpy, pytest"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_packages {
        run(Command::new(&python).args(["-m", "pip", "install", "--quiet"]).args(PACKAGES), "pip install fmpy numpy pytest")?;
    }
    Ok(python)
}

/// Runs `tests/python` against the FMU at `fmu`.
pub fn run_tests(fmu: &Path) -> Result<()> {
    let python = venv_python()?;
    run(
        Command::new(&python)
            .args(["-m", "pytest", "-q", "tests/python"])
            .env("PARCEL_LIFT_FMU", fmu)
            .current_dir(workspace_root()),
        "the Python FMU tests (python -m pytest tests/python)",
    )
}
