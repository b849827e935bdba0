//! A per-state probability table: one categorical distribution over m outcomes for each of the n
//! states of a `Discrete(n)` input — the state of the `tabular` activation (outcomes: the K
//! options) and of the `tabular` sub-policy (outcomes: the m discrete actions).
//!
//! Fit (Eqs. 15 and 16, closed form): from weighted counts n_s(j) (the weights rescaled to their
//! mass), π(j|s) = (n_s(j) + c) / (n_s + m c), c = `pseudo_count`; a state with no weight keeps
//! its row. Parameters (for damping): the n × m probabilities, row by row. `perturb(scale)`
//! multiplies every probability by exp(scale · ε), ε ~ N(0, 1), and renormalises each row.
//!
//! Spec fields: `pseudo_count` (default 0.01 samples) and `probs` (n rows of m, as saved).

use nalgebra::DMatrix;
use optinf_framework::component::{ComponentContext, FitReport};
use optinf_framework::error::Result;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::{Value, json};

use crate::util::{check_size, check_state_indices, check_table, ln, set_table, state_indices};

/// The default pseudo-count c: 0.01 samples.
pub(crate) fn default_pseudo_count() -> f64 {
    0.01
}

/// Defines the public settings struct of a per-state table kind (`$name`, registered as `$kind`
/// in the family `$family`), whose saved `probs` are described by `$rows`. The two tabular
/// kinds share the fields, each with its own Rust type.
macro_rules! table_settings {
    ($(#[$doc:meta])* $name:ident, $family:ident, $kind:literal, $rows:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            /// The pseudo-count c added to every weighted count of the closed-form fit, in
            /// samples: a finite number ≥ 0. Default 0.01.
            #[serde(default = "crate::table::default_pseudo_count")]
            #[schemars(range(min = 0.0))]
            pub pseudo_count: f64,
            #[doc = concat!("The saved probabilities, ", $rows, " Optional: unfitted, every row is uniform.")]
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub probs: Option<Vec<Vec<f64>>>,
        }

        impl Default for $name {
            fn default() -> Self {
                $name {
                    pseudo_count: crate::table::default_pseudo_count(),
                    probs: None,
                }
            }
        }

        impl $name {
            /// The default settings with the pseudo-count c = `pseudo_count` samples.
            pub fn pseudo_count(pseudo_count: f64) -> Self {
                $name {
                    pseudo_count,
                    probs: None,
                }
            }
        }

        impl crate::kind_settings::CheckAs for $name {
            fn check_as(
                &self,
                place: &str,
                kind: &str,
            ) -> Result<(), optinf_framework::error::SpecError> {
                crate::kind_settings::check_pseudo_count(place, kind, self.pseudo_count)
            }
        }

        crate::kind_settings::kind_settings!($name, $family, $kind);
    };
}

pub(crate) use table_settings;

/// log π(j|s) lookups of a [`StateTable`] ([`StateTable::ln_lookup`]).
pub(crate) enum LnLookup<'a> {
    /// The n × m logarithms, row-major, and m.
    Table(Vec<f64>, usize),
    /// One logarithm per lookup.
    Direct(&'a StateTable),
}

impl LnLookup<'_> {
    /// log π(outcome | state), with log 0 = −∞.
    #[inline]
    pub(crate) fn get(&self, state: usize, outcome: usize) -> f64 {
        match self {
            LnLookup::Table(t, m) => t[state * m + outcome],
            LnLookup::Direct(table) => table.ln_prob(state, outcome),
        }
    }
}

/// One categorical distribution over `outcomes` per discrete state, with its pseudo-count.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StateTable {
    probs: Vec<Vec<f64>>,
    pseudo_count: f64,
}

impl StateTable {
    /// Uniform over `outcomes` in each of `states` states.
    pub(crate) fn uniform(states: usize, outcomes: usize, pseudo_count: f64) -> Self {
        StateTable {
            probs: vec![vec![1.0 / outcomes as f64; outcomes]; states],
            pseudo_count,
        }
    }

    /// The table of `states × outcomes` with the pseudo-count and saved `probs` of a spec, whose
    /// settings the caller has checked: the size limit and the saved table are checked here
    /// (spec errors naming `ctx.place` and `kind`); `what` names the table's shape in the size
    /// error, e.g. `"states × options"`.
    pub(crate) fn from_settings(
        pseudo_count: f64,
        probs: Option<Vec<Vec<f64>>>,
        ctx: &ComponentContext,
        kind: &str,
        what: &str,
        states: usize,
        outcomes: usize,
    ) -> Result<Self> {
        check_size(&ctx.place, kind, what, states, outcomes)?;
        let mut table = StateTable::uniform(states, outcomes, pseudo_count);
        if let Some(p) = probs {
            check_table(&ctx.place, kind, &p, states, outcomes)?;
            table.probs = p;
        }
        Ok(table)
    }

    /// The probability table, one row per state.
    pub(crate) fn probs(&self) -> &[Vec<f64>] {
        &self.probs
    }

    /// The number of outcomes m (0 for a table without states).
    pub(crate) fn outcomes(&self) -> usize {
        self.probs.first().map_or(0, Vec::len)
    }

    /// The state index of every row of a one-column batch; an input error naming `place` for
    /// anything but an integer in 0..n.
    pub(crate) fn states_of(&self, place: &str, phi: &DMatrix<f64>) -> Result<Vec<usize>> {
        state_indices(place, phi, self.probs.len())
    }

    /// Checks that every row of a one-column batch is a state index in 0..n (then `v as usize`
    /// is the state of each entry v); an input error naming `place` otherwise.
    pub(crate) fn check_states(&self, place: &str, phi: &DMatrix<f64>) -> Result<()> {
        check_state_indices(place, phi, self.probs.len())
    }

    /// log π(j|s), with log 0 = −∞.
    pub(crate) fn ln_prob(&self, state: usize, outcome: usize) -> f64 {
        ln(self.probs[state][outcome])
    }

    /// log π(j|s) for every row of `states` as a function of (row, outcome): from a table of the
    /// n × m logarithms when the batch has at least n rows (n · m logarithms instead of one per
    /// row and outcome), else one logarithm per lookup. Both give the same bits.
    pub(crate) fn ln_lookup(&self, rows: usize) -> LnLookup<'_> {
        if rows >= self.probs.len() {
            LnLookup::Table(
                self.probs.iter().flatten().map(|p| ln(*p)).collect(),
                self.outcomes(),
            )
        } else {
            LnLookup::Direct(self)
        }
    }

    /// The saved form: `{"pseudo_count": c, "probs": [[...], ...]}`.
    pub(crate) fn to_spec(&self) -> Value {
        json!({"pseudo_count": self.pseudo_count, "probs": self.probs})
    }

    /// The n × m probabilities, row by row.
    pub(crate) fn parameters(&self) -> Vec<f64> {
        self.probs.iter().flatten().copied().collect()
    }

    /// Free parameters: n (m − 1), every row summing to one.
    pub(crate) fn free_parameters(&self) -> usize {
        self.probs.iter().map(|r| r.len().saturating_sub(1)).sum()
    }

    /// Sets the probabilities from [`StateTable::parameters`]' layout (input errors name `place`).
    pub(crate) fn set_parameters(&mut self, place: &str, parameters: &[f64]) -> Result<()> {
        set_table(place, &mut self.probs, parameters)
    }

    /// The closed-form fit from weighted counts: every `(state, outcome, weight)` adds its
    /// weight to n_s(j), in the order given; then each state with a positive total gets
    /// π(j|s) = (n_s(j) + c) / (n_s + m c) and the others keep their rows. Reports `kept` when no
    /// state had weight. The caller has checked the indices.
    pub(crate) fn fit_counts(
        &mut self,
        counts: impl IntoIterator<Item = (usize, usize, f64)>,
    ) -> FitReport {
        let m = self.outcomes();
        let mut n = vec![vec![0.0; m]; self.probs.len()];
        for (s, j, w) in counts {
            n[s][j] += w;
        }
        let c = self.pseudo_count;
        let mut all_kept = true;
        for (row, n) in self.probs.iter_mut().zip(&n) {
            let total: f64 = n.iter().sum();
            if total <= 0.0 {
                continue;
            }
            all_kept = false;
            for (p, v) in row.iter_mut().zip(n) {
                *p = (v + c) / (total + m as f64 * c);
            }
        }
        if all_kept {
            FitReport::kept()
        } else {
            FitReport::closed_form()
        }
    }

    /// Multiplies every probability by exp(scale · ε), ε ~ N(0, 1), and renormalises each row.
    pub(crate) fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) {
        for row in &mut self.probs {
            for p in row.iter_mut() {
                let e: f64 = StandardNormal.sample(rng);
                *p *= (scale * e).exp();
            }
            let s: f64 = row.iter().sum();
            row.iter_mut().for_each(|p| *p /= s);
        }
    }
}
