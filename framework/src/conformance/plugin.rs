//! The conformance kit over every kind a plugin declares, with each kind's sample spec: what
//! `optinf plugin check` runs through the boundary, and what a plugin's own `cargo test` runs
//! in-process with [`check_declaration`].
//!
//! ```ignore
//! #[test]
//! fn every_kind_conforms() {
//!     for report in optinf_framework::conformance::plugin::check_declaration(&my_plugin::declare()).unwrap() {
//!         report.assert_passed();
//!     }
//! }
//! ```

use nalgebra::DMatrix;
use rand::RngExt;
use serde_json::Value;

use crate::component::{ComponentContext, FeatureContext};
use crate::conformance::{
    ConformanceReport, check_activation, check_environment, check_feature_map,
    check_registered_weighter, check_sub_policy, check_termination, random_rows,
};
use crate::data::{Actions, Dataset, Trajectory};
use crate::env::Environment;
use crate::error::{Error, Result};
use crate::registry::{EnvironmentContext, Registry, WeighterContext};
use crate::rng::seeded;
use crate::space::Space;
use crate::weighter::ModelView;

use crate::plugin::abi::family;
use crate::plugin::declare::PluginDeclaration;

/// One kind to check: its family number, its (namespaced) kind, and its sample.
#[derive(Debug, Clone, PartialEq)]
pub struct KindSample {
    /// The family number ([`family`]).
    pub family: u32,
    /// The kind as registered (`name/kind`).
    pub kind: String,
    /// The sample parameters.
    pub params: Value,
    /// The sample context (JSON of the family's context type).
    pub context: Value,
}

fn parse<T: serde::de::DeserializeOwned>(v: &Value, kind: &str) -> Result<T> {
    serde_json::from_value(v.clone()).map_err(|e| {
        Error::input(
            format!("conformance of `{kind}`"),
            format!("the sample context does not parse: {e}"),
        )
    })
}

/// A stand-in model for checking weighters without components: its only feature node is
/// `state` (the raw observation) and its option posteriors are uniform. Enough for weighters that
/// read rewards and states; a weighter that needs other nodes is best tested with a real model.
#[derive(Debug, Clone)]
pub struct StandInModel {
    options: usize,
    observation_space: Space,
    action_space: Space,
}

impl StandInModel {
    /// A stand-in for the spaces and options of `ctx`.
    pub fn new(ctx: &WeighterContext) -> Self {
        StandInModel {
            options: ctx.options.max(1),
            observation_space: ctx.observation_space.clone(),
            action_space: ctx.action_space.clone(),
        }
    }
}

impl ModelView for StandInModel {
    fn options(&self) -> usize {
        self.options
    }
    fn observation_space(&self) -> &Space {
        &self.observation_space
    }
    fn action_space(&self) -> &Space {
        &self.action_space
    }
    fn node_features(
        &self,
        node: &str,
        states: &DMatrix<f64>,
        place: &str,
    ) -> Result<DMatrix<f64>> {
        if node == crate::graph::STATE {
            Ok(states.clone())
        } else {
            Err(crate::error::SpecError::UnknownNode {
                place: place.to_string(),
                node: node.to_string(),
                known: vec![crate::graph::STATE.to_string()],
            }
            .into())
        }
    }
    fn option_posteriors(&self, batch: &Dataset) -> Result<Vec<DMatrix<f64>>> {
        let k = self.options;
        Ok(batch
            .trajectories()
            .iter()
            .map(|t| DMatrix::from_element(t.len(), k, 1.0 / k as f64))
            .collect())
    }
}

/// A seeded batch of random trajectories over the spaces of `ctx`, with rewards in [−1, 1] and
/// final states (6 trajectories of 15 steps).
pub fn random_batch(ctx: &WeighterContext, seed: u64) -> Result<Dataset> {
    let mut rng = seeded(seed, 0);
    let mut trajectories = Vec::new();
    for _ in 0..6 {
        let t = 15;
        let states = random_rows(&ctx.observation_space, t + 1, &mut rng);
        let actions = match &ctx.action_space {
            Space::Discrete { n } => {
                Actions::Discrete((0..t).map(|_| rng.random_range(0..*n)).collect())
            }
            s => Actions::Continuous(random_rows(s, t, &mut rng)),
        };
        let rewards: Vec<f64> = (0..t).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect();
        let last: Vec<f64> = states.row(t).iter().copied().collect();
        trajectories.push(
            Trajectory::new(states.rows(0, t).into_owned(), actions)?
                .with_rewards(rewards)?
                .with_final_state(last, false),
        );
    }
    Ok(Dataset::new(
        ctx.observation_space.clone(),
        ctx.action_space.clone(),
        trajectories,
    )?)
}

/// The model a weighter is checked against.
pub type ModelFor<'a> = dyn Fn(&WeighterContext) -> Result<Box<dyn ModelView>> + 'a;

/// A check's outcome as [`ConformanceReport::record`] takes it.
fn outcome(passed: bool, message: String) -> std::result::Result<String, String> {
    if passed { Ok(message) } else { Err(message) }
}

/// Runs the kit on every kind, one report per kind. Environment and weighter reports are turned
/// into [`ConformanceReport`]s; weighters are checked on [`random_batch`] against `model_for`.
pub fn check_kinds(
    registry: &Registry,
    kinds: &[KindSample],
    model_for: &ModelFor<'_>,
) -> Result<Vec<ConformanceReport>> {
    let mut out = Vec::with_capacity(kinds.len());
    for k in kinds {
        let report = match k.family {
            family::FEATURE_MAP => check_feature_map(
                registry,
                &k.kind,
                &k.params,
                &parse::<FeatureContext>(&k.context, &k.kind)?,
            ),
            family::ACTIVATION => check_activation(
                registry,
                &k.kind,
                &k.params,
                &parse::<ComponentContext>(&k.context, &k.kind)?,
            ),
            family::TERMINATION => check_termination(
                registry,
                &k.kind,
                &k.params,
                &parse::<ComponentContext>(&k.context, &k.kind)?,
            ),
            family::SUB_POLICY => check_sub_policy(
                registry,
                &k.kind,
                &k.params,
                &parse::<ComponentContext>(&k.context, &k.kind)?,
            ),
            family::ENVIRONMENT => {
                let ctx: EnvironmentContext = parse(&k.context, &k.kind)?;
                let mut report = ConformanceReport::new(format!("environment kind `{}`", k.kind));
                match registry.build_environment(&k.kind, &k.params, &ctx) {
                    Err(e) => report.fail("build", e.to_string()),
                    Ok(_) => {
                        let make = || -> Box<dyn Environment> {
                            registry
                                .build_environment(&k.kind, &k.params, &ctx)
                                .unwrap_or_else(|e| {
                                    panic!("the environment built once, then failed: {e}")
                                })
                        };
                        for c in check_environment(&make, 3).checks {
                            report.record(c.name, outcome(c.passed, c.message));
                        }
                    }
                }
                report
            }
            _ => {
                let ctx: WeighterContext = parse(&k.context, &k.kind)?;
                let model = model_for(&ctx)?;
                let batch = random_batch(&ctx, 11)?;
                let mut report = ConformanceReport::new(format!("weighter kind `{}`", k.kind));
                for c in check_registered_weighter(
                    registry,
                    &k.kind,
                    &k.params,
                    &ctx,
                    &batch,
                    model.as_ref(),
                    5,
                )
                .checks
                {
                    report.record(c.name, outcome(c.passed, c.message));
                }
                report
            }
        };
        out.push(report);
    }
    Ok(out)
}

/// Registers a declaration in-process and runs the kit on every kind with its sample (weighters
/// against a [`StandInModel`]): the test a plugin author puts in the plugin's own `cargo test`.
pub fn check_declaration(declaration: &PluginDeclaration) -> Result<Vec<ConformanceReport>> {
    check_declaration_kinds(declaration, None)
}

/// [`check_declaration`] of one kind (namespaced), or of every kind for `None`.
pub fn check_declaration_kinds(
    declaration: &PluginDeclaration,
    only: Option<&str>,
) -> Result<Vec<ConformanceReport>> {
    let mut registry = Registry::new();
    declaration.register(&mut registry)?;
    let kinds: Vec<KindSample> = declaration
        .kinds()
        .iter()
        .filter(|k| only.is_none_or(|o| o == format!("{}/{}", declaration.name(), k.kind)))
        .map(|k| KindSample {
            family: k.factory.family(),
            kind: format!("{}/{}", declaration.name(), k.kind),
            params: k.sample.params.clone(),
            context: k.sample.context.clone(),
        })
        .collect();
    check_kinds(&registry, &kinds, &|ctx| {
        Ok(Box::new(StandInModel::new(ctx)) as Box<dyn ModelView>)
    })
}
