//! `optinf plugin check`: the whole conformance kit on every kind a plugin offers, through the
//! plugin boundary, with the sample spec each kind declares. Weighters are checked against a
//! small model of built-in kinds over the weighter's spaces.

use std::path::Path;

use optinf_framework::conformance::ConformanceReport;
use optinf_framework::conformance::plugin::{KindSample, check_kinds};
use optinf_framework::error::{Error, Result};
use optinf_framework::plugin::{LoadedPlugin, load_plugin};
use optinf_framework::registry::{Registry, WeighterContext};
use optinf_framework::rng::seeded;
use optinf_framework::weighter::ModelView;
use optinf_framework::{ModelSpec, OptionModel};
use serde_json::json;

/// The result of checking a plugin.
#[derive(Debug, Clone)]
pub struct PluginCheck {
    /// The plugin.
    pub plugin: LoadedPlugin,
    /// One report per kind, in the plugin's order.
    pub reports: Vec<ConformanceReport>,
}

impl PluginCheck {
    /// True when every check of every kind passed.
    pub fn passed(&self) -> bool {
        self.reports.iter().all(ConformanceReport::passed)
    }

    /// Number of failed checks.
    pub fn failures(&self) -> usize {
        self.reports
            .iter()
            .flat_map(|r| &r.checks)
            .filter(|c| !c.passed)
            .count()
    }

    /// The pass/fail table: one line per check (kind, check, result, the message's first line),
    /// then a summary.
    pub fn table(&self) -> String {
        let rows: Vec<(&str, &str, bool, &str)> = self
            .plugin
            .kinds
            .iter()
            .zip(&self.reports)
            .flat_map(|(k, r)| {
                r.checks.iter().map(move |c| {
                    (
                        k.kind.as_str(),
                        c.name.as_str(),
                        c.passed,
                        c.message.lines().next().unwrap_or_default(),
                    )
                })
            })
            .collect();
        let kw = rows.iter().map(|r| r.0.len()).max().unwrap_or(4).max(4);
        let cw = rows.iter().map(|r| r.1.len()).max().unwrap_or(5).max(5);
        let mut s = format!(
            "plugin `{}` ({}), {} kinds\n",
            self.plugin.name,
            self.plugin.path.display(),
            self.plugin.kinds.len()
        );
        s.push_str(&format!(
            "{:<kw$}  {:<cw$}  result  detail\n",
            "kind", "check"
        ));
        for (kind, check, passed, message) in &rows {
            s.push_str(&format!(
                "{kind:<kw$}  {check:<cw$}  {}  {message}\n",
                if *passed { "pass  " } else { "FAIL  " }
            ));
        }
        let failed = self.failures();
        s.push_str(&format!(
            "{} checks, {} passed, {failed} failed\n",
            rows.len(),
            rows.len() - failed
        ));
        s
    }
}

/// A small model over the weighter's spaces, of built-in kinds, for the weighter checks.
fn weighter_model(registry: &Registry, ctx: &WeighterContext) -> Result<Box<dyn ModelView>> {
    let sub = if ctx.action_space.is_discrete() {
        json!({"type": "categorical"})
    } else {
        json!({"type": "linear_gaussian"})
    };
    let (activation, termination) = if ctx.observation_space.is_discrete() {
        (json!({"type": "tabular"}), json!({"type": "tabular"}))
    } else {
        (json!({"type": "softmax"}), json!({"type": "logistic"}))
    };
    let spec: ModelSpec = serde_json::from_value(json!({
        "options": ctx.options.max(1),
        "activation": activation,
        "termination": termination,
        "sub_policy": sub,
        "init": {"type": "none"}
    }))
    .map_err(|e| Error::input("plugin check", e.to_string()))?;
    let mut model = OptionModel::build(
        &spec,
        registry,
        Some(&ctx.observation_space),
        Some(&ctx.action_space),
    )?;
    let mut rng = seeded(7, 0);
    for o in 0..model.options() {
        model.sub_policy_mut(o).perturb(&mut rng, 0.5)?;
    }
    Ok(Box::new(model))
}

/// Loads the plugin at `path` into a registry with the built-in kinds and runs the conformance
/// kit on every kind it declares, through the boundary.
pub fn check_plugin(path: &Path) -> Result<PluginCheck> {
    let mut registry = crate::registry()?;
    let plugin = load_plugin(path, &mut registry)?;
    let kinds: Vec<KindSample> = plugin
        .kinds
        .iter()
        .map(|k| KindSample {
            family: k.family_id,
            kind: k.kind.clone(),
            params: k.sample_params.clone(),
            context: k.sample_context.clone(),
        })
        .collect();
    let reports = check_kinds(&registry, &kinds, &|ctx| weighter_model(&registry, ctx))?;
    Ok(PluginCheck { plugin, reports })
}
