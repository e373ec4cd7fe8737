//! The parcel-lift controller.

pub mod model;
pub mod control;
