//! Shared by the integration tests that use the packaged FMU.

use std::path::PathBuf;

use fmi::fmi2::import::Fmi2Import;
use fmi::traits::FmiImport;

/// Where `cargo xtask fmu` writes the FMU: `$CARGO_TARGET_DIR/fmu/…`, else `target/fmu/…` of the workspace.
fn default_fmu() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target"), PathBuf::from);
    target.join("fmu").join(format!("{}.fmu", controller_fmu::fmi2::MODEL_IDENTIFIER))
}

/// The built FMU: `PARCEL_LIFT_FMU` (set by `cargo xtask test` to the FMU it just built), else
/// [`default_fmu`]. A missing FMU, or one whose modelDescription GUID is not that of the
/// controller crate this test links (an FMU built from another port table), fails the test.
pub fn built_fmu() -> PathBuf {
    let path = std::env::var_os("PARCEL_LIFT_FMU").map_or_else(default_fmu, PathBuf::from);
    assert!(
        path.is_file(),
        "no FMU at {}: run `cargo xtask fmu` first (`cargo xtask test` builds it and passes it as PARCEL_LIFT_FMU)",
        path.display()
    );
    let import: Fmi2Import = fmi::import::from_path(&path).unwrap_or_else(|e| panic!("{} does not unpack: {e}", path.display()));
    let guid = &import.model_description().guid;
    assert_eq!(
        guid.as_str(),
        controller_fmu::fmi2::guid(),
        "{} is stale: its GUID is not the port table's; rebuild it with `cargo xtask fmu`",
        path.display()
    );
    path
}
