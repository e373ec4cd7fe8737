//! `cargo xtask fmu`: package the controller as `target/fmu/parcel_lift_controller.fmu` (FMI
//! 2.0) and `target/fmu/parcel_lift_controller_fmi3.fmu` (FMI 3.0); `--fmi2` or `--fmi3` builds
//! only one.
//!
//! Each archive holds `modelDescription.xml` (printed by the `model_description` example of
//! `controller_fmu`, i.e. generated from the port table), the release cdylib as
//! `binaries/linux64/parcel_lift_controller.so` (FMI 2.0) or
//! `binaries/x86_64-linux/parcel_lift_controller.so` (FMI 3.0): one library exports both APIs,
//! and the FMI functions are looked up by name, so the library's own name does not matter),
//! `resources/iiwa14.urdf` and a short `documentation/index.html`.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::setup::workspace_root;

const MODEL_IDENTIFIER: &str = "parcel_lift_controller";

pub fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| workspace_root().join("target"), PathBuf::from)
}

/// The FMI versions to package.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Versions {
    Both,
    Fmi2,
    Fmi3,
}

impl Versions {
    /// From `cargo xtask fmu`'s arguments.
    pub fn from_args(args: &[String]) -> Result<Self> {
        match args {
            [] => Ok(Self::Both),
            [a] if a == "--fmi2" => Ok(Self::Fmi2),
            [a] if a == "--fmi3" => Ok(Self::Fmi3),
            other => bail!("cargo xtask fmu [--fmi2 | --fmi3]: unexpected arguments {other:?}"),
        }
    }
}

/// The FMI 3.0 FMU's path.
pub fn fmi3_path() -> PathBuf {
    target_dir().join("fmu").join(format!("{MODEL_IDENTIFIER}_fmi3.fmu"))
}

/// Builds both FMUs and returns the FMI 2.0 one's path.
pub fn run() -> Result<PathBuf> {
    run_versions(Versions::Both).map(|paths| paths[0].clone())
}

/// Builds the FMUs of `versions` and returns their paths (FMI 2.0 first).
pub fn run_versions(versions: Versions) -> Result<Vec<PathBuf>> {
    if !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        bail!("the FMU is packaged for linux64 only");
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(&cargo)
        .args(["build", "--release", "-p", "controller_fmu", "--lib"])
        .current_dir(workspace_root())
        .status()
        .with_context(|| format!("could not start `{cargo}`"))?;
    if !status.success() {
        bail!("`cargo build --release -p controller_fmu` failed ({status})");
    }
    let library = target_dir().join("release/libcontroller_fmu.so");
    let so = std::fs::read(&library).with_context(|| format!("cannot read {}", library.display()))?;
    let urdf_path = workspace_root().join("models/iiwa14.urdf");
    let urdf = std::fs::read(&urdf_path).with_context(|| format!("cannot read {}", urdf_path.display()))?;

    let dir = target_dir().join("fmu");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut paths = Vec::new();
    if versions != Versions::Fmi3 {
        let path = dir.join(format!("{MODEL_IDENTIFIER}.fmu"));
        write_fmu(&path, &model_description(&cargo, "--fmi2")?, "linux64", &so, &urdf)?;
        paths.push(path);
    }
    if versions != Versions::Fmi2 {
        let path = fmi3_path();
        write_fmu(&path, &model_description(&cargo, "--fmi3")?, "x86_64-linux", &so, &urdf)?;
        paths.push(path);
    }
    Ok(paths)
}

/// The `model_description` example's output for `version` (`--fmi2` or `--fmi3`).
fn model_description(cargo: &str, version: &str) -> Result<String> {
    let out = Command::new(cargo)
        .args(["run", "--quiet", "--release", "-p", "controller_fmu", "--example", "model_description", "--", version])
        .current_dir(workspace_root())
        .output()
        .with_context(|| format!("could not start `{cargo}`"))?;
    if !out.status.success() {
        bail!("the model_description example failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr));
    }
    let xml = String::from_utf8(out.stdout).context("modelDescription.xml is not UTF-8")?;
    if !xml.contains(&format!("modelIdentifier=\"{MODEL_IDENTIFIER}\"")) {
        bail!("the generated modelDescription.xml does not declare modelIdentifier {MODEL_IDENTIFIER}");
    }
    Ok(xml)
}

/// Writes the archive at `path` (through a temporary file, so a failed run leaves no half FMU).
fn write_fmu(path: &std::path::Path, xml: &str, platform: &str, so: &[u8], urdf: &[u8]) -> Result<()> {
    let tmp = path.with_extension("fmu.part");
    let file = std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let options = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let entries: [(String, &[u8]); 4] = [
        ("modelDescription.xml".into(), xml.as_bytes()),
        (format!("binaries/{platform}/{MODEL_IDENTIFIER}.so"), so),
        ("resources/iiwa14.urdf".into(), urdf),
        ("documentation/index.html".into(), DOCUMENTATION.as_bytes()),
    ];
    for (name, bytes) in entries {
        zip.start_file(name.as_str(), options).with_context(|| format!("zip entry {name}"))?;
        zip.write_all(bytes).with_context(|| format!("zip entry {name}"))?;
    }
    zip.finish().context("finishing the zip")?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot move the FMU to {}", path.display()))?;
    Ok(())
}

const DOCUMENTATION: &str = "<!DOCTYPE html>
<html><head><meta charset=\"utf-8\"><title>parcel_lift_controller</title></head>
<body>
<h1>parcel_lift_controller</h1>
<p>Co-Simulation FMU (FMI 2.0: parcel_lift_controller.fmu, FMI 3.0: parcel_lift_controller_fmi3.fmu): the controller of two KUKA iiwa 14 arms that lift a parcel by
friction (force closure, hybrid force/position control, adaptive mass estimation).</p>
<p>Inputs: joint positions and velocities of both arms, the fingertips' normal forces, the
parcel's pose. Outputs: joint torques (to hold over the communication step) and diagnostics.
Parameters: every controller parameter, named by its path (<code>hybrid.kp[4]</code>); gain
vectors are in twist order [&omega;; v]. The arm model is read from
<code>resources/iiwa14.urdf</code>. <code>fmi2DoStep(t, h)</code> (<code>fmi3DoStep</code>) uses the inputs set for
<code>t</code>; <code>t</code> must equal the end of the previous step.</p>
</body></html>
";
