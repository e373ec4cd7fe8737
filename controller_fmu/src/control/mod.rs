//! The controllers of thesis chapter 3 and §4.1, and the step function that runs them.
//!
//! | thesis | module |
//! | --- | --- |
//! | 3.3–3.8 force closure | [`force_closure`] |
//! | 3.21–3.31 hybrid force/position | [`hybrid`] |
//! | 3.32–3.41, 4.1 mass estimator | [`estimator`] |
//! | §4.1 joint-space move | [`joint_space`] |
//! | §4.2.2 trajectory | [`trajectory`] |
//! | phases, failure detection | [`supervisor`] |
//! | the step function | [`controller`] |

pub mod controller;
pub mod estimator;
pub mod force_closure;
pub mod hybrid;
pub mod joint_space;
pub mod params;
pub mod supervisor;
pub mod trajectory;

pub use controller::{Controller, Inputs, Outputs};
pub use params::{ChainMode, ParamError, Params, SqueezeMass};
pub use supervisor::{Failure, Phase};
