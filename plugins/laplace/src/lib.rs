//! # optinf tutorial plugin: `laplace/constant`
//!
//! The plugin that `docs/plugins.md` builds step by step. The guide shows the parts of this file
//! between its `guide:` lines, and `tests/guide.rs` checks that they agree byte for byte, so the
//! guide's code is always code that compiles and passes the conformance kit.
//!
//! The kind is a sub-policy whose actions follow a Laplace distribution that does not depend on
//! the state, independently in each action dimension j:
//! π(a | s, o) = Π_j exp(−|a_j − μ_j| / b_j) / (2 b_j).
//! Each option is then one typical action with heavy-tailed noise around it. The weighted
//! maximum-likelihood fit (the paper's Eq. 16) has a closed form: μ_j is a weighted median of the
//! a_j and b_j the weighted mean absolute deviation from it, held at the floor `min_scale` (the
//! fit then says so with a `FitNote::ParameterAtBound`, which EM reports as a warning).
//!
//! Spec: `{"type": "laplace/constant", "features": node, "init_scale": 1.0, "min_scale": 1e-3}`
//! (the feature node is read only for its width). Parameters (for damping): μ, then b.

// guide: begin imports
use optinf_framework::component::{
    ComponentContext, FitNote, FitReport, Parametric, SampleWeights, SubPolicy, check_features,
};
use optinf_framework::data::{Action, Actions};
use optinf_framework::error::{Error, Result, SpecError};
use optinf_framework::nalgebra::{DMatrix, DVector};
use optinf_framework::plugin::PluginDeclaration;
use optinf_framework::rand::Rng;
use optinf_framework::rand_distr::{Distribution, Exp1};
use optinf_framework::registry::Params;
use optinf_framework::schemars::JsonSchema;
use optinf_framework::serde::{Deserialize, Serialize};
use optinf_framework::serde_json::{Value, json};
use optinf_framework::settings::{KindSettings, family};
use optinf_framework::space::Space;
// guide: end imports

// guide: begin settings
/// The kind's registered name: the plugin's namespace, a slash, the kind.
pub const KIND: &str = "laplace/constant";

/// The spec fields of `laplace/constant` (besides `"type"` and `"features"`, which the registry
/// reads). The same struct parses a spec object and gives the kind's JSON Schema.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(crate = "optinf_framework::serde", deny_unknown_fields)]
#[schemars(crate = "optinf_framework::schemars")]
pub struct Settings {
    /// The scale b of every action dimension before the first fit: a number > 0. Default 1.
    #[serde(default = "one")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub init_scale: f64,
    /// The floor of the fitted scale: a number > 0. Default 1e-3.
    #[serde(default = "default_min_scale")]
    #[schemars(extend("exclusiveMinimum" = 0.0))]
    pub min_scale: f64,
    /// The locations μ, one per action dimension, as a fitted model saves them. Default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub location: Option<Vec<f64>>,
    /// The scales b, one per action dimension, as a fitted model saves them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<Vec<f64>>,
}

fn one() -> f64 {
    1.0
}

fn default_min_scale() -> f64 {
    1e-3
}

impl KindSettings for Settings {
    type Family = family::SubPolicy;
    /// The name within the plugin; the host registers it as `laplace/constant`.
    const KIND: &'static str = "constant";

    fn check(&self, place: &str) -> std::result::Result<(), SpecError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.init_scale) || !positive(self.min_scale) {
            return Err(SpecError::invalid(
                place,
                "`init_scale` and `min_scale` must be finite numbers > 0 (defaults 1 and 1e-3)",
            ));
        }
        Ok(())
    }
}
// guide: end settings

// guide: begin component
/// The sub-policy: a location and a scale per action dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstantLaplace {
    location: Vec<f64>,
    scale: Vec<f64>,
    min_scale: f64,
    /// The width of the feature rows it is given (and ignores).
    input_dim: usize,
}

impl ConstantLaplace {
    /// The registry factory: the spec's fields, checked, over the context's spaces.
    pub fn build(params: &Params<'_>, ctx: &ComponentContext) -> Result<Box<dyn SubPolicy>> {
        let s: Settings = params.parse()?; // a typed error naming the field
        s.check(&ctx.place)?;
        let Space::Box { low, .. } = &ctx.action_space else {
            return Err(SpecError::SpaceMismatch {
                place: ctx.place.clone(),
                message: format!(
                    "{KIND} needs a Box action space, not {}; use categorical for discrete actions",
                    ctx.action_space.describe()
                ),
            }
            .into());
        };
        let d = low.len();
        let location = s.location.unwrap_or_else(|| vec![0.0; d]);
        let scale = s.scale.unwrap_or_else(|| vec![s.init_scale; d]);
        if location.len() != d || location.iter().any(|m| !m.is_finite()) {
            return Err(SpecError::invalid(
                &ctx.place,
                format!("`location` must be {d} finite numbers, one per action dimension"),
            )
            .into());
        }
        if scale.len() != d || scale.iter().any(|b| !(b.is_finite() && *b > 0.0)) {
            return Err(SpecError::invalid(
                &ctx.place,
                format!("`scale` must be {d} finite numbers > 0, one per action dimension"),
            )
            .into());
        }
        Ok(Box::new(ConstantLaplace {
            location,
            scale,
            min_scale: s.min_scale,
            input_dim: ctx.input_space.dim(),
        }))
    }

    /// The actions of a batch of `rows` rows as a matrix, or an error naming what is wrong.
    fn actions<'a>(&self, actions: &'a Actions, rows: usize) -> Result<&'a DMatrix<f64>> {
        let d = self.location.len();
        let Actions::Continuous(a) = actions else {
            return Err(Error::input(KIND, "expects continuous actions"));
        };
        if a.nrows() != rows || a.ncols() != d {
            return Err(Error::input(
                KIND,
                format!(
                    "actions are {}×{}, expected {rows}×{d}",
                    a.nrows(),
                    a.ncols()
                ),
            ));
        }
        if let Some(v) = a.iter().find(|v| !v.is_finite()) {
            return Err(Error::input(
                KIND,
                format!("an action is {v}; actions must be finite"),
            ));
        }
        Ok(a)
    }

    /// Checks one feature row (it is read only for its width).
    fn check_row(&self, row: &[f64]) -> Result<()> {
        if row.len() != self.input_dim || row.iter().any(|v| !v.is_finite()) {
            return Err(Error::input(
                KIND,
                format!("give a feature row of {} finite numbers", self.input_dim),
            ));
        }
        Ok(())
    }
}

/// A weighted median of `values`: the smallest value at which the cumulative weight reaches half
/// of the total. It minimises Σ_t w_t |v_t − μ| over μ, so it is the location's exact M-step for
/// any scale. Rows of weight 0 count as no row; `None` when the total weight is 0.
fn weighted_median(values: &[f64], weights: &[f64]) -> Option<f64> {
    let mut pairs: Vec<(f64, f64)> = values
        .iter()
        .zip(weights)
        .filter(|(_, w)| **w > 0.0)
        .map(|(v, w)| (*v, *w))
        .collect();
    let total: f64 = pairs.iter().map(|(_, w)| w).sum();
    if total <= 0.0 {
        return None;
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut cumulative = 0.0;
    for (v, w) in &pairs {
        cumulative += w;
        if cumulative >= 0.5 * total {
            return Some(*v);
        }
    }
    pairs.last().map(|(v, _)| *v)
}
// guide: end component

// guide: begin parametric
impl Parametric for ConstantLaplace {
    /// The namespaced name, as registered and as a saved model writes it in `"type"`.
    fn kind(&self) -> &str {
        KIND
    }

    /// Everything the factory needs to rebuild this object exactly.
    fn to_spec(&self) -> Value {
        json!({"min_scale": self.min_scale, "location": self.location, "scale": self.scale})
    }

    fn parameters(&self) -> Vec<f64> {
        self.location.iter().chain(&self.scale).copied().collect()
    }

    fn set_parameters(&mut self, p: &[f64]) -> Result<()> {
        let d = self.location.len();
        if p.len() != 2 * d || p.iter().any(|v| !v.is_finite()) || p[d..].iter().any(|b| *b <= 0.0)
        {
            return Err(Error::input(
                KIND,
                format!("expected {d} finite locations, then {d} scales > 0"),
            ));
        }
        self.location.copy_from_slice(&p[..d]);
        self.scale.copy_from_slice(&p[d..]);
        Ok(())
    }
}
// guide: end parametric

// guide: begin sub_policy
impl SubPolicy for ConstantLaplace {
    fn input_dim(&self) -> usize {
        self.input_dim
    }

    /// log π(a_t | s_t) = Σ_j −|a_tj − μ_j| / b_j − ln(2 b_j) for every row.
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        check_features(KIND, phi, self.input_dim)?;
        let a = self.actions(actions, phi.nrows())?;
        Ok(DVector::from_fn(phi.nrows(), |t, _| {
            (0..self.location.len())
                .map(|j| {
                    let b = self.scale[j];
                    -(a[(t, j)] - self.location[j]).abs() / b - (2.0 * b).ln()
                })
                .sum()
        }))
    }

    /// μ + b (E₁ − E₂) with E₁, E₂ independent Exp(1) draws: a Laplace draw.
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        self.check_row(phi_row)?;
        let draw = self
            .location
            .iter()
            .zip(&self.scale)
            .map(|(m, b)| {
                let (e1, e2): (f64, f64) = (Exp1.sample(rng), Exp1.sample(rng));
                m + b * (e1 - e2)
            })
            .collect();
        Ok(Action::Continuous(draw))
    }

    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        self.check_row(phi_row)?;
        Ok(Action::Continuous(self.location.clone()))
    }

    /// Weighted maximum likelihood (Eq. 16), in closed form: μ_j a weighted median, then
    /// b_j = Σ_t w_t |a_tj − μ_j| / Σ_t w_t, held at `min_scale`.
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        check_features(KIND, phi, self.input_dim)?;
        let a = self.actions(actions, phi.nrows())?;
        weights.check(KIND, phi.nrows())?;
        let w = weights.values();
        let total: f64 = w.iter().sum();
        if total <= 0.0 {
            return Ok(FitReport::kept()); // no data: keep the parameters
        }
        let mut raised = 0;
        for j in 0..self.location.len() {
            let column: Vec<f64> = a.column(j).iter().copied().collect();
            let Some(m) = weighted_median(&column, w) else {
                return Ok(FitReport::kept());
            };
            let spread: f64 = column.iter().zip(w).map(|(v, wt)| wt * (v - m).abs()).sum();
            let b = spread / total;
            self.location[j] = m;
            self.scale[j] = if b < self.min_scale {
                raised += 1;
                self.min_scale
            } else {
                b
            };
        }
        let mut report = FitReport::closed_form();
        if raised > 0 {
            report.notes.push(FitNote::ParameterAtBound {
                parameter: "scale".into(),
                raised,
                count: self.scale.len(),
                bound: self.min_scale,
            });
        }
        Ok(report)
    }

    /// Moves every location μ_j by `scale` · b_j times a Laplace draw of unit scale.
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        for (m, b) in self.location.iter_mut().zip(&self.scale) {
            let (e1, e2): (f64, f64) = (Exp1.sample(rng), Exp1.sample(rng));
            *m += scale * b * (e1 - e2);
        }
        Ok(())
    }
}
// guide: end sub_policy

// guide: begin declare
/// The plugin's kinds: what the host reads when it loads the library.
pub fn declare() -> PluginDeclaration {
    PluginDeclaration::new("laplace") // the namespace: its kinds are `laplace/...`
        .sub_policy(
            "constant",
            "a state-independent Laplace distribution per action dimension",
            ConstantLaplace::build,
            json!({"init_scale": 0.5}), // a sample spec for the conformance kit
            Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0]), // sample feature rows
            Space::boxed(vec![-2.0], vec![3.0]), // sample action space
        )
        .settings::<Settings>() // publish the kind's JSON Schema
}

optinf_framework::export_plugin!(declare);
// guide: end declare
