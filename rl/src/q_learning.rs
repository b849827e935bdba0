//! `q_learning`: tabular Q-learning over the collected samples (Sect. 3.1, 5.2.1;
//! `docs/algorithms.md#q-learning`), then w = exp((Q(s,a) − V(s))/η)
//! (`docs/algorithms.md#advantage-weights`).
//!
//! The Q-table persists across calls (the weighter is stateful: the RL loop calls it once per
//! iteration with the new batch). Each call makes `sweeps` passes over the batch, trajectory after
//! trajectory, each in time order, applying
//!
//! ```text
//! Q(s_t,a_t) ← Q(s_t,a_t) + α [ r_t + γ (1 − done_t) max_a' Q(s_{t+1},a') − Q(s_t,a_t) ]
//! ```
//!
//! A step without a successor that is not terminal is skipped (see [`crate::transitions`]). The
//! log-weights are (Q(s_i,a_i) − V(s_i))/η with the table after the sweeps.
//!
//! Spec: `{"type": "q_learning", "alpha": 0.1, "gamma": 0.99, "q0": 0, "sweeps": 1, "eta": 1,
//! "v": "max"}` (all optional; defaults shown). Needs `Discrete` observation and action spaces.

use std::collections::BTreeMap;

use nalgebra::DMatrix;
use optinf_framework::data::Dataset;
use optinf_framework::error::{Error, Result};
use optinf_framework::registry::{Params, WeighterContext};
use optinf_framework::weighter::ModelView;
use optinf_framework::weighter::{RlWeights, Weighter};
use rand::Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::advantage::{ValueBaseline, advantage_log_weights};
use crate::transitions::Transitions;
use crate::{check_batch_spaces, discrete_size, invalid_params};
use optinf_framework::space::Space;

/// The settings of `q_learning` (validated by [`QLearningSettings::validate`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QLearningSettings {
    /// Step size α ∈ (0, 1].
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    /// Discount γ ∈ [0, 1].
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// Initial Q-value Q₀.
    #[serde(default)]
    pub q0: f64,
    /// Passes over each batch per call (≥ 1).
    #[serde(default = "default_sweeps")]
    pub sweeps: usize,
    /// Temperature η > 0 of the weights (the paper: 1).
    #[serde(default = "default_eta")]
    pub eta: f64,
    /// The baseline V(s).
    #[serde(default)]
    pub v: ValueBaseline,
}

fn default_alpha() -> f64 {
    0.1
}
pub(crate) fn default_gamma() -> f64 {
    0.99
}
fn default_sweeps() -> usize {
    1
}
pub(crate) fn default_eta() -> f64 {
    1.0
}

impl Default for QLearningSettings {
    fn default() -> Self {
        QLearningSettings {
            alpha: default_alpha(),
            gamma: default_gamma(),
            q0: 0.0,
            sweeps: default_sweeps(),
            eta: default_eta(),
            v: ValueBaseline::Max,
        }
    }
}

impl QLearningSettings {
    /// Checks every setting; the message says what to change. `place` is the spec place.
    pub fn validate(&self, place: &str) -> Result<()> {
        let bad = |m: String| Err(invalid_params(place, "q_learning", m));
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return bad(format!(
                "alpha = {} must be in (0, 1]; the paper's discrete experiments use 0.1",
                self.alpha
            ));
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad(format!(
                "gamma = {} must be in [0, 1] (default 0.99)",
                self.gamma
            ));
        }
        if !self.q0.is_finite() {
            return bad(format!("q0 = {} must be a finite number", self.q0));
        }
        if self.sweeps == 0 {
            return bad("sweeps = 0 would learn nothing; give at least 1".into());
        }
        if !(self.eta > 0.0 && self.eta.is_finite()) {
            return bad(format!(
                "eta = {} must be a positive number (the paper: 1)",
                self.eta
            ));
        }
        Ok(())
    }
}

/// Tabular Q-learning weighter.
#[derive(Debug, Clone)]
pub struct QLearning {
    settings: QLearningSettings,
    states: usize,
    actions: usize,
    q: DMatrix<f64>,
    place: String,
}

impl QLearning {
    /// A weighter for `Discrete(states)` × `Discrete(actions)`, Q ≡ q0.
    pub fn new(settings: QLearningSettings, states: usize, actions: usize) -> Result<Self> {
        settings.validate("q_learning")?;
        Ok(QLearning {
            q: DMatrix::from_element(states, actions, settings.q0),
            settings,
            states,
            actions,
            place: "weighter (q_learning)".into(),
        })
    }

    /// The registry factory.
    pub fn build(
        params: &Params<'_>,
        ctx: &WeighterContext,
    ) -> Result<Box<dyn optinf_framework::Weighter>> {
        let settings: QLearningSettings = params.parse()?;
        settings.validate(&ctx.place)?;
        let states = discrete_size(
            &ctx.observation_space,
            &ctx.place,
            "q_learning",
            "observation",
        )?;
        let actions = discrete_size(&ctx.action_space, &ctx.place, "q_learning", "action")?;
        let mut w = QLearning::new(settings, states, actions)?;
        w.place = format!("{} (q_learning)", ctx.place);
        Ok(Box::new(w))
    }

    /// The current Q-table (`states × actions`).
    pub fn q_table(&self) -> &DMatrix<f64> {
        &self.q
    }

    /// The settings.
    pub fn settings(&self) -> &QLearningSettings {
        &self.settings
    }

    /// Makes `sweeps` passes of the Q-learning rule over the transitions (no weights).
    pub fn learn(&mut self, tr: &Transitions) -> Result<()> {
        let (s, s2) = tr.discrete_states(self.states, &self.place)?;
        let a = tr.discrete_actions(&self.place)?;
        if let Some((i, &b)) = a.iter().enumerate().find(|(_, b)| **b >= self.actions) {
            return Err(optinf_framework::Error::input(
                &self.place,
                format!("action {i} is {b}, outside Discrete({})", self.actions),
            ));
        }
        let QLearningSettings { alpha, gamma, .. } = self.settings;
        let r = tr.rewards();
        for _ in 0..self.settings.sweeps {
            for i in 0..tr.len() {
                if !tr.has_target(i) {
                    continue;
                }
                let target = if tr.done()[i] {
                    r[i]
                } else {
                    r[i] + gamma * self.q.row(s2[i]).max()
                };
                let q = &mut self.q[(s[i], a[i])];
                *q += alpha * (target - *q);
            }
        }
        Ok(())
    }
}

impl Weighter for QLearning {
    fn kind(&self) -> &str {
        "q_learning"
    }

    fn weights(
        &mut self,
        batch: &Dataset,
        _model: &dyn ModelView,
        _rng: &mut dyn Rng,
    ) -> Result<RlWeights> {
        check_batch_spaces(
            batch,
            &Space::discrete(self.states),
            &Space::discrete(self.actions),
            &self.place,
        )?;
        let tr = Transitions::from_dataset(batch, &self.place)?;
        self.learn(&tr)?;
        let (s, _) = tr.discrete_states(self.states, &self.place)?;
        let a = tr.discrete_actions(&self.place)?;
        let q_rows = DMatrix::from_fn(tr.len(), self.actions, |i, b| self.q[(s[i], b)]);
        let lw = advantage_log_weights(
            &q_rows,
            a,
            Some((&s, self.states)),
            self.settings.v,
            self.settings.eta,
        )
        .map_err(|m| optinf_framework::Error::input(&self.place, m))?;
        let mut diagnostics = BTreeMap::new();
        diagnostics.insert("q_max".into(), self.q.max());
        diagnostics.insert("q_min".into(), self.q.min());
        Ok(RlWeights {
            log_weights: tr.split(&lw),
            posterior_power: 1.0,
            diagnostics,
        })
    }

    fn to_spec(&self) -> Value {
        serde_json::to_value(&self.settings).unwrap_or(Value::Null)
    }

    /// The Q-table, `{"q": [[Q(s, a) for a] for s]}`.
    fn state(&self) -> Value {
        let rows: Vec<Vec<f64>> = (0..self.q.nrows())
            .map(|s| self.q.row(s).iter().copied().collect())
            .collect();
        serde_json::json!({ "q": rows })
    }

    fn restore_state(&mut self, state: &Value) -> Result<()> {
        let rows: Vec<Vec<f64>> = serde_json::from_value(state["q"].clone())
            .map_err(|e| Error::input(&self.place, format!("checkpointed Q-table: {e}")))?;
        if rows.len() != self.states
            || rows
                .iter()
                .any(|r| r.len() != self.actions || r.iter().any(|v| !v.is_finite()))
        {
            return Err(Error::input(
                &self.place,
                format!(
                    "the checkpointed Q-table is not {} × {} finite values",
                    self.states, self.actions
                ),
            ));
        }
        for (s, r) in rows.iter().enumerate() {
            for (a, v) in r.iter().enumerate() {
                self.q[(s, a)] = *v;
            }
        }
        Ok(())
    }
}
