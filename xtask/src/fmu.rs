//! `cargo xtask fmu`: package the controller as `target/fmu/parcel_lift_controller.fmu`.
//!
//! The archive holds `modelDescription.xml` (printed by the `model_description` example of
//! `controller_fmu`, i.e. generated from the port table), the release cdylib as
//! `binaries/linux64/parcel_lift_controller.so` (the FMI functions are looked up by name, so
//! the library's own name does not matter), `resources/iiwa14.urdf` and a short
//! `documentation/index.html`.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::setup::workspace_root;

const MODEL_IDENTIFIER: &str = "parcel_lift_controller";

fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| workspace_root().join("target"), PathBuf::from)
}

/// Builds the FMU and returns its path.
pub fn run() -> Result<PathBuf> {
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
    let out = Command::new(&cargo)
        .args(["run", "--quiet", "--release", "-p", "controller_fmu", "--example", "model_description"])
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
    let library = target_dir().join("release/libcontroller_fmu.so");
    let so = std::fs::read(&library).with_context(|| format!("cannot read {}", library.display()))?;
    let urdf_path = workspace_root().join("models/iiwa14.urdf");
    let urdf = std::fs::read(&urdf_path).with_context(|| format!("cannot read {}", urdf_path.display()))?;

    let dir = target_dir().join("fmu");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join(format!("{MODEL_IDENTIFIER}.fmu"));
    let tmp = path.with_extension("fmu.part");
    let file = std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let options = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let entries: [(String, &[u8]); 4] = [
        ("modelDescription.xml".into(), xml.as_bytes()),
        (format!("binaries/linux64/{MODEL_IDENTIFIER}.so"), &so),
        ("resources/iiwa14.urdf".into(), &urdf),
        ("documentation/index.html".into(), DOCUMENTATION.as_bytes()),
    ];
    for (name, bytes) in entries {
        zip.start_file(name.as_str(), options).with_context(|| format!("zip entry {name}"))?;
        zip.write_all(bytes).with_context(|| format!("zip entry {name}"))?;
    }
    zip.finish().context("finishing the zip")?;
    std::fs::rename(&tmp, &path).with_context(|| format!("cannot move the FMU to {}", path.display()))?;
    Ok(path)
}

const DOCUMENTATION: &str = "<!DOCTYPE html>
<html><head><meta charset=\"utf-8\"><title>parcel_lift_controller</title></head>
<body>
<h1>parcel_lift_controller</h1>
<p>FMI 2.0 Co-Simulation FMU: the controller of two KUKA iiwa 14 arms that lift a parcel by
friction (force closure, hybrid force/position control, adaptive mass estimation).</p>
<p>Inputs: joint positions and velocities of both arms, the fingertips' normal forces, the
parcel's pose. Outputs: joint torques (to hold over the communication step) and diagnostics.
Parameters: every controller parameter, named by its path (<code>hybrid.kp[4]</code>); gain
vectors are in twist order [&omega;; v]. The arm model is read from
<code>resources/iiwa14.urdf</code>. <code>fmi2DoStep(t, h)</code> uses the inputs set for
<code>t</code>; <code>t</code> must equal the end of the previous step.</p>
</body></html>
";
