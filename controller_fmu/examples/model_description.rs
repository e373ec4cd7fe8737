//! Prints the FMU's modelDescription.xml (used by `cargo xtask fmu`): FMI 2.0 by default or
//! with `--fmi2`, FMI 3.0 with `--fmi3`.

use std::process::ExitCode;

fn main() -> ExitCode {
    match std::env::args().nth(1).as_deref() {
        None | Some("--fmi2") => print!("{}", controller_fmu::fmi2::model_description()),
        Some("--fmi3") => print!("{}", controller_fmu::fmi3::model_description()),
        Some(other) => {
            eprintln!("model_description [--fmi2 | --fmi3]: unknown argument {other}");
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}
