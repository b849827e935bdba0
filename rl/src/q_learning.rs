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
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::registry::{Params, WeighterContext};
use optinf_framework::settings::{KindSettings, family};
use optinf_framework::weighter::ModelView;
use optinf_framework::weighter::{RlWeights, Weighter};
use rand::Rng;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::advantage::{ValueBaseline, advantage_log_weights};
use crate::transitions::Transitions;
use crate::{check_batch_spaces, discrete_size, invalid_params};
use optinf_framework::space::Space;

/// The registered kind.
const KIND: &str = "q_learning";

/// The settings of a `q_learning` weighter: `{"type": "q_learning", ...}`, every field
/// optional; its `check` refuses values out of range with what to write instead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct QLearningSettings {
    /// The step size α of the Q-learning rule: in (0, 1]. Default 0.1 (the paper's discrete
    /// experiments).
    #[serde(default = "default_alpha")]
    #[schemars(range(max = 1.0), extend("exclusiveMinimum" = 0.0))]
    pub alpha: f64,
    /// The discount γ of the target r + γ max_a' Q(s', a'): in [0, 1]. Default 0.99.
    #[serde(default = "default_gamma")]
    #[schemars(range(min = 0.0, max = 1.0))]
    pub gamma: f64,
    /// The initial value Q₀ of every Q(s, a), in reward units: a finite number. Default 0.
    #[serde(default)]
    pub q0: f64,
    /// The passes of the Q-learning rule over each batch per call: an integer ≥ 1. Default 1.
    #[serde(default = "default_sweeps")]
    #[schemars(range(min = 1))]
    pub sweeps: usize,
    /// The temperature η of the weights w = exp((Q − V)/η), in reward units: a finite number
    /// > 0. Default 1 (the paper's).
    #[serde(default = "default_eta")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub eta: f64,
    /// The baseline V(s) subtracted from Q(s, a): `max` (every weight ≤ 1), `soft` or `mean`
    /// (both from the batch's action frequencies in s). Default `max`.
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
    /// Checks every setting ([`KindSettings::check`]); the message says what to change.
    /// `place` is the spec place.
    pub fn validate(&self, place: &str) -> Result<()> {
        Ok(self.check(place)?)
    }
}

impl KindSettings for QLearningSettings {
    type Family = family::Weighter;
    const KIND: &'static str = KIND;

    /// α ∈ (0, 1], γ ∈ [0, 1], Q₀ finite, `sweeps` ≥ 1, η > 0 finite.
    fn check(&self, place: &str) -> Result<(), SpecError> {
        let bad = |m: String| Err(invalid_params(place, KIND, m));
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

    /// The weighter that `settings` describe in the context `ctx`: the settings' own checks
    /// ([`QLearningSettings`]), then `Discrete` observation and action spaces; spec errors
    /// name the place and the field.
    pub fn from_settings(settings: QLearningSettings, ctx: &WeighterContext) -> Result<Self> {
        settings.validate(&ctx.place)?;
        let states = discrete_size(&ctx.observation_space, &ctx.place, KIND, "observation")?;
        let actions = discrete_size(&ctx.action_space, &ctx.place, KIND, "action")?;
        let mut w = QLearning::new(settings, states, actions)?;
        w.place = format!("{} ({KIND})", ctx.place);
        Ok(w)
    }

    /// The untyped registry factory: the spec object's fields parsed as
    /// [`QLearningSettings`], then [`QLearning::from_settings`].
    pub fn build(params: &Params<'_>, ctx: &WeighterContext) -> Result<Box<dyn Weighter>> {
        Ok(Box::new(QLearning::from_settings(params.parse()?, ctx)?))
    }

    /// The typed registry factory: [`QLearning::from_settings`], boxed.
    pub(crate) fn boxed(
        settings: QLearningSettings,
        ctx: &WeighterContext,
    ) -> Result<Box<dyn Weighter>> {
        Ok(Box::new(QLearning::from_settings(settings, ctx)?))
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
        KIND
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
