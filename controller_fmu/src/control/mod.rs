//! The controllers of thesis chapter 3 and §4.1, and the step function that runs them.
//!
//! | thesis | module |
//! | --- | --- |
//! | 3.3–3.8 force closure: squeeze mass, eq. 3.4 and its torsional and slip extensions, x loop, split | [`force_closure`] |
//! | the spin and slip loops' state (extensions of §3.2) | [`grip`] |
//! | 3.21–3.31 hybrid force/position, constraint A, projection P | [`hybrid`] |
//! | the chains it runs on: locked A3 with its coupling, all seven with a posture task; hold | [`chain`] |
//! | 3.32–3.41, 4.1 mass estimator: payload regressor, residual, gate, samples, filter | [`estimator`] |
//! | 3.40–3.41 the payload in M̂ and ĝ, one arm's model at its state | [`arm_eval`] |
//! | §4.1 joint-space move | [`joint_space`] |
//! | §4.2.2 the parcel's path | [`trajectory`] |
//! | the parcel's reference per phase, each arm's task-space target | [`reference`] |
//! | the parcel's pose from a noisy, slow, late sensor | [`observer`] |
//! | phases, failure detection | [`supervisor`] |
//! | the carry's speed governor | [`governor`] |
//! | models, pre-grasp configurations, tool pitch, timeline, reach checks | [`plan`] |
//! | the typed inputs and outputs | [`io`] |
//! | the step function: the stages in order, one [`State`] | [`controller`] |

pub mod arm_eval;
pub mod chain;
pub mod controller;
pub mod estimator;
pub mod force_closure;
pub mod governor;
pub mod grip;
pub mod hybrid;
pub mod io;
pub mod joint_space;
pub mod observer;
pub mod params;
pub mod plan;
pub mod reference;
pub mod serde_matrix;
pub mod supervisor;
pub mod timing;
pub mod trajectory;

pub use controller::{Controller, State};
pub use force_closure::SqueezeMass;
pub use io::{Inputs, N_JOINTS, Outputs};
pub use params::{ChainMode, ParamError, Params};
pub use supervisor::{Failure, Phase, Timeline};
pub use timing::{TimingLimits, TimingMode};
