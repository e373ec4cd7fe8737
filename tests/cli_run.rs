//! `parcel-lift run` through the built binary: bad input exits with code 2 and a message naming
//! the parameter, and writes nothing.

use std::process::Command;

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
