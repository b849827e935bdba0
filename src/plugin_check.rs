//! `optinf plugin check`: the whole conformance kit on every kind a plugin offers, through the
//! plugin boundary, with the sample spec each kind declares. Weighters are checked against a
//! small model of built-in kinds over the weighter's spaces.
//!
//! [`check_plugin`] runs in this process. [`check_plugin_isolated`] runs the listing of the
//! plugin and each kind's checks in a child process (the program re-run with a hidden command),
//! with a timeout: a plugin that segfaults, aborts or hangs is then a failed check that names
//! the signal or the timeout and the check and method it happened in (the child's kit reports
//! its progress on stderr), and the caller lives on.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use optinf_framework::conformance::ConformanceReport;
use optinf_framework::conformance::isolation::{ChildEnd, child_error, crash_message, run_child};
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
    /// The plugin (no kinds when it could not be listed).
    pub plugin: LoadedPlugin,
    /// The kind of each report (`(plugin)` for a plugin that could not be listed).
    pub kinds: Vec<String>,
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
            .kinds
            .iter()
            .zip(&self.reports)
            .flat_map(|(k, r)| {
                r.checks.iter().map(move |c| {
                    (
                        k.as_str(),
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
            "plugin `{}` ({}, sha256 {}), {} kinds\n",
            self.plugin.name,
            self.plugin.path.display(),
            self.plugin.sha256,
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

fn samples(plugin: &LoadedPlugin) -> Vec<KindSample> {
    plugin
        .kinds
        .iter()
        .map(|k| KindSample {
            family: k.family_id,
            kind: k.kind.clone(),
            params: k.sample_params.clone(),
            context: k.sample_context.clone(),
        })
        .collect()
}

/// Loads the plugin at `path` into a registry with the built-in kinds and runs the conformance
/// kit on every kind it declares, through the boundary, in this process.
pub fn check_plugin(path: &Path) -> Result<PluginCheck> {
    let mut registry = crate::registry()?;
    let plugin = load_plugin(path, &mut registry)?;
    let reports = check_kinds(&registry, &samples(&plugin), &|ctx| {
        weighter_model(&registry, ctx)
    })?;
    Ok(PluginCheck {
        kinds: plugin.kinds.iter().map(|k| k.kind.clone()).collect(),
        plugin,
        reports,
    })
}

/// The child's side of [`check_plugin_isolated`], listing: loads the plugin and gives the JSON
/// of its [`LoadedPlugin`].
pub fn child_listing(path: &Path) -> Result<String> {
    let mut registry = crate::registry()?;
    let plugin = load_plugin(path, &mut registry)?;
    Ok(serde_json::to_string(&plugin).unwrap_or_default())
}

/// The child's side of [`check_plugin_isolated`], one kind: loads the plugin, runs the kit on
/// `kind` (reporting its progress on stderr) and gives the JSON of the report.
pub fn child_check(path: &Path, kind: &str) -> Result<String> {
    optinf_framework::conformance::report_progress_on_stderr(true);
    let mut registry = crate::registry()?;
    let plugin = load_plugin(path, &mut registry)?;
    let sample: Vec<KindSample> = samples(&plugin)
        .into_iter()
        .filter(|k| k.kind == kind)
        .collect();
    if sample.is_empty() {
        return Err(Error::input(
            format!("plugin check {}", path.display()),
            format!("the plugin declares no kind `{kind}`"),
        ));
    }
    let reports = check_kinds(&registry, &sample, &|ctx| weighter_model(&registry, ctx))?;
    Ok(serde_json::to_string(&reports[0]).unwrap_or_default())
}

/// How [`check_plugin_isolated`] runs its children.
pub struct Isolation<'a> {
    /// The command of a child: `None` lists the plugin (its output is [`child_listing`]'s),
    /// `Some(kind)` checks one kind (its output is [`child_check`]'s). A child that fails with
    /// a typed error prints `error: <message>` as its last line of stderr and exits with 1.
    pub child: &'a dyn Fn(Option<&str>) -> Command,
    /// How long one child may run before it is killed.
    pub timeout: Duration,
}

/// A report with one failed check `name`.
fn failed_report(subject: &str, name: &str, message: String) -> ConformanceReport {
    let mut r = ConformanceReport::new(subject);
    r.fail(name, message);
    r
}

/// [`check_plugin`] with crash isolation (see the module docs): the plugin is listed in one
/// child, and each kind is checked in its own child, so a crash in one kind still checks the
/// others.
pub fn check_plugin_isolated(path: &Path, isolation: &Isolation<'_>) -> Result<PluginCheck> {
    let what = format!("plugin check {}", path.display());
    // The host hashes the file itself, so the table names the bytes even if listing crashes.
    let sha256 = optinf_framework::plugin::file_sha256(path).map_err(|_| {
        Error::from(optinf_framework::plugin::PluginError::Open {
            path: path.to_path_buf(),
            message: "no such file".into(),
        })
    })?;
    let listing = run_child((isolation.child)(None), isolation.timeout, &what)?;
    let plugin = match &listing {
        ChildEnd::Done(text) => loaded_from_json(text, path)?,
        ChildEnd::Failed { stderr, .. } if child_error(stderr, &what).is_some() => {
            return Err(child_error(stderr, &what).unwrap_or_else(|| Error::input(&what, "failed")));
        }
        end => {
            let plugin = LoadedPlugin {
                name: path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                path: path.to_path_buf(),
                sha256,
                framework_version: String::new(),
                kinds: Vec::new(),
            };
            return Ok(PluginCheck {
                plugin,
                kinds: vec!["(plugin)".into()],
                reports: vec![failed_report(
                    "the plugin library",
                    "loads",
                    crash_message(end, isolation.timeout),
                )],
            });
        }
    };
    let mut reports = Vec::with_capacity(plugin.kinds.len());
    for k in &plugin.kinds {
        let end = run_child((isolation.child)(Some(&k.kind)), isolation.timeout, &what)?;
        reports.push(match &end {
            ChildEnd::Done(text) => serde_json::from_str(text).map_err(|e| {
                Error::input(
                    &what,
                    format!("the check process of `{}` printed no report: {e}", k.kind),
                )
            })?,
            ChildEnd::Failed { stderr, .. } if child_error(stderr, &what).is_some() => {
                failed_report(
                    &k.kind,
                    "runs",
                    child_error(stderr, &what)
                        .map(|e| e.to_string())
                        .unwrap_or_default(),
                )
            }
            end => failed_report(&k.kind, "runs", crash_message(end, isolation.timeout)),
        });
    }
    Ok(PluginCheck {
        kinds: plugin.kinds.iter().map(|k| k.kind.clone()).collect(),
        plugin,
        reports,
    })
}

/// A [`LoadedPlugin`] from the JSON a listing child printed.
fn loaded_from_json(text: &str, path: &Path) -> Result<LoadedPlugin> {
    let bad = |e: String| Error::input(format!("plugin check {}", path.display()), e);
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| bad(format!("the listing is not JSON: {e}")))?;
    let text_of = |k: &serde_json::Value, f: &str| k[f].as_str().unwrap_or_default().to_string();
    let kinds = v["kinds"]
        .as_array()
        .cloned()
        .unwrap_or_default()
        .iter()
        .map(|k| {
            let family_id = k["family_id"].as_u64().unwrap_or(0) as u32;
            optinf_framework::plugin::PluginKind {
                family: optinf_framework::plugin::family_name(family_id),
                family_id,
                kind: text_of(k, "kind"),
                summary: text_of(k, "summary"),
                sample_params: k["sample_params"].clone(),
                sample_context: k["sample_context"].clone(),
                schema: k.get("schema").filter(|s| s.is_object()).cloned(),
            }
        })
        .collect();
    Ok(LoadedPlugin {
        name: text_of(&v, "name"),
        path: v["path"]
            .as_str()
            .map_or_else(|| path.to_path_buf(), Into::into),
        sha256: text_of(&v, "sha256"),
        framework_version: text_of(&v, "framework_version"),
        kinds,
    })
}
