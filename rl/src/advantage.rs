//! Q-values to RL weights (Sect. 3.1; `docs/algorithms.md#advantage-weights`):
//! w(s,a) = exp((Q(s,a) − V(s))/η), returned as log-weights (Q − V)/η.
//!
//! The baseline V(s) is a config enum ([`ValueBaseline`]):
//! * `max` (default): V(s) = max_a Q(s,a), so every weight is ≤ 1;
//! * `soft`: V(s) = η log Σ_a π_k(a|s) exp(Q(s,a)/η), so Σ_a π_k(a|s) w(s,a) = 1 (REPS-like);
//! * `mean`: V(s) = Σ_a π_k(a|s) Q(s,a).
//!
//! **π_k(a|s) for `soft` and `mean`** is estimated as the batch's empirical action frequencies in s
//! (count(s,a) / count(s) over the batch's steps). The hierarchical policy's action distribution in
//! s depends on the option active before the step (π(a|s) = Σ_o p(o|s,ō) π(a|s,o)), so it is not a
//! function of s alone; the on-policy batch frequencies are the marginal the batch was drawn from.
//! They need repeated states, so `soft` and `mean` require a `Discrete` observation space (checked
//! when the weighter is built).
//!
//! **Where the baseline matters.** exp(−V(s)/η) multiplies every sample of state s alike, so it
//! cancels in fits that normalise per state (tabular activation and terminations), but not in a
//! state-independent sub-policy (the grid worlds' `categorical`), whose fit pools the samples of
//! all states: there the few samples with the largest Q − V outweigh the rest. With `mean` their
//! weights can be far above 1 and pull every option towards the same action mix, which is why
//! `mean` does poorly on the grid worlds and the default is `max` (every weight ≤ 1).

use nalgebra::DMatrix;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The baseline V(s) subtracted from Q(s,a) (`docs/algorithms.md#advantage-weights`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ValueBaseline {
    /// V(s) = max_a Q(s,a) (weights ≤ 1).
    #[default]
    Max,
    /// V(s) = η log Σ_a π_k(a|s) exp(Q(s,a)/η) with π_k the batch's action frequencies in s.
    Soft,
    /// V(s) = Σ_a π_k(a|s) Q(s,a) with π_k the batch's action frequencies in s.
    Mean,
}

impl ValueBaseline {
    /// True for the baselines that need π_k(a|s), i.e. repeated (discrete) states.
    pub fn needs_action_frequencies(self) -> bool {
        !matches!(self, ValueBaseline::Max)
    }

    /// The name used in specs.
    pub fn name(self) -> &'static str {
        match self {
            ValueBaseline::Max => "max",
            ValueBaseline::Soft => "soft",
            ValueBaseline::Mean => "mean",
        }
    }
}

/// log w_i = (Q(s_i,a_i) − V(s_i))/η for every sample.
///
/// `q_rows` is `N × |A|` with row i = Q(s_i, ·); `actions[i]` = a_i. `states` gives the discrete
/// state index of every sample (needed by `soft` and `mean`, ignored by `max`), `n_states` its
/// range. Returns an error message when `soft`/`mean` is asked for without states.
pub fn advantage_log_weights(
    q_rows: &DMatrix<f64>,
    actions: &[usize],
    states: Option<(&[usize], usize)>,
    baseline: ValueBaseline,
    eta: f64,
) -> Result<Vec<f64>, String> {
    let n = q_rows.nrows();
    let na = q_rows.ncols();
    let mut out = Vec::with_capacity(n);
    match baseline {
        ValueBaseline::Max => {
            for (i, &a) in actions.iter().enumerate() {
                let v = q_rows.row(i).max();
                out.push((q_rows[(i, a)] - v) / eta);
            }
        }
        ValueBaseline::Soft | ValueBaseline::Mean => {
            let (states, ns) = states.ok_or_else(|| {
                format!(
                    "v = \"{}\" needs discrete states to estimate π_k(a|s); use v = \"max\"",
                    baseline.name()
                )
            })?;
            let mut counts = vec![0.0; ns * na];
            let mut totals = vec![0.0; ns];
            for (&s, &a) in states.iter().zip(actions) {
                counts[s * na + a] += 1.0;
                totals[s] += 1.0;
            }
            for (i, (&s, &a)) in states.iter().zip(actions).enumerate() {
                let pi = |b: usize| counts[s * na + b] / totals[s];
                let v = if baseline == ValueBaseline::Mean {
                    (0..na).map(|b| pi(b) * q_rows[(i, b)]).sum::<f64>()
                } else {
                    // η log Σ π exp(Q/η), shifted by the largest Q of an action with π > 0.
                    let m = (0..na)
                        .filter(|&b| pi(b) > 0.0)
                        .map(|b| q_rows[(i, b)])
                        .fold(f64::NEG_INFINITY, f64::max);
                    let s: f64 = (0..na)
                        .filter(|&b| pi(b) > 0.0)
                        .map(|b| pi(b) * ((q_rows[(i, b)] - m) / eta).exp())
                        .sum();
                    m + eta * s.ln()
                };
                out.push((q_rows[(i, a)] - v) / eta);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn baselines() {
        // Two samples in state 0 (actions 0 and 1), one in state 1 (action 1).
        let q = DMatrix::from_row_slice(3, 2, &[1.0, 3.0, 1.0, 3.0, 0.0, -2.0]);
        let a = [0, 1, 1];
        let s = [0, 0, 1];
        let max = advantage_log_weights(&q, &a, None, ValueBaseline::Max, 1.0).unwrap();
        assert_eq!(max, vec![-2.0, 0.0, -2.0]);
        let mean = advantage_log_weights(&q, &a, Some((&s, 2)), ValueBaseline::Mean, 2.0).unwrap();
        assert!((mean[0] - (1.0 - 2.0) / 2.0).abs() < 1e-15);
        assert!(mean[2].abs() < 1e-15); // π(1|1) = 1 → V = Q(1,1)
        let soft = advantage_log_weights(&q, &a, Some((&s, 2)), ValueBaseline::Soft, 1.0).unwrap();
        // Σ_a π(a|s) w(s,a) = 1 in state 0.
        let total = 0.5 * soft[0].exp() + 0.5 * soft[1].exp();
        assert!((total - 1.0).abs() < 1e-14, "{total}");
        assert!(advantage_log_weights(&q, &a, None, ValueBaseline::Soft, 1.0).is_err());
    }
}
