//! The conformance kit (`docs/plugins.md`, "Test it with the conformance kit"): the checks every
//! component kind, environment and weighter — built-in or plugin — must pass. Public, so that
//! plugin authors run it from their own tests.
//!
//! * [`component`]: feature maps, activations, terminations, sub-policies
//!   ([`check_feature_map`], [`check_activation`], [`check_termination`], [`check_sub_policy`])
//!   and the [`conformance_tests!`](crate::conformance_tests) macro;
//! * [`environment`]: the environment contract ([`check_environment`]);
//! * [`weighter`]: the weighter contract ([`check_weighter`], [`check_registered_weighter`]);
//! * [`report`]: the [`ConformanceReport`] every component check function returns;
//! * [`stats`]: the thresholds of the statistical checks.

pub mod component;
pub mod environment;
pub(crate) mod guard;
pub mod isolation;
pub mod plugin;
pub mod report;
pub mod stats;
pub mod weighter;

pub use component::{
    KitOptions, assert_send_sync, check_activation, check_activation_with, check_feature_map,
    check_feature_map_with, check_sub_policy, check_sub_policy_with, check_termination,
    check_termination_with, component_context, feature_context, random_rows,
};
pub use environment::{EnvironmentCheck, EnvironmentReport, check_environment};
pub use guard::{PROGRESS_PREFIX, report_progress_on_stderr};
pub use report::{Check, ConformanceReport};
pub use weighter::{WeighterCheck, WeighterReport, check_registered_weighter, check_weighter};
