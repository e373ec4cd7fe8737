//! The parcel-lift controller.

pub mod model;
