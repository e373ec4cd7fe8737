//! Prints the FMU's modelDescription.xml (used by `cargo xtask fmu`).

fn main() {
    print!("{}", controller_fmu::fmi2::model_description());
}
