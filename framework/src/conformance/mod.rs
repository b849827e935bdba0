//! The conformance kit (DESIGN §7): the checks every component kind, environment and weighter —
//! built-in or plugin — must pass. Public, so that plugin authors run it from their own tests.
//!
//! (Filled by issue 3 for components and issue 4 for environments; issue 5 adds weighters.)

pub mod weighter;
pub use weighter::{WeighterCheck, WeighterReport, check_registered_weighter, check_weighter};
