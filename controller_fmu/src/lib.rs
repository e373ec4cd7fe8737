//! The parcel-lift controller.
