//! Plant interface.
