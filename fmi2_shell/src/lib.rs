//! The FMI 2.0 Co-Simulation shell that both parcel-lift FMUs (the controller and the MuJoCo
//! plant) are built on, as in Reference-FMUs: the C types ([`types`]), a port table generic over
//! the model's data ([`variables`]), the model description and GUID generated from it
//! ([`description`]), one [`Instance`](instance::Instance) per `fmi2Instantiate` with the call-
//! state mask, the logger and the value-reference dispatch around a [`Model`](instance::Model),
//! and the C functions' bodies ([`exports`]), exported by each FMU with [`export_fmi2!`].
//! All `unsafe` code of an FMU's FMI 2.0 interface is here, but for each port table's promise
//! that its Reals' places are fields of its data ([`RealPlace::new`]).

#![allow(non_snake_case, non_camel_case_types, non_upper_case_globals)]

pub mod description;
pub mod exports;
pub mod instance;
pub mod types;
pub mod variables;

pub use description::{Description, LOG_CATEGORIES, guid_of};
pub use instance::{Instance, Mode, Model, mask, read_resource, resource_directory};
pub use variables::{Access, Causality, Port, RealPlace, RealSlots, Shape, Variability, Variable, first_non_finite_input, flatten};
