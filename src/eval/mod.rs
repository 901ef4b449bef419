//! Judging a trained model: [`report`] measures its pixel errors like the reference does (and
//! against a trivial baseline); [`smooth`] executes its motions in the simulator and measures how
//! flat the cloth gets ([`coverage`]).

#[cfg(feature = "learn")]
pub mod collect;
pub mod coverage;
pub mod report;
#[cfg(feature = "learn")]
mod run;
pub mod smooth;
pub mod supervisor;
#[cfg(feature = "learn")]
pub mod table;

#[cfg(feature = "learn")]
pub(crate) use run::first_cloths;
#[cfg(feature = "learn")]
pub use run::{evaluate, smooth, SmoothOptions, SmoothReport};
