//! The parcel-lift controller.

pub mod model;
pub mod control;
pub mod ports;
pub mod fmi2;
pub mod fmi3;
