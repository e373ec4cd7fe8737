//! Shared by the integration tests that use the packaged FMU.

use std::path::PathBuf;

use parcel_lift::fmu_backend::DEFAULT_FMU;

/// The built FMU (`PARCEL_LIFT_FMU` or `target/fmu/…`), or `None` with a loud note when it has
/// not been built; under CI (`CI` set) a missing FMU fails the test instead.
pub fn built_fmu(test: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PARCEL_LIFT_FMU")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(DEFAULT_FMU), PathBuf::from);
    if path.is_file() {
        return Some(path);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "no FMU at {} under CI: `cargo xtask test` builds it first (`cargo xtask fmu`)",
        path.display()
    );
    eprintln!("\n!!!!!!!! SKIPPED {test}: no FMU at {} — run `cargo xtask fmu` !!!!!!!!\n", path.display());
    None
}
