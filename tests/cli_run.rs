//! `parcel-lift run` through its command line: bad input exits with code 2 naming the parameter
//! and writes nothing; numbers with a leading minus; refused conflicts; the FMU found from
//! outside the checkout.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn parcel_lift(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_parcel-lift")).current_dir(dir).args(args).env_remove("PARCEL_LIFT_FMU").output().expect("runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("parcel-lift-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn numbers_with_a_leading_minus_reach_the_checks() {
    let dir = temp_dir("minus");
    // Each parses, and is then refused by the scenario's own check, which names the field.
    for (args, field) in [
        (&["--com", "-0.2,0,0"][..], "parcel_com_offset[0]"),
        (&["--com", "-0.075,0,0", "--mass", "-1"], "parcel_mass"),
        (&["--size", "-0.2"], "parcel_size[0]"),
        (&["--mu", "-0.5"], "mu"),
        (&["--controller-mu", "-0.5"], "force_closure.mu"),
        (&["--control-rate", "-240"], "--control-rate"),
    ] {
        let o = parcel_lift(&dir, &[&["run", "--controller", "native"], args].concat());
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(field) && !err.contains("unexpected argument"), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_conflicting_pair_is_refused_naming_both_keys() {
    let dir = temp_dir("conflict");
    std::fs::write(dir.join("s.toml"), "[scene]\nbase_half_spacing = 0.8\n[controller]\nbase_half_spacing = 0.78\n").unwrap();
    let o = parcel_lift(&dir, &["run", "--controller", "native", "--scenario", "s.toml"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("controller.base_half_spacing") && err.contains("scene.base_half_spacing"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A short schedule: the point of the runs below is what they read and write, not the lift.
const SHORT: &str = "settle_time = 0.0\n[controller.schedule]\npregrasp_duration = 0.1\napproach_duration = 0.05\n\
                     squeeze_duration = 0.05\nrelease_duration = 0.05\nretreat_duration = 0.05\n\
                     [controller.trajectory]\nduration = 0.05\n";

#[test]
fn a_belief_in_the_scenario_file_is_kept_and_reported_beside_the_world() {
    let dir = temp_dir("belief");
    std::fs::write(dir.join("s.toml"), format!("{SHORT}[controller.force_closure]\nmu = 0.6\n")).unwrap();
    let o = parcel_lift(&dir, &["run", "--controller", "native", "--scenario", "s.toml", "--mu", "1.1", "--controller-mu-torsion", "0.015", "--out", "out"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("out/summary.json")).unwrap()).unwrap();
    assert_eq!((summary["world"]["mu"].as_f64(), summary["belief"]["mu"].as_f64()), (Some(1.1), Some(0.6)), "{summary}");
    assert_eq!((summary["world"]["mu_torsion_m"].as_f64(), summary["belief"]["mu_torsion_m"].as_f64()), (Some(0.02), Some(0.015)));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_fmu_is_found_beside_the_binary_from_any_directory() {
    let dir = temp_dir("fmu");
    let o = Command::new(env!("CARGO_BIN_EXE_parcel-lift"))
        .current_dir(&dir)
        .args(["run", "--out", "out"])
        .env("PARCEL_LIFT_FMU", "/no/such/controller.fmu")
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("/no/such/controller.fmu") && err.contains("PARCEL_LIFT_FMU"), "{err}");

    // target/<profile>/parcel-lift finds target/fmu/ (where `cargo xtask fmu` writes it).
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_parcel-lift"));
    let beside = exe.parent().unwrap().join("../fmu/parcel_lift_controller.fmu");
    assert!(beside.is_file(), "no FMU beside the binary at {}: run `cargo xtask fmu` first", beside.display());
    std::fs::write(dir.join("short.toml"), SHORT).unwrap();
    let o = parcel_lift(&dir, &["run", "--scenario", "short.toml", "--out", "out", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("out/summary.json")).unwrap()).unwrap();
    assert!(summary["sim_time_s"].as_f64().unwrap() > 0.1, "{summary}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_exits_with_code_2_naming_the_parameter() {
    let out = std::env::temp_dir().join(format!("parcel-lift-cli-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let scenario = out.with_extension("toml");
    std::fs::write(&scenario, "[scene]\nparcel_mass = 5.0\nparcel_sise = [0.2, 0.2, 0.2]\n").unwrap();
    let scenario = scenario.to_str().unwrap().to_string();
    for (args, needle) in [
        (&["--mass", "-1"][..], "mass"),
        (&["--mass", "NaN"], "mass"),
        (&["--size", "0.2,0.3"], "--size"),
        (&["--size", "0"], "size"),
        (&["--com", "0.5,0,0"], "com"),
        (&["--com", "0,0"], "--com"),
        (&["--start-x", "0.6"], "reach"),
        (&["--duration", "0"], "duration"),
        (&["--mu", "-0.2"], "mu"),
        (&["--control-rate", "0"], "--control-rate"),
        (&["--control-rate", "250"], "whole number"),
        (&["--scenario", "/nonexistent/scenario.toml"], "cannot read"),
        (&["--scenario", scenario.as_str()], "parcel_sise"),
    ] {
        let output = Command::new(env!("CARGO_BIN_EXE_parcel-lift"))
            .args(["run", "--controller", "native", "--out"])
            .arg(&out)
            .args(args)
            .output()
            .expect("runs parcel-lift");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.to_lowercase().contains(&needle.to_lowercase()), "{args:?}: the message should name {needle:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?}: wrote {}", out.display());
    }
    std::fs::remove_file(&scenario).unwrap();
}
