//! `parcel-lift inspect` through the built binary: the JSON's keys and shapes, and exit code 2
//! for bad input.

use std::process::{Command, Output};

fn inspect(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_parcel-lift")).arg("inspect").args(args).output().expect("runs parcel-lift")
}

fn shape(v: &serde_json::Value) -> (usize, usize) {
    let rows = v.as_array().expect("an array of rows");
    let cols = rows[0].as_array().expect("a row").len();
    assert!(rows.iter().all(|r| r.as_array().unwrap().len() == cols && r.as_array().unwrap().iter().all(|x| x.is_f64())));
    (rows.len(), cols)
}

#[test]
fn json_has_the_keys_and_shapes() {
    // A first angle below zero must not be taken for a flag.
    for (extra, n) in [(&[][..], 7), (&["--lock-a3"][..], 6)] {
        let mut args = vec!["--q", "-0.1,0.5,0,-1.2,0.3,0.9,0", "--qd", "0.1,0,0,0.2,0,0,0.3", "--json"];
        args.extend_from_slice(extra);
        let out = inspect(&args);
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["coriolis", "fk", "gravity", "jacobian_body", "lambda", "mass_matrix", "sigma_min"]);
        assert_eq!(shape(&v["fk"]), (4, 4));
        assert_eq!(shape(&v["jacobian_body"]), (6, n));
        assert_eq!(shape(&v["mass_matrix"]), (n, n));
        assert_eq!(shape(&v["lambda"]), (6, 6));
        for key in ["gravity", "coriolis"] {
            assert_eq!(v[key].as_array().unwrap().len(), n, "{key}");
        }
        assert!(v["sigma_min"].as_f64().unwrap() > 0.0);
        assert_eq!(v["fk"][3], serde_json::json!([0.0, 0.0, 0.0, 1.0]));
    }
}

#[test]
fn human_output_by_default() {
    let out = inspect(&["--q", "0.1,0.5,0,-1.2,0.3,0.9,0"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("T_sb") && text.contains("σ_min"), "{text}");
}

#[test]
fn bad_input_exits_with_code_2() {
    for args in [
        &["--q", "1,2,3"][..],
        &["--q", "0,NaN,0,0,0,0,0"],
        &["--q", "0,0,0,2.5,0,0,0"],
        &["--q", "0,0,0.2,0,0,0,0", "--lock-a3"],
    ] {
        let out = inspect(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?}");
    }
    let stderr = String::from_utf8(inspect(&["--q", "0,0,0,2.5,0,0,0"]).stderr).unwrap();
    assert!(stderr.contains("A4"), "{stderr}");
}
