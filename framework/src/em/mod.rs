//! The EM engine of the option model (Sect. 2.2): component tables, the structured scaled
//! forward–backward recursion, the M-step weight and target table, initialisation, the loop with
//! its observer hook, and the most likely option path.

pub mod batch;
pub mod engine;
pub mod estep;
mod fit;
pub mod forward_backward;
pub mod init;
pub(crate) mod lanes;
pub mod mstep;
pub mod prepared;
pub mod view;
pub mod viterbi;
pub mod warning;

pub use crate::tables::{OptionTables, TablesRef};
pub use batch::{BatchWorkspace, forward_backward_batch};
pub use engine::{
    EmObserver, EmOutcome, EmStart, Every, IterationReport, Silent, fit, run_em, run_em_prepared,
};
pub use estep::{
    EStep, OptionStats, e_step, e_step_into, most_likely_paths, posteriors, posteriors_into,
};
pub use forward_backward::{Posterior, forward_backward, forward_backward_into};
pub use init::{initialize, initialize_restart};
pub use mstep::{MStepReport, m_step};
pub use prepared::PreparedData;
pub use viterbi::{ViterbiPath, viterbi};
pub use warning::{EmWarning, data_warnings};
