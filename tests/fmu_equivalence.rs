//! The FMU is the controller: the 5 kg / 0.2 m / 2 s adaptive episode through the packaged FMU
//! (`FmuBackend`, through the `fmi` crate) and through the native backend give the same
//! time series, column by column.
//!
//! Needs `target/fmu/parcel_lift_controller.fmu` (or `PARCEL_LIFT_FMU`); `cargo xtask test`
//! builds it before the cargo tests. Without it the test is skipped loudly, except under CI
//! (`CI` set), where it fails.

mod support;

use controller_fmu::control::Controller;
use mujoco_plant::MujocoPlant;
use parcel_lift::fmu_backend::FmuBackend;
use parcel_lift::master::{ControllerBackend, NativeBackend, Scenario, run_episode};
use parcel_lift::record::timeseries_csv;

/// The 5 kg / 0.2 m / 2 s adaptive case of the controller issue (also the benchmark's).
fn scenario() -> Scenario {
    parcel_lift::bench::bench_scenario()
}

fn csv(sc: &Scenario, backend: &mut dyn ControllerBackend) -> String {
    let mut plant = MujocoPlant::new(&sc.scene).expect("valid scene");
    let e = run_episode(&mut plant, backend, sc).expect("episode runs");
    assert!(e.summary.success, "{:?}", e.summary.failure);
    timeseries_csv(&e.samples)
}

/// Header and rows of a CSV of numbers.
fn parse(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = text.lines();
    let header = lines.next().expect("a header").split(',').map(str::to_string).collect();
    let rows = lines.map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap_or_else(|_| panic!("not a number: {x}"))).collect()).collect();
    (header, rows)
}

#[test]
fn fmu_and_native_give_the_same_time_series() {
    let Some(path) = support::built_fmu("fmu_and_native_give_the_same_time_series") else { return };
    let sc = scenario();
    let native = csv(&sc, &mut NativeBackend(Controller::new(sc.controller).expect("valid parameters")));
    let mut fmu = FmuBackend::load(&path, &sc.controller).expect("the FMU loads and initializes");
    let through_fmu = csv(&sc, &mut fmu);

    let (h_native, native) = parse(&native);
    let (h_fmu, through_fmu) = parse(&through_fmu);
    assert_eq!(h_native, h_fmu, "same columns");
    assert_eq!(native.len(), through_fmu.len(), "same number of rows");
    assert!(native.len() > 1000, "a whole episode: {} rows", native.len());
    let mut worst = (0.0f64, String::new());
    for (c, name) in h_native.iter().enumerate() {
        let diff = native
            .iter()
            .zip(&through_fmu)
            .map(|(a, b)| if a[c].is_nan() && b[c].is_nan() { 0.0 } else { (a[c] - b[c]).abs() })
            .fold(0.0, f64::max);
        assert!(diff <= 1e-12, "column {name}: max |native − FMU| = {diff:e}");
        if diff > worst.0 || worst.1.is_empty() {
            worst = (diff, name.clone());
        }
    }
    eprintln!("max |native − FMU| over {} columns × {} rows: {:e} ({})", h_native.len(), native.len(), worst.0, worst.1);
}

#[test]
fn the_fmus_refusal_comes_with_its_logged_message() {
    let Some(path) = support::built_fmu("the_fmus_refusal_comes_with_its_logged_message") else { return };
    let mut params = scenario().controller;
    params.force_closure.mu = -0.5;
    let err = FmuBackend::load(&path, &params).err().expect("a negative μ is refused");
    let text = format!("{err:#}");
    assert!(text.contains("fmi2ExitInitializationMode") && text.contains("force_closure.mu"), "{text}");
}
