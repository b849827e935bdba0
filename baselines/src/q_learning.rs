//! Tabular ε-greedy Q-learning over primitives and options (**\[STD\]**) and the settings of the
//! learner every baseline shares (`docs/algorithms.md#smdp-q-learning`).
//!
//! The table has one row per state and one column per choice: `0..4` the primitive actions,
//! `4 + k` option `k`. A column for an option is read only in states of its initiation set.
//!
//! ε-greedy: with probability `1 − ε` a uniformly random choice among the maximisers of
//! `Q(s, ·)` over the choices available in `s` (exact ties), with probability `ε` a uniformly
//! random available choice.

use optinf_framework::error::SpecError;
use rand::{Rng, RngExt};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::experience::N_ACTIONS;

/// How `Q(s, o)` of a new option starts in `s ∈ I_o` (**\[OURS\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum OptionQInit {
    /// `max_a Q(s, a)` over the primitives (default).
    #[default]
    MaxPrimitive,
    /// The learner's `q0`.
    Q0,
}

/// The settings of the tabular learner every baseline shares (`docs/algorithms.md#smdp-q-learning`;
/// the defaults are listed in `docs/algorithms.md#constants`): `"learner": {...}`, every field
/// optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct LearnerSettings {
    /// The step size α of the SMDP Q-learning rule: in (0, 1]. Default 0.1.
    #[schemars(range(max = 1.0), extend("exclusiveMinimum" = 0.0))]
    pub alpha: f64,
    /// The discount γ per primitive step: in [0, 1]. Default 0.99 (the proposed method's).
    #[schemars(range(min = 0.0, max = 1.0))]
    pub gamma: f64,
    /// The exploration probability ε of the ε-greedy choice: in [0, 1]. Default 0.1.
    #[schemars(range(min = 0.0, max = 1.0))]
    pub epsilon: f64,
    /// The initial value Q₀ of every Q(s, ·), in reward units: a finite number. Default 0.
    pub q0: f64,
    /// The safety cap k_max on the primitive steps of one option execution, an integer ≥ 1.
    /// Default 200 (**\[OURS\]**).
    #[schemars(range(min = 1))]
    pub k_max: usize,
    /// The episode cap T_max in primitive steps, an integer ≥ 1; an episode that reaches it
    /// counts T_max steps to goal. Default 10000 (**\[OURS\]**).
    #[schemars(range(min = 1))]
    pub t_max: usize,
    /// Also apply the one-step rule to every primitive executed inside an option ("Macro-Q").
    /// Default true (**\[OURS\]**).
    pub update_primitives_inside_options: bool,
    /// Intra-option Q-learning after every primitive transition. Default false (**\[OURS\]**).
    pub intra_option: bool,
    /// How `Q(s, o)` of a new option starts: `max_primitive` (max_a Q(s, a) over the
    /// primitives) or `q0`. Default `max_primitive` (**\[OURS\]**).
    pub option_q_init: OptionQInit,
}

impl Default for LearnerSettings {
    fn default() -> Self {
        LearnerSettings {
            alpha: 0.1,
            gamma: 0.99,
            epsilon: 0.1,
            q0: 0.0,
            k_max: 200,
            t_max: 10_000,
            update_primitives_inside_options: true,
            intra_option: false,
            option_q_init: OptionQInit::MaxPrimitive,
        }
    }
}

impl LearnerSettings {
    /// Checks every setting; `place` is the spec path (e.g. `baseline.learner`).
    pub fn validate(&self, place: &str) -> Result<(), SpecError> {
        let bad = |field: &str, message: String| {
            Err(SpecError::invalid(format!("{place}.{field}"), message))
        };
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return bad(
                "alpha",
                format!("{} must be in (0, 1] (default 0.1)", self.alpha),
            );
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad(
                "gamma",
                format!("{} must be in [0, 1] (default 0.99)", self.gamma),
            );
        }
        if !(0.0..=1.0).contains(&self.epsilon) {
            return bad(
                "epsilon",
                format!(
                    "{} must be a probability in [0, 1] (default 0.1)",
                    self.epsilon
                ),
            );
        }
        if !self.q0.is_finite() {
            return bad(
                "q0",
                format!("{} must be a finite number (default 0)", self.q0),
            );
        }
        if self.k_max == 0 {
            return bad(
                "k_max",
                "0 would stop every option before its first step; give at least 1 (default 200)"
                    .into(),
            );
        }
        if self.t_max == 0 {
            return bad(
                "t_max",
                "0 would end every episode before its first step; give at least 1 (default 10000)"
                    .into(),
            );
        }
        Ok(())
    }
}

/// The Q-table over states × choices (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct QTable {
    rows: Vec<Vec<f64>>,
    q0: f64,
}

impl QTable {
    /// `Q ≡ q0` over `cells` states and the four primitives.
    pub fn new(cells: usize, q0: f64) -> Self {
        QTable {
            rows: vec![vec![q0; N_ACTIONS]; cells],
            q0,
        }
    }

    /// Number of choices (4 + options).
    pub fn choices(&self) -> usize {
        self.rows.first().map_or(N_ACTIONS, Vec::len)
    }

    /// Adds a column for a new option: `init[s]` in the states `s` of `initiation`, `q0` elsewhere.
    pub fn add_option(&mut self, initiation: &[usize], rule: OptionQInit) {
        for row in &mut self.rows {
            row.push(self.q0);
        }
        for &s in initiation {
            if let Some(row) = self.rows.get_mut(s) {
                let v = match rule {
                    OptionQInit::MaxPrimitive => row[..N_ACTIONS]
                        .iter()
                        .copied()
                        .fold(f64::NEG_INFINITY, f64::max),
                    OptionQInit::Q0 => self.q0,
                };
                if let Some(last) = row.last_mut() {
                    *last = v;
                }
            }
        }
    }

    /// `Q(s, c)`.
    pub fn get(&self, s: usize, c: usize) -> f64 {
        self.rows[s][c]
    }

    /// `Q(s, c) ← Q(s, c) + α (target − Q(s, c))`.
    pub fn update(&mut self, s: usize, c: usize, alpha: f64, target: f64) {
        let q = &mut self.rows[s][c];
        *q += alpha * (target - *q);
    }

    /// The row of `s`.
    pub fn row(&self, s: usize) -> &[f64] {
        &self.rows[s]
    }

    /// `max_{c ∈ choices} Q(s, c)` (−∞ for no choices).
    pub fn max_over(&self, s: usize, choices: &[usize]) -> f64 {
        choices
            .iter()
            .map(|&c| self.rows[s][c])
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The ε-greedy choice among `choices` (module docs); `choices` must not be empty.
    pub fn epsilon_greedy(
        &self,
        s: usize,
        choices: &[usize],
        epsilon: f64,
        rng: &mut dyn Rng,
    ) -> usize {
        if rng.random::<f64>() < epsilon {
            return choices[rng.random_range(0..choices.len())];
        }
        let best = self.max_over(s, choices);
        let ties = choices.iter().filter(|&&c| self.rows[s][c] == best).count();
        let pick = if ties > 1 {
            rng.random_range(0..ties)
        } else {
            0
        };
        choices
            .iter()
            .copied()
            .filter(|&c| self.rows[s][c] == best)
            .nth(pick)
            .unwrap_or(choices[0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use optinf_framework::rng::seeded;

    #[test]
    fn ties_are_broken_uniformly_and_epsilon_explores() {
        let mut q = QTable::new(1, 0.0);
        q.update(0, 3, 1.0, -1.0);
        let mut rng = seeded(5, 0);
        let mut counts = [0usize; 4];
        for _ in 0..30_000 {
            counts[q.epsilon_greedy(0, &[0, 1, 2, 3], 0.0, &mut rng)] += 1;
        }
        assert_eq!(counts[3], 0);
        for &c in &counts[..3] {
            assert!((c as f64 / 30_000.0 - 1.0 / 3.0).abs() < 0.02, "{counts:?}");
        }
        let mut counts = [0usize; 4];
        for _ in 0..40_000 {
            counts[q.epsilon_greedy(0, &[0, 1, 2, 3], 1.0, &mut rng)] += 1;
        }
        assert!((counts[3] as f64 / 40_000.0 - 0.25).abs() < 0.02);
    }

    #[test]
    fn option_columns_start_at_the_best_primitive() {
        let mut q = QTable::new(2, 0.0);
        q.update(0, 1, 1.0, 5.0);
        q.add_option(&[0], OptionQInit::MaxPrimitive);
        assert_eq!(q.get(0, 4), 5.0);
        assert_eq!(q.get(1, 4), 0.0);
        assert_eq!(q.choices(), 5);
    }

    #[test]
    fn invalid_settings_name_the_field() {
        let s = LearnerSettings {
            epsilon: 2.0,
            ..LearnerSettings::default()
        };
        let e = s.validate("baseline.learner").unwrap_err().to_string();
        assert!(e.contains("baseline.learner.epsilon"), "{e}");
        assert!(LearnerSettings::default().validate("x").is_ok());
    }
}
