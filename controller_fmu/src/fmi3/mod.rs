//! The FMI 3.0 Co-Simulation shell around [`Controller`](crate::control::Controller), from the
//! same port table ([`crate::ports`]) as the FMI 2.0 one ([`crate::fmi2`]), in the same shared
//! library: the C functions ([`exports`]), one [`Instance`](instance::Instance) per
//! `fmi3InstantiateCoSimulation`, the state machine, saved and serialized FMU states
//! ([`state`]) and the model description ([`description`]). Vector ports are FMI 3.0 arrays.
//! All of this module's `unsafe` code is in [`exports`] and the logger call of [`instance`].
//!
//! Time: `fmi3DoStep(t, h)` runs the controller on the inputs set for `t` and its outputs are
//! the torques to hold over `[t, t + h]`, exactly as in FMI 2.0.

#![allow(non_snake_case, non_camel_case_types, non_upper_case_globals)]

pub mod description;
pub mod exports;
pub mod instance;
pub mod state;
pub mod types;

pub use description::{instantiation_token, model_description};
pub use exports::*;
pub use types::*;
