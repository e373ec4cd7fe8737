//! Errors shared by the CLI's subcommands.

/// An error in the user's input (a flag's value, a scenario file): the CLI exits with code 2.
///
/// Subcommands return it inside [`anyhow::Error`]; `main` finds it with
/// `e.downcast_ref::<InputError>()`.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);
