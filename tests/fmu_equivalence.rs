//! The FMU is the controller: the 5 kg / 0.2 m / 2 s adaptive episode through the packaged FMU
//! (`FmuBackend`, through the `fmi` crate) and through the native backend give the same
//! time series, column by column.
//!
//! Needs the built FMU (`PARCEL_LIFT_FMU`, which `cargo xtask test` sets to the FMU it has just
//! built, else `$CARGO_TARGET_DIR/fmu/` or `target/fmu/`); without it the tests fail.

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

/// The first cell where two CSV texts differ: (row, column name, left, right).
fn first_difference<'a>(a: &'a str, b: &'a str) -> Option<(usize, &'a str, &'a str, &'a str)> {
    let header: Vec<&str> = a.lines().next().unwrap_or("").split(',').collect();
    for (row, (la, lb)) in a.lines().zip(b.lines()).enumerate() {
        for (c, (x, y)) in la.split(',').zip(lb.split(',')).enumerate() {
            if x != y {
                return Some((row, header.get(c).copied().unwrap_or("?"), x, y));
            }
        }
    }
    None
}

#[test]
fn fmu_and_native_give_the_same_time_series() {
    let path = support::built_fmu();
    let sc = scenario();
    let native = csv(&sc, &mut NativeBackend(Controller::new(sc.controller).expect("valid parameters")));
    let mut fmu = FmuBackend::load(&path, &sc.controller).expect("the FMU loads and initializes");
    let through_fmu = csv(&sc, &mut fmu);

    // The CSV prints every f64 in its shortest round-trip form: equal text is equal bits, and a
    // NaN on one side only is a difference.
    assert!(native.lines().count() > 1000, "a whole episode: {} rows", native.lines().count());
    assert_eq!(native.lines().count(), through_fmu.lines().count(), "same number of rows");
    if let Some((row, column, a, b)) = first_difference(&native, &through_fmu) {
        panic!("native and FMU differ first at row {row}, column {column}: {a} against {b}");
    }
    assert!(native == through_fmu, "the texts differ beyond their common cells");
}

#[test]
fn the_fmus_refusal_comes_with_its_logged_message() {
    let path = support::built_fmu();
    let mut params = scenario().controller;
    params.force_closure.mu = -0.5;
    let err = FmuBackend::load(&path, &params).err().expect("a negative μ is refused");
    let text = format!("{err:#}");
    assert!(text.contains("fmi2ExitInitializationMode") && text.contains("force_closure.mu"), "{text}");
}
