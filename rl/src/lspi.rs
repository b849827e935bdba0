//! `lspi`: least-squares policy iteration (Lagoudakis & Parr 2003; `docs/algorithms.md#lspi`) on
//! the batch, then w = exp((Q(s,a) − V(s))/η) (Sect. 3.1; `docs/algorithms.md#advantage-weights`).
//!
//! ```text
//! w' ← 0
//! repeat:  w ← w';  w' ← LSTDQ(D, φ, γ, greedy(w))
//! until ‖w' − w‖₂ < ε_LSPI, or the greedy policy no longer changes on D, or it_max iterations
//! ```
//!
//! The same sample set is reused every iteration (off-policy); greedy ties go to the lowest action
//! index. Features:
//! * tabular (no `"features"` field): φ(s,a) = e_(s,a) over a `Discrete` observation space, solved
//!   by the exact structured solver [`lstdq_tabular`] (unless `"solver": "dense"`);
//! * `"features": "node"`: φ(s,a) = e_a ⊗ ψ(s) with ψ the named node of the model's feature
//!   graph, solved by [`lstdq_dense`].
//!
//! The weighter is stateless: each call runs LSPI from w = 0 on the batch it is given.
//!
//! Spec: `{"type": "lspi", "gamma": 0.99, "delta": 1e-6, "epsilon": 1e-5, "max_iterations": 20,
//! "features": null, "solver": "auto", "eta": 1, "v": "max"}` (all optional; defaults shown).

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};
use optinf_framework::data::Dataset;
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::registry::{Params, WeighterContext};
use optinf_framework::settings::{KindSettings, family};
use optinf_framework::space::Space;
use optinf_framework::weighter::ModelView;
use optinf_framework::weighter::{RlWeights, Weighter};
use rand::Rng;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::advantage::{ValueBaseline, advantage_log_weights};
use crate::lstdq::{
    DenseSamples, TabularSample, TabularStats, argmax, dense_q_rows, greedy_tabular, lstdq_dense,
    lstdq_tabular,
};
use crate::q_learning::{default_eta, default_gamma};
use crate::transitions::Transitions;
use crate::{check_batch_spaces, discrete_size, invalid_params};

/// The registered kind.
const KIND: &str = "lspi";

/// Which solver LSTDQ uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LstdqSolver {
    /// The structured exact solver for tabular features, the dense LU for feature nodes.
    #[default]
    Auto,
    /// Always the dense k × k LU (tabular features become e_a ⊗ e_s; for tests and small problems).
    Dense,
}

/// The settings of an `lspi` weighter: `{"type": "lspi", ...}`, every field optional; its
/// `check` refuses values out of range with what to write instead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LspiSettings {
    /// The discount γ of LSTDQ: in [0, 1) (γ = 1 leaves A singular on episodic data). Default
    /// 0.99.
    #[serde(default = "default_gamma")]
    #[schemars(range(min = 0.0), extend("exclusiveMaximum" = 1.0))]
    pub gamma: f64,
    /// The ridge δ of (A + δI) w = b, in the units of A: a finite number > 0. Default 1e-6.
    #[serde(default = "default_delta")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub delta: f64,
    /// LSPI stops when ‖w' − w‖₂ < `epsilon` (or the greedy policy no longer changes): a finite
    /// number ≥ 0. Default 1e-5.
    #[serde(default = "default_epsilon")]
    #[schemars(range(min = 0.0))]
    pub epsilon: f64,
    /// The most LSTDQ solves (policy evaluations) per call: an integer ≥ 1. Default 20.
    #[serde(default = "default_max_iterations")]
    #[schemars(range(min = 1))]
    pub max_iterations: usize,
    /// The feature node ψ of the model's feature graph, for φ(s, a) = e_a ⊗ ψ(s). Optional:
    /// absent, tabular one-hot (s, a) features over a `Discrete` observation space.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(length(min = 1))]
    pub features: Option<String>,
    /// Which LSTDQ solver: `auto` (the structured solver for tabular features, the dense LU for
    /// a feature node) or `dense` (always the dense LU). Default `auto`.
    #[serde(default)]
    pub solver: LstdqSolver,
    /// The temperature η of the weights w = exp((Q − V)/η), in reward units: a finite number
    /// > 0. Default 1 (the paper's).
    #[serde(default = "default_eta")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub eta: f64,
    /// The baseline V(s) subtracted from Q(s, a): `max` (every weight ≤ 1), `soft` or `mean`
    /// (both from the batch's action frequencies in s, so they need a `Discrete` observation
    /// space). Default `max`.
    #[serde(default)]
    pub v: ValueBaseline,
}

fn default_delta() -> f64 {
    1e-6
}
fn default_epsilon() -> f64 {
    1e-5
}
fn default_max_iterations() -> usize {
    20
}

impl Default for LspiSettings {
    fn default() -> Self {
        LspiSettings {
            gamma: default_gamma(),
            delta: default_delta(),
            epsilon: default_epsilon(),
            max_iterations: default_max_iterations(),
            features: None,
            solver: LstdqSolver::Auto,
            eta: default_eta(),
            v: ValueBaseline::Max,
        }
    }
}

impl LspiSettings {
    /// Checks every setting ([`KindSettings::check`]); the message says what to change.
    pub fn validate(&self, place: &str) -> Result<()> {
        Ok(self.check(place)?)
    }
}

impl KindSettings for LspiSettings {
    type Family = family::Weighter;
    const KIND: &'static str = KIND;

    /// γ ∈ [0, 1), δ > 0, ε ≥ 0, `max_iterations` ≥ 1, η > 0, and a non-empty node name.
    fn check(&self, place: &str) -> Result<(), SpecError> {
        let bad = |m: String| Err(invalid_params(place, KIND, m));
        if !(0.0..1.0).contains(&self.gamma) {
            return bad(format!(
                "gamma = {} must be in [0, 1) (default 0.99)",
                self.gamma
            ));
        }
        if !(self.delta > 0.0 && self.delta.is_finite()) {
            return bad(format!(
                "delta = {} must be positive (default 1e-6): it keeps A + δI non-singular",
                self.delta
            ));
        }
        if !(self.epsilon >= 0.0 && self.epsilon.is_finite()) {
            return bad(format!(
                "epsilon = {} must be ≥ 0 (default 1e-5)",
                self.epsilon
            ));
        }
        if self.max_iterations == 0 {
            return bad(
                "max_iterations = 0 would evaluate no policy; give at least 1 (default 20)".into(),
            );
        }
        if !(self.eta > 0.0 && self.eta.is_finite()) {
            return bad(format!(
                "eta = {} must be a positive number (the paper: 1)",
                self.eta
            ));
        }
        if self.features.as_deref() == Some("") {
            return bad(
                "features = \"\" names no node; remove the field for tabular features".into(),
            );
        }
        Ok(())
    }
}

/// What an LSPI run found.
#[derive(Debug, Clone, PartialEq)]
pub struct LspiResult {
    /// Q(s_i, ·) at every sample's state, `N × |A|`.
    pub q_rows: DMatrix<f64>,
    /// The weight vector (tabular: Q(s,a) at s·|A| + a; dense: Q(s,a) = Σ_j w[a·d + j] ψ_j(s)).
    pub w: DVector<f64>,
    /// LSTDQ solves.
    pub iterations: usize,
    /// True when ‖Δw‖ < ε or the policy stopped changing before `max_iterations`.
    pub converged: bool,
    /// The last ‖w' − w‖₂.
    pub last_change: f64,
}

/// LSPI with tabular features over `Discrete(states)` × `Discrete(actions)`.
pub fn lspi_tabular(
    tr: &Transitions,
    states: usize,
    actions: usize,
    settings: &LspiSettings,
    place: &str,
) -> Result<LspiResult> {
    let (s, s2) = tr.discrete_states(states, place)?;
    let a = tr.discrete_actions(place)?;
    if settings.solver == LstdqSolver::Dense {
        let psi = DMatrix::from_fn(tr.len(), states, |i, j| f64::from(u8::from(s[i] == j)));
        let next_psi = DMatrix::from_fn(tr.len(), states, |i, j| f64::from(u8::from(s2[i] == j)));
        let mut r = lspi_dense(tr, &psi, &next_psi, actions, settings, place)?;
        // Re-order w from e_a ⊗ e_s (a·|S| + s) to the tabular layout (s·|A| + a).
        r.w = DVector::from_fn(states * actions, |x, _| {
            r.w[(x % actions) * states + x / actions]
        });
        return Ok(r);
    }
    let samples: Vec<TabularSample> = (0..tr.len())
        .filter(|&i| tr.has_target(i))
        .map(|i| TabularSample {
            s: s[i],
            a: a[i],
            r: tr.rewards()[i],
            next: (!tr.done()[i]).then_some(s2[i]),
        })
        .collect();
    let stats = TabularStats::new(states, actions, &samples).map_err(|e| Error::input(place, e))?;
    let mut w = vec![0.0; states * actions];
    let mut policy = greedy_tabular(&w, states, actions);
    let mut warm: Option<Vec<f64>> = None;
    let mut iterations = 0;
    let mut converged = false;
    let mut last_change = f64::INFINITY;
    while iterations < settings.max_iterations {
        iterations += 1;
        let sol = lstdq_tabular(
            &stats,
            &policy,
            settings.gamma,
            settings.delta,
            warm.as_deref(),
        )
        .map_err(|e| Error::numerical(place, e))?;
        last_change = sol
            .w
            .iter()
            .zip(&w)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt();
        w = sol.w;
        warm = Some(sol.v);
        let next = greedy_tabular(&w, states, actions);
        let same = next == policy;
        policy = next;
        if last_change < settings.epsilon || same {
            converged = true;
            break;
        }
    }
    let q_rows = DMatrix::from_fn(tr.len(), actions, |i, b| w[s[i] * actions + b]);
    Ok(LspiResult {
        q_rows,
        w: DVector::from_vec(w),
        iterations,
        converged,
        last_change,
    })
}

/// LSPI with φ(s,a) = e_a ⊗ ψ(s): `psi` holds ψ(s_i), `next_psi` ψ(s'_i).
pub fn lspi_dense(
    tr: &Transitions,
    psi: &DMatrix<f64>,
    next_psi: &DMatrix<f64>,
    actions: usize,
    settings: &LspiSettings,
    place: &str,
) -> Result<LspiResult> {
    let a = tr.discrete_actions(place)?;
    if let Some((i, &b)) = a.iter().enumerate().find(|(_, b)| **b >= actions) {
        return Err(Error::input(
            place,
            format!("action {i} is {b}, outside Discrete({actions})"),
        ));
    }
    if psi.nrows() != tr.len() || next_psi.nrows() != tr.len() || psi.ncols() != next_psi.ncols() {
        return Err(Error::input(
            place,
            "feature matrices do not match the transitions",
        ));
    }
    if let Some(v) = psi.iter().chain(next_psi.iter()).find(|v| !v.is_finite()) {
        return Err(Error::input(
            place,
            format!("the LSPI features contain {v}; features must be finite"),
        ));
    }
    let include: Vec<bool> = (0..tr.len()).map(|i| tr.has_target(i)).collect();
    let bootstrap: Vec<bool> = (0..tr.len())
        .map(|i| tr.has_next()[i] && !tr.done()[i])
        .collect();
    let samples = DenseSamples {
        psi,
        next_psi,
        actions: a,
        rewards: tr.rewards(),
        include: &include,
        bootstrap: &bootstrap,
        n_actions: actions,
    };
    let d = psi.ncols();
    let greedy = |w: &DVector<f64>| -> Vec<usize> {
        let q = dense_q_rows(w, next_psi, actions);
        (0..tr.len())
            .map(|i| {
                let row: Vec<f64> = q.row(i).iter().copied().collect();
                argmax(&row)
            })
            .collect()
    };
    let mut w = DVector::zeros(actions * d);
    let mut policy = greedy(&w);
    let mut iterations = 0;
    let mut converged = false;
    let mut last_change = f64::INFINITY;
    while iterations < settings.max_iterations {
        iterations += 1;
        let w_new = lstdq_dense(&samples, &policy, settings.gamma, settings.delta);
        last_change = (&w_new - &w).norm();
        w = w_new;
        let next = greedy(&w);
        let same = (0..tr.len()).all(|i| !bootstrap[i] || next[i] == policy[i]);
        policy = next;
        if last_change < settings.epsilon || same {
            converged = true;
            break;
        }
    }
    Ok(LspiResult {
        q_rows: dense_q_rows(&w, psi, actions),
        w,
        iterations,
        converged,
        last_change,
    })
}

/// The LSPI weighter.
#[derive(Debug, Clone)]
pub struct Lspi {
    settings: LspiSettings,
    observation_space: Space,
    actions: usize,
    place: String,
}

impl Lspi {
    /// A weighter for the given spaces (tabular features need a `Discrete` observation space).
    pub fn new(
        settings: LspiSettings,
        observation_space: Space,
        actions: usize,
        place: &str,
    ) -> Result<Self> {
        settings.validate(place)?;
        if settings.features.is_none() {
            discrete_size(&observation_space, place, KIND, "observation").map_err(|_| {
                invalid_params(
                    place,
                    KIND,
                    format!(
                        "tabular features need a Discrete observation space, the environment's is {}; name a feature node with \"features\": \"node\"",
                        observation_space.describe()
                    ),
                )
            })?;
        }
        if settings.v.needs_action_frequencies() && !observation_space.is_discrete() {
            return Err(invalid_params(
                place,
                KIND,
                format!(
                    "v = \"{}\" estimates π_k(a|s) from the batch's action counts per state and needs a Discrete observation space (found {}); use v = \"max\"",
                    settings.v.name(),
                    observation_space.describe()
                ),
            )
            .into());
        }
        Ok(Lspi {
            settings,
            observation_space,
            actions,
            place: format!("{place} (lspi)"),
        })
    }

    /// The weighter that `settings` describe in the context `ctx`: a `Discrete` action space,
    /// then the settings' own checks ([`LspiSettings`]) and those against the observation
    /// space ([`Lspi::new`]); spec errors name the place and the field.
    pub fn from_settings(settings: LspiSettings, ctx: &WeighterContext) -> Result<Self> {
        let actions = discrete_size(&ctx.action_space, &ctx.place, KIND, "action")?;
        Lspi::new(settings, ctx.observation_space.clone(), actions, &ctx.place)
    }

    /// The untyped registry factory: the spec object's fields parsed as [`LspiSettings`], then
    /// [`Lspi::from_settings`].
    pub fn build(params: &Params<'_>, ctx: &WeighterContext) -> Result<Box<dyn Weighter>> {
        Ok(Box::new(Lspi::from_settings(params.parse()?, ctx)?))
    }

    /// The typed registry factory: [`Lspi::from_settings`], boxed.
    pub(crate) fn boxed(
        settings: LspiSettings,
        ctx: &WeighterContext,
    ) -> Result<Box<dyn Weighter>> {
        Ok(Box::new(Lspi::from_settings(settings, ctx)?))
    }

    /// The settings.
    pub fn settings(&self) -> &LspiSettings {
        &self.settings
    }

    /// Runs LSPI on a batch (the model supplies the feature node, if any).
    pub fn fit(&self, batch: &Dataset, model: &dyn ModelView) -> Result<(Transitions, LspiResult)> {
        check_batch_spaces(
            batch,
            &self.observation_space,
            &Space::discrete(self.actions),
            &self.place,
        )?;
        let tr = Transitions::from_dataset(batch, &self.place)?;
        let result = match &self.settings.features {
            None => {
                let n = self.observation_space.discrete_size().unwrap_or(0);
                lspi_tabular(&tr, n, self.actions, &self.settings, &self.place)?
            }
            Some(node) => {
                if model.observation_space() != batch.observation_space() {
                    return Err(Error::input(
                        &self.place,
                        format!(
                            "the model's observation space {} is not the batch's {}",
                            model.observation_space().describe(),
                            batch.observation_space().describe()
                        ),
                    ));
                }
                let node_place = format!("{}: features", self.place);
                let psi = model.node_features(node, tr.states(), &node_place)?;
                let next_psi = model.node_features(node, tr.next_states(), &node_place)?;
                lspi_dense(
                    &tr,
                    &psi,
                    &next_psi,
                    self.actions,
                    &self.settings,
                    &self.place,
                )?
            }
        };
        Ok((tr, result))
    }
}

impl Weighter for Lspi {
    fn kind(&self) -> &str {
        KIND
    }

    fn weights(
        &mut self,
        batch: &Dataset,
        model: &dyn ModelView,
        _rng: &mut dyn Rng,
    ) -> Result<RlWeights> {
        let (tr, res) = self.fit(batch, model)?;
        let a = tr.discrete_actions(&self.place)?;
        let states = match self.observation_space.discrete_size() {
            Some(n) => Some((tr.discrete_states(n, &self.place)?.0, n)),
            None => None,
        };
        let lw = advantage_log_weights(
            &res.q_rows,
            a,
            states.as_ref().map(|(s, n)| (s.as_slice(), *n)),
            self.settings.v,
            self.settings.eta,
        )
        .map_err(|m| Error::input(&self.place, m))?;
        let mut diagnostics = BTreeMap::new();
        diagnostics.insert("lspi_iterations".into(), res.iterations as f64);
        diagnostics.insert("lspi_converged".into(), f64::from(u8::from(res.converged)));
        diagnostics.insert("lspi_last_change".into(), res.last_change);
        diagnostics.insert("q_max".into(), res.q_rows.max());
        diagnostics.insert("q_min".into(), res.q_rows.min());
        Ok(RlWeights {
            log_weights: tr.split(&lw),
            posterior_power: 1.0,
            diagnostics,
        })
    }

    fn to_spec(&self) -> Value {
        serde_json::to_value(&self.settings).unwrap_or(Value::Null)
    }
}
