//! The FMI 2.0 Co-Simulation shell around [`Controller`](crate::control::Controller): the C
//! functions ([`exports`]), one [`Instance`](instance::Instance) per `fmi2Instantiate` (no
//! global mutable state: instances in several threads are independent), the state machine
//! (a mask of the legal states per function, as in Reference-FMUs), saved and serialized FMU
//! states ([`state`]) and the model description ([`description`]). The variables themselves
//! are declared in [`crate::ports`]. All of the crate's `unsafe` code is in this module.
//!
//! Time: `fmi2DoStep(t, h)` runs the controller on the inputs set for `t` (the FMU's time is
//! the communication point, there is no time variable) and its outputs are the torques to
//! hold over `[t, t + h]`.

#![allow(non_snake_case, non_camel_case_types, non_upper_case_globals)]

pub mod description;
pub mod exports;
pub mod instance;
pub mod state;
pub mod types;

pub use description::{MODEL_IDENTIFIER, guid, model_description};
pub use exports::*;
pub use types::*;
