//! Numerical stress (issue 9): identical actions, single-step trajectories, 10^6 steps, one
//! option taking all the weight, degenerate RL weights, extreme feature scales, and REPS/HiREPS
//! on constant and huge returns. Every case checks that no output is NaN or infinite (parameters,
//! log-likelihoods, posteriors, predictions, the saved model JSON) and the specific behaviour the
//! docs promise (the variance floor, kept parameters, the warning that names the problem).
//!
//! Existing edge cases not repeated here: forward–backward alone on 10^6 steps of e^-500
//! likelihoods, one option and one step on hand-made tables, and impossible data as a typed error
//! (`framework/tests/forward_backward.rs`); a zero RL weight on one trajectory
//! (`tests/em_weights.rs`); a zero responsibility in the HiREPS dual (`rl/tests/duals.rs`).
//!
//! The files: `harness.rs` (EM settings, the continuous model and data builders, the finiteness
//! check), `em.rs` (EM on degenerate data and extreme feature scales), `rl.rs` (degenerate RL
//! weights, REPS and HiREPS), `cli.rs` (the warnings as the program prints and saves them).

#![allow(clippy::unwrap_used)]

#[path = "../common/mod.rs"]
mod common;

mod cli;
mod em;
mod harness;
mod rl;

/// Declares each test at the crate root, under the name it had when the suite was one file, so
/// that `cargo test --test stress -- --exact NAME` and test histories keep working; its body and
/// doc comment live in the module of its topic. A new test: a `pub fn` there, and a line here.
macro_rules! tests {
    ($($module:ident::$name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                $module::$name();
            }
        )*
    };
}

tests! {
    em::identical_actions_hold_the_variance_at_its_floor_and_warn,
    em::single_step_trajectories_fit_and_keep_the_terminations,
    em::a_million_steps_of_em_stay_finite_and_monotone,
    em::one_option_taking_all_the_weight_keeps_the_others_and_warns,
    em::features_of_magnitude_1e12_warn_and_stay_finite,
    em::features_of_scale_1e_12_warn_that_the_regularisers_dominate,
    rl::all_zero_rl_weights_skip_the_m_step_and_keep_every_parameter,
    rl::one_huge_rl_weight_and_the_rest_tiny_fit_one_effective_step,
    rl::reps_and_hireps_duals_on_constant_and_huge_returns,
    rl::reps_and_hireps_updates_on_constant_and_huge_returns,
    cli::the_cli_prints_each_warning_once_and_saves_it_with_the_model,
}
