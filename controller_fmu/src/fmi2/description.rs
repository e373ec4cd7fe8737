//! `modelDescription.xml`, generated from the port table ([`crate::ports`]).
//!
//! The GUID is computed, not stored: the FNV-1a 128-bit hash of the model description rendered
//! with an empty `guid` attribute, formatted as `{8-4-4-4-12}`. The packaged XML (written by
//! `cargo xtask fmu` from [`model_description`]) and the check in `fmi2Instantiate`
//! ([`guid`]) run the same code, so they agree; any change of a variable, a start value, a
//! unit or the crate version changes the GUID.

use std::fmt::Write as _;
use std::sync::OnceLock;

use crate::control::Params;
use crate::ports::{Access, Causality, UNITS, variables};

/// The FMU's model identifier (and the name of its shared library).
pub const MODEL_IDENTIFIER: &str = "parcel_lift_controller";

/// The log categories: name and description. `logAll` enables every message.
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    ("logStatusWarning", "Warnings"),
    ("logStatusDiscard", "Discarded calls"),
    ("logStatusError", "Errors: every fmi2Error is explained here"),
    ("logStatusFatal", "Fatal errors"),
    ("logAll", "Every message"),
];

/// Default experiment: stop time (s).
const STOP_TIME: f64 = 8.0;

/// The model description (rendered once per process).
pub fn model_description() -> &'static str {
    static XML: OnceLock<String> = OnceLock::new();
    XML.get_or_init(|| render(guid()))
}

/// The FMU's GUID (see the module docs).
pub fn guid() -> &'static str {
    static GUID: OnceLock<String> = OnceLock::new();
    GUID.get_or_init(|| {
        let h = fnv1a_128(render("").as_bytes());
        let hex = format!("{h:032x}");
        format!("{{{}-{}-{}-{}-{}}}", &hex[0..8], &hex[8..12], &hex[12..16], &hex[16..20], &hex[20..32])
    })
}

fn fnv1a_128(bytes: &[u8]) -> u128 {
    const OFFSET: u128 = 0x6c62_272e_07bb_0142_62b8_2175_6295_c58d;
    const PRIME: u128 = 0x0000_0000_0100_0000_0000_0000_0000_013b;
    bytes.iter().fold(OFFSET, |h, &b| (h ^ u128::from(b)).wrapping_mul(PRIME))
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn render(guid: &str) -> String {
    let mut x = String::with_capacity(1 << 17);
    let step = Params::default().control_step;
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{MODEL_IDENTIFIER}" guid="{guid}" description="{}" generationTool="controller_fmu {}" variableNamingConvention="structured" numberOfEventIndicators="0">"#,
        escape("Two KUKA iiwa 14 arms lift a parcel by friction: force closure, hybrid force/position control and mass estimation (one controller for both arms)"),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"/>"#
    );
    x.push_str("  <UnitDefinitions>\n");
    for (name, [kg, m, s, rad]) in UNITS {
        let mut attrs = String::new();
        for (key, e) in [("kg", kg), ("m", m), ("s", s), ("rad", rad)] {
            if *e != 0 {
                let _ = write!(attrs, r#" {key}="{e}""#);
            }
        }
        let _ = writeln!(x, r#"    <Unit name="{}"><BaseUnit{attrs}/></Unit>"#, escape(name));
    }
    x.push_str("  </UnitDefinitions>\n  <LogCategories>\n");
    for (name, description) in LOG_CATEGORIES {
        let _ = writeln!(x, r#"    <Category name="{name}" description="{}"/>"#, escape(description));
    }
    x.push_str("  </LogCategories>\n");
    let _ = writeln!(x, r#"  <DefaultExperiment startTime="0.0" stopTime="{STOP_TIME:?}" stepSize="{step:?}"/>"#);
    x.push_str("  <ModelVariables>\n");
    for v in variables() {
        let port = v.port;
        let initial = if port.causality == Causality::Parameter { r#" initial="exact""# } else { "" };
        let _ = writeln!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{}" description="{}" causality="{}" variability="{}"{initial}>"#,
            escape(&v.name),
            v.vr,
            escape(&v.description),
            port.causality.as_str(),
            port.variability.as_str(),
        );
        let mut attrs = String::new();
        if let Some(start) = v.start() {
            let _ = write!(attrs, r#" start="{start}""#);
        }
        if let Some(unit) = port.unit {
            let _ = write!(attrs, r#" unit="{}""#, escape(unit));
        }
        if let Access::Integer { min, max, .. } = port.access {
            let _ = write!(attrs, r#" min="{min}" max="{max}""#);
        }
        let _ = writeln!(x, "      <{}{attrs}/>\n    </ScalarVariable>", port.access.type_name());
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    let outputs: Vec<_> = variables().iter().filter(|v| v.causality() == Causality::Output).collect();
    for v in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{}"/>"#, v.vr + 1);
    }
    x.push_str("    </Outputs>\n    <InitialUnknowns>\n");
    for v in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{}"/>"#, v.vr + 1);
    }
    x.push_str("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n");
    x
}
