//! FMI 3.0 `modelDescription.xml`, generated from the same port table ([`crate::ports`]) as
//! the FMI 2.0 one. FMI 3.0 has array variables, so each [`Port`] is one variable here: a
//! vector port is a `Float64` (or `Boolean`) with a `<Dimension>`, named as the port
//! (`arm1.q`, `hybrid.kp`) where FMI 2.0 has one scalar per element (`arm1.q[1]`).
//! Value reference 0 is the independent variable `time`, port `k` of [`PORTS`] has `k + 1`.
//!
//! The instantiation token is computed as the FMI 2.0 GUID is: the FNV-1a 128-bit hash of the
//! description rendered with an empty token.

use std::fmt::Write as _;
use std::sync::OnceLock;

use crate::control::Params;
use crate::ports::{Access, Causality, PORTS, PortData, Port, Shape, UNITS};

/// The FMU's model identifier (and the name of its shared library): the one library exports
/// both the FMI 2.0 and the FMI 3.0 functions.
pub const MODEL_IDENTIFIER: &str = crate::fmi2::MODEL_IDENTIFIER;

/// The log categories: name and description.
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    ("logStatusWarning", "Warnings"),
    ("logStatusDiscard", "Discarded calls"),
    ("logStatusError", "Errors: every fmi3Error is explained here"),
    ("logStatusFatal", "Fatal errors"),
    ("logAll", "Every message"),
];

/// Value reference of the independent variable `time`.
pub const TIME_VR: u32 = 0;

/// Default experiment: stop time (s).
const STOP_TIME: f64 = 8.0;

/// The port of value reference `vr` (`None` for `time` and unknown references).
pub fn port(vr: u32) -> Option<&'static Port> {
    vr.checked_sub(1).and_then(|k| PORTS.get(k as usize))
}

/// The value reference of the port called `name`.
pub fn value_reference(name: &str) -> Option<u32> {
    PORTS.iter().position(|p| p.name == name).map(|k| k as u32 + 1)
}

/// The FMI 3.0 type of a port's access.
pub fn type_name(access: &Access) -> &'static str {
    match access {
        Access::Real { .. } => "Float64",
        Access::Integer { .. } => "Int32",
        Access::Boolean { .. } => "Boolean",
    }
}

/// The model description (rendered once per process).
pub fn model_description() -> &'static str {
    static XML: OnceLock<String> = OnceLock::new();
    XML.get_or_init(|| render(instantiation_token()))
}

/// The FMU's instantiation token (see the module docs).
pub fn instantiation_token() -> &'static str {
    static TOKEN: OnceLock<String> = OnceLock::new();
    TOKEN.get_or_init(|| {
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

/// The port's start value(s), space-separated (FMI 3.0 array syntax).
fn start(port: &Port) -> String {
    let d = PortData::default();
    let values: Vec<String> = (0..port.shape.count())
        .map(|k| match port.access {
            Access::Real { get, .. } => format!("{:?}", get(&d, k)),
            Access::Integer { get, .. } => get(&d, k).to_string(),
            Access::Boolean { get, .. } => get(&d, k).to_string(),
        })
        .collect();
    values.join(" ")
}

fn render(token: &str) -> String {
    let mut x = String::with_capacity(1 << 16);
    let step = Params::default().control_step;
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="{MODEL_IDENTIFIER}" instantiationToken="{token}" description="{}" generationTool="controller_fmu {}" variableNamingConvention="structured">"#,
        escape("Two KUKA iiwa 14 arms lift a parcel by friction: force closure, hybrid force/position control and mass estimation (one controller for both arms)"),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" hasEventMode="false" providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false"/>"#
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
    let _ = writeln!(
        x,
        r#"    <Float64 name="time" valueReference="{TIME_VR}" causality="independent" variability="continuous" unit="s" description="Simulation time: the communication point"/>"#
    );
    for (k, port) in PORTS.iter().enumerate() {
        let vr = k + 1;
        let mut attrs = format!(
            r#"name="{}" valueReference="{vr}" description="{}" causality="{}" variability="{}""#,
            escape(port.name),
            escape(&description(port)),
            port.causality.as_str(),
            port.variability.as_str(),
        );
        if let Some(unit) = port.unit {
            let _ = write!(attrs, r#" unit="{}""#, escape(unit));
        }
        if let Access::Integer { min, max, .. } = port.access {
            let _ = write!(attrs, r#" min="{min}" max="{max}""#);
        }
        if port.causality != Causality::Output {
            let _ = write!(attrs, r#" start="{}""#, start(port));
        }
        let ty = type_name(&port.access);
        match port.shape {
            Shape::Scalar => {
                let _ = writeln!(x, "    <{ty} {attrs}/>");
            }
            Shape::Array(elements) => {
                let _ = writeln!(x, "    <{ty} {attrs}>\n      <Dimension start=\"{}\"/>\n    </{ty}>", elements.len());
            }
        }
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    let outputs: Vec<usize> = PORTS.iter().enumerate().filter(|(_, p)| p.causality == Causality::Output).map(|(k, _)| k + 1).collect();
    for vr in &outputs {
        let _ = writeln!(x, r#"    <Output valueReference="{vr}"/>"#);
    }
    for vr in &outputs {
        let _ = writeln!(x, r#"    <InitialUnknown valueReference="{vr}"/>"#);
    }
    x.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    x
}

/// The port's description, with its elements' names for a vector port.
fn description(port: &Port) -> String {
    match port.shape {
        Shape::Scalar => port.description.to_string(),
        Shape::Array(elements) => format!("{} [{}]", port.description, elements.join(", ")),
    }
}
