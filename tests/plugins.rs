//! Plugins end to end: the example plugins are built, loaded through the C boundary, pass the
//! conformance kit, and take part in EM and in the RL loop; broken plugins are refused or
//! reported with clear errors while the host keeps running.

#![allow(clippy::unwrap_used)]

#[path = "common/plugin_libs.rs"]
mod plugin_libs;

use std::path::{Path, PathBuf};
use std::process::Command;

use optinf_framework::data::{Action, Actions, Dataset, Trajectory};
use optinf_framework::em::{EmWarning, Silent, fit};
use optinf_framework::env::{Environment, Step};
use optinf_framework::plugin::{PluginError, load_plugin};
use optinf_framework::policy::ActionMode;
use optinf_framework::registry::{EnvironmentContext, WeighterContext};
use optinf_framework::rng::{seeded, streams};
use optinf_framework::spec::{EmSpec, InitSpec};
use optinf_framework::{Error, OptionModel, Registry, Result, Space};
use optinf_rl::rl_loop::{RlSettings, run_rl};
use rand::{Rng, RngExt};
use serde_json::{Value, json};

/// Every plugin crate: the examples and the broken fixtures.
const PLUGINS: &[&str] = &[
    "optinf-plugin-squashed-gaussian",
    "optinf-plugin-laplace",
    "optinf-plugin-mountain-car",
    "optinf-plugin-rwr-weighter",
    "optinf-test-plugin-broken-abi",
    "optinf-test-plugin-no-entry",
    "optinf-test-plugin-misbehaving",
    "optinf-test-plugin-unnamed",
    "optinf-test-plugin-panicking-declaration",
    "optinf-test-plugin-linear-gaussian",
    "optinf-test-plugin-planted",
];

/// The path of plugin library `name`, one of [`PLUGINS`] (all built on first use, with the
/// profile of this test).
fn lib(name: &str) -> PathBuf {
    plugin_libs::library("the plugins", PLUGINS, name)
}

fn registry_with(names: &[&str]) -> Registry {
    let mut r = optinf::registry().unwrap();
    for n in names {
        load_plugin(&lib(n), &mut r).unwrap();
    }
    r
}

fn plugin_error(e: Error) -> PluginError {
    match e {
        Error::Plugin(p) => *p,
        other => panic!("expected a plugin error, got {other}"),
    }
}

#[test]
fn every_example_plugin_passes_the_conformance_kit_through_the_boundary() {
    for name in [
        "optinf_plugin_squashed_gaussian",
        "optinf_plugin_laplace",
        "optinf_plugin_mountain_car",
        "optinf_plugin_rwr_weighter",
    ] {
        let check = optinf::plugin_check::check_plugin(&lib(name)).unwrap();
        assert!(check.passed(), "{}", check.table());
        assert!(
            check.reports.iter().all(|r| r.checks.len() >= 6),
            "{}",
            check.table()
        );
    }
}

#[test]
fn plugin_check_command_passes_examples_and_fails_the_misbehaving_plugin() {
    let ok = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .args(["plugin", "check"])
        .arg(lib("optinf_plugin_rwr_weighter"))
        .output()
        .unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stdout)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("0 failed"));
    let bad = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .env("RUST_BACKTRACE", "0")
        .args(["plugin", "check"])
        .arg(lib("optinf_test_plugin_misbehaving"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let table = String::from_utf8_lossy(&bad.stdout);
    for expected in [
        "misbehaving/unnormalised  rows_sum_to_one",
        "sums to 1.349",
        "misbehaving/panicky",
        "panicked: sample is broken on purpose",
        "misbehaving/nan",
        "returned NaN at row 0",
    ] {
        assert!(table.contains(expected), "missing `{expected}` in\n{table}");
    }
    assert!(String::from_utf8_lossy(&bad.stderr).contains("conformance checks failed"));
}

/// Rows of `Box(2)` states drawn uniformly at every step.
#[derive(Debug)]
struct UniformStates {
    t: usize,
}

impl Environment for UniformStates {
    fn kind(&self) -> &str {
        "uniform_states"
    }
    fn observation_space(&self) -> Space {
        Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0])
    }
    fn action_space(&self) -> Space {
        Space::boxed(vec![-2.0], vec![3.0])
    }
    fn max_steps(&self) -> usize {
        100
    }
    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>> {
        self.t = 0;
        Ok(vec![
            rng.random::<f64>() * 2.0 - 1.0,
            rng.random::<f64>() * 2.0 - 1.0,
        ])
    }
    fn step(&mut self, _: &Action, rng: &mut dyn Rng) -> Result<Step> {
        self.t += 1;
        Ok(Step {
            observation: vec![
                rng.random::<f64>() * 2.0 - 1.0,
                rng.random::<f64>() * 2.0 - 1.0,
            ],
            reward: 0.0,
            terminated: false,
            truncated: self.t >= 100,
        })
    }
    fn to_spec(&self) -> Value {
        json!({})
    }
}

/// EM with the plugin's squashed-Gaussian sub-policies: data drawn from a known two-option model
/// of that kind; EM recovers both latent means (up to permutation) and never lowers the
/// likelihood.
#[test]
fn em_fits_a_model_with_the_plugin_sub_policy() {
    let registry = registry_with(&["optinf_plugin_squashed_gaussian"]);
    let mut env = UniformStates { t: 0 };
    let truth = json!({
        "options": 2,
        "features": {"lin": {"type": "bias", "input": "state"}},
        "activation": {"type": "softmax", "features": "lin", "weights": [[3.0, 0.0, 0.0]]},
        "termination": {"type": "constant", "p": 0.1},
        "sub_policy": [
            {"type": "bounded/squashed_gaussian", "features": "lin", "weights": [[1.0, -1.0, 1.5]], "std": [0.3]},
            {"type": "bounded/squashed_gaussian", "features": "lin", "weights": [[-1.0, 0.5, -1.5]], "std": [0.3]}
        ],
        "init": {"type": "none"}
    });
    let spec = OptionModel::parse_spec(&truth.to_string(), "truth").unwrap();
    let model = OptionModel::build(
        &spec,
        &registry,
        Some(&env.observation_space()),
        Some(&env.action_space()),
    )
    .unwrap();
    let trajectories: Vec<_> = (0..20)
        .map(|i| {
            let mut rng = seeded(4, streams::ROLLOUT_BASE + i);
            model
                .rollout(&mut env, ActionMode::Sample, None, &mut rng)
                .unwrap()
        })
        .collect();
    let data = Dataset::new(env.observation_space(), env.action_space(), trajectories).unwrap();
    let fit_spec = json!({
        "options": 2,
        "features": {"lin": {"type": "bias", "input": "state"}},
        "activation": {"type": "softmax", "features": "lin"},
        "termination": {"type": "logistic", "features": "lin"},
        "sub_policy": {"type": "bounded/squashed_gaussian", "features": "lin"}
    });
    let spec = OptionModel::parse_spec(&fit_spec.to_string(), "fit").unwrap();
    let mut learned = OptionModel::for_data(&spec, &registry, &data).unwrap();
    let em = EmSpec {
        iterations: 60,
        tolerance: 1e-9,
        ..EmSpec::default()
    };
    let out = fit(
        &mut learned,
        &data,
        None,
        &InitSpec::default(),
        1,
        &em,
        &mut Silent,
    )
    .unwrap();
    let lls: Vec<f64> = out.history.iter().map(|r| r.log_likelihood).collect();
    for w in lls.windows(2) {
        assert!(
            w[1] >= w[0] - 1e-6 * w[0].abs(),
            "log-likelihood fell: {lls:?}"
        );
    }
    let truth_w = [[1.0, -1.0, 1.5], [-1.0, 0.5, -1.5]];
    let got: Vec<Vec<f64>> = (0..2)
        .map(|o| learned.sub_policies()[o].component.parameters()[..3].to_vec())
        .collect();
    let dist = |a: &[f64], b: &[f64; 3]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let best = (dist(&got[0], &truth_w[0]).max(dist(&got[1], &truth_w[1])))
        .min(dist(&got[0], &truth_w[1]).max(dist(&got[1], &truth_w[0])));
    // 2 000 samples, latent std 0.3: the standard error of each weight is ≈ 0.3·√(3/1000) ≈ 0.016.
    assert!(
        best < 0.15,
        "latent weights {got:?} vs {truth_w:?} (max abs error {best})"
    );
    // The model saves and reloads with its plugin kinds.
    let again = OptionModel::build(
        &OptionModel::parse_spec(&learned.to_json_string(), "saved").unwrap(),
        &registry,
        None,
        None,
    )
    .unwrap();
    assert_eq!(again.to_json_string(), learned.to_json_string());
}

/// What a plugin's fit could not take from the data crosses the boundary: identical actions hold
/// the plugin sub-policy's variance at its floor, and the EM engine warns as for a built-in one.
/// Fits the model of `spec` to `data` with `iterations` EM iterations from `seed`: the model
/// and EM's warnings.
fn fit_for_warnings(
    registry: &Registry,
    spec: &Value,
    data: &Dataset,
    iterations: usize,
    seed: u64,
) -> (OptionModel, Vec<EmWarning>) {
    let spec = OptionModel::parse_spec(&spec.to_string(), "fit").unwrap();
    let mut model = OptionModel::for_data(&spec, registry, data).unwrap();
    let em = EmSpec {
        iterations,
        ..EmSpec::default()
    };
    let out = fit(&mut model, data, None, &spec.init, seed, &em, &mut Silent).unwrap();
    (model, out.warnings)
}

#[test]
fn a_plugin_fits_notes_reach_the_em_warnings() {
    let registry = registry_with(&["optinf_test_plugin_linear_gaussian"]);
    let mut rng = seeded(1, 0);
    let states: Vec<Vec<f64>> = (0..40)
        .map(|_| {
            vec![
                rng.random::<f64>() * 2.0 - 1.0,
                rng.random::<f64>() * 2.0 - 1.0,
            ]
        })
        .collect();
    let actions = Actions::from_rows(&vec![vec![0.7]; 40], 1);
    let data = Dataset::new(
        Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0]),
        Space::unbounded(1),
        vec![Trajectory::from_rows(&states, actions).unwrap()],
    )
    .unwrap();
    let spec = json!({
        "options": 2,
        "features": {"b": {"type": "bias", "input": "state"}},
        "activation": {"type": "softmax", "features": "b"},
        "termination": {"type": "logistic", "features": "b", "init_prob": 0.2},
        "sub_policy": {"type": "lg/linear_gaussian", "features": "b"},
        "init": {"type": "kmeans"}
    });
    let (_, warnings) = fit_for_warnings(&registry, &spec, &data, 5, 3);
    let floor = warnings
        .iter()
        .find(|w| matches!(w, EmWarning::VarianceAtFloor { .. }));
    assert!(
        matches!(
            floor,
            Some(EmWarning::VarianceAtFloor {
                identical_actions: true,
                raised: 1,
                dims: 1,
                ..
            })
        ),
        "{warnings:?}"
    );
}

/// The guide's plugin (plugins/laplace) through the boundary: its general "parameter at its
/// bound" fit note crosses as JSON and becomes an EM warning naming the component and the
/// parameter when every action of the data is the same (the fitted scale is then 0 < min_scale).
#[test]
fn a_parameter_at_its_bound_reaches_the_em_warnings_from_a_plugin() {
    let registry = registry_with(&["optinf_plugin_laplace"]);
    let states: Vec<Vec<f64>> = (0..30).map(|t| vec![t as f64 / 30.0]).collect();
    let data = Dataset::new(
        Space::boxed(vec![0.0], vec![1.0]),
        Space::unbounded(1),
        vec![Trajectory::from_rows(&states, Actions::from_rows(&vec![vec![0.25]; 30], 1)).unwrap()],
    )
    .unwrap();
    let spec = json!({
        "options": 1,
        "activation": {"type": "softmax"},
        "termination": {"type": "constant", "p": 0.1},
        "sub_policy": {"type": "laplace/constant", "min_scale": 0.01},
        "init": {"type": "none"}
    });
    let (model, warnings) = fit_for_warnings(&registry, &spec, &data, 3, 0);
    let warning = warnings
        .iter()
        .find(|w| matches!(w, EmWarning::ParameterAtBound { .. }));
    assert_eq!(
        warning,
        Some(&EmWarning::ParameterAtBound {
            component: "sub_policy[0]".into(),
            kind: "laplace/constant".into(),
            parameter: "scale".into(),
            raised: 1,
            count: 1,
            bound: 0.01,
        }),
        "{warnings:?}"
    );
    let text = warning.unwrap().to_string();
    assert!(
        text.starts_with(
            "sub_policy[0] (laplace/constant): 1 of 1 values of `scale` held at their bound 1e-2"
        ),
        "{text}"
    );
    // The location is the data's one action, and the scale its floor.
    assert_eq!(
        model.sub_policies()[0].component.parameters(),
        vec![0.25, 0.01]
    );
}

#[test]
fn an_episode_of_the_plugin_environment_runs() {
    let registry = registry_with(&["optinf_plugin_mountain_car"]);
    let mut env = registry
        .build_environment(
            "mountaincar/mountain_car",
            &json!({"steps": 150}),
            &EnvironmentContext {
                place: "env".into(),
            },
        )
        .unwrap();
    assert_eq!(env.action_space(), Space::discrete(3));
    let spec = json!({
        "options": 2,
        "activation": {"type": "softmax"},
        "termination": {"type": "logistic"},
        "sub_policy": [{"type": "categorical", "probs": [0.9, 0.05, 0.05]}, {"type": "categorical", "probs": [0.05, 0.05, 0.9]}],
        "init": {"type": "none"}
    });
    let spec = OptionModel::parse_spec(&spec.to_string(), "spec").unwrap();
    let model = OptionModel::build(
        &spec,
        &registry,
        Some(&env.observation_space()),
        Some(&env.action_space()),
    )
    .unwrap();
    let mut rng = seeded(1, 0);
    let t = model
        .rollout(env.as_mut(), ActionMode::Sample, None, &mut rng)
        .unwrap();
    assert!(t.len() > 1 && t.len() <= 150);
    assert_eq!(t.total_reward(), -(t.len() as f64));
    // Same seed, same episode: the plugin environment's randomness comes from the host's seed.
    let mut env2 = registry
        .build_environment(
            "mountaincar/mountain_car",
            &json!({"steps": 150}),
            &EnvironmentContext {
                place: "env".into(),
            },
        )
        .unwrap();
    let mut rng = seeded(1, 0);
    assert_eq!(
        model
            .rollout(env2.as_mut(), ActionMode::Sample, None, &mut rng)
            .unwrap(),
        t
    );
}

#[test]
fn the_plugin_weighter_drives_the_rl_loop() {
    let registry = registry_with(&["optinf_plugin_rwr_weighter"]);
    let map = ".....G\n......\n......\n......\n......\nS.....\n";
    let env_spec = json!({"map_text": map, "steps": 100});
    let make_env = || {
        registry.build_environment(
            "grid",
            &env_spec,
            &EnvironmentContext {
                place: "env".into(),
            },
        )
    };
    let env = make_env().unwrap();
    let spec = json!({
        "options": 2,
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular"},
        "sub_policy": {"type": "categorical"}
    });
    let spec = OptionModel::parse_spec(&spec.to_string(), "spec").unwrap();
    let mut model = OptionModel::build(
        &spec,
        &registry,
        Some(&env.observation_space()),
        Some(&env.action_space()),
    )
    .unwrap();
    optinf_framework::em::initialize(&mut model, None, &InitSpec::Perturb { scale: 0.5 }, 3)
        .unwrap();
    let ctx = WeighterContext {
        place: "weighter".into(),
        options: 2,
        observation_space: env.observation_space(),
        action_space: env.action_space(),
    };
    let mut w = registry
        .build_weighter("rwr/reward_weighted", &json!({"beta": 3.0}), &ctx)
        .unwrap();
    let settings = RlSettings {
        iterations: 25,
        episodes: 10,
        em_iterations: 1,
        damping: 0.5,
        reuse: 1,
        min_option_mass: 1e-3,
        evaluation_every: 0,
        evaluation_episodes: 20,
        skip_unconverged: false,
        restarts: None,
    };
    let reports = run_rl(
        &mut model,
        &make_env,
        w.as_mut(),
        &settings,
        3,
        &mut |_: &_| Ok(()),
    )
    .unwrap();
    let first = reports[0].training.steps_to_goal;
    let last = reports.last().unwrap().evaluation.clone().unwrap();
    assert!(
        last.steps_to_goal < 0.5 * first,
        "steps to goal {first} → {}",
        last.steps_to_goal
    );
    assert!(
        reports[0].diagnostics.contains_key("ess"),
        "{:?}",
        reports[0].diagnostics
    );
}

fn load_err(name: &str) -> PluginError {
    let mut r = optinf::registry().unwrap();
    plugin_error(load_plugin(&lib(name), &mut r).unwrap_err())
}

#[test]
fn broken_plugins_are_refused_with_clear_errors() {
    assert!(matches!(
        load_err("optinf_test_plugin_broken_abi"),
        PluginError::AbiMismatch {
            plugin: 999,
            host: 1,
            ..
        }
    ));
    assert!(matches!(
        load_err("optinf_test_plugin_no_entry"),
        PluginError::MissingEntryPoint { .. }
    ));
    let e = load_err("optinf_test_plugin_unnamed");
    assert!(e.to_string().contains("clash with built-in"), "{e}");
    let e = load_err("optinf_test_plugin_panicking_declaration");
    assert!(e.to_string().contains("panicked while declaring"), "{e}");
    // The panic's own message and place cross the boundary.
    assert!(
        e.to_string()
            .contains("this declaration is broken on purpose (at tests/plugins/panicking-declaration/src/lib.rs:5)"),
        "{e}"
    );
    let mut r = optinf::registry().unwrap();
    let e = plugin_error(load_plugin(Path::new("no/such/plugin.so"), &mut r).unwrap_err());
    assert!(
        matches!(e, PluginError::Open { .. }) && e.to_string().contains("no such file"),
        "{e}"
    );
    let not_a_library =
        std::env::temp_dir().join(format!("optinf-not-a-library-{}.so", std::process::id()));
    std::fs::write(&not_a_library, "not a library").unwrap();
    let e = plugin_error(load_plugin(&not_a_library, &mut r).unwrap_err());
    assert!(matches!(e, PluginError::Open { .. }), "{e}");
    let _ = std::fs::remove_file(&not_a_library);
    // The same plugin name from another file clashes with the one already loaded.
    load_plugin(&lib("optinf_plugin_mountain_car"), &mut r).unwrap();
    let copy = std::env::temp_dir().join(format!(
        "optinf-copy-{}-{}",
        std::process::id(),
        lib("optinf_plugin_mountain_car")
            .file_name()
            .unwrap()
            .to_string_lossy()
    ));
    std::fs::copy(lib("optinf_plugin_mountain_car"), &copy).unwrap();
    let mut r2 = optinf::registry().unwrap();
    let e = plugin_error(load_plugin(&copy, &mut r2).unwrap_err());
    assert!(matches!(e, PluginError::AlreadyLoaded { .. }), "{e}");
    // The host is still running and can still use the good plugin.
    assert!(
        r.environments()
            .known()
            .contains(&"mountaincar/mountain_car".to_string())
    );
}

#[test]
fn a_panicking_or_nan_plugin_method_is_an_error_and_the_host_keeps_running() {
    let registry = registry_with(&["optinf_test_plugin_misbehaving"]);
    let space = Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0]);
    let spec = json!({
        "options": 2,
        "activation": {"type": "misbehaving/nan"},
        "termination": {"type": "constant", "p": 0.5},
        "sub_policy": {"type": "misbehaving/panicky"},
        "init": {"type": "none"}
    });
    let spec = OptionModel::parse_spec(&spec.to_string(), "spec").unwrap();
    let model = OptionModel::build(
        &spec,
        &registry,
        Some(&space),
        Some(&Space::boxed(vec![-1.0], vec![1.0])),
    )
    .unwrap();
    let mut env = UniformStates { t: 0 };
    let mut rng = seeded(1, 0);
    let e = model
        .decide(&[0.1, 0.2], None, ActionMode::Sample, &mut rng)
        .unwrap_err();
    assert!(e.to_string().contains("returned NaN"), "{e}");
    let states = optinf_framework::nalgebra::DMatrix::from_row_slice(1, 2, &[0.1, 0.2]);
    let f = model.features(&states).unwrap();
    let e = model.sub_policies()[0]
        .component
        .sample(&[0.1, 0.2], &mut rng)
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("panicked: sample is broken on purpose"),
        "{e}"
    );
    let e = model.sub_policies()[0]
        .component
        .log_prob(
            f.get(model.sub_policies()[0].node),
            &optinf_framework::Actions::Continuous(optinf_framework::nalgebra::DMatrix::zeros(
                1, 1,
            )),
        )
        .unwrap_err();
    assert!(e.to_string().contains("log_prob panicked"), "{e}");
    // Still alive: the host goes on with ordinary work.
    assert_eq!(env.reset(&mut rng).unwrap().len(), 2);
}

/// A spec names the plugin to load and uses its kind by name alone: the pendulum imitation with
/// the plugin's bounded sub-policy (quick variant), through `optinf run`.
#[test]
fn a_spec_names_its_plugin_and_uses_its_kind() {
    let spec_path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join("experiments/pendulum-imitation-plugin.json");
    let mut spec: Value =
        serde_json::from_str(&std::fs::read_to_string(&spec_path).unwrap()).unwrap();
    spec["plugins"] = json!([lib("optinf_plugin_squashed_gaussian")]);
    let dir = std::env::temp_dir().join(format!("optinf-plugin-spec-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let spec_file = dir.join("spec.json");
    std::fs::write(&spec_file, spec.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .args(["run", "--quick", "--out"])
        .arg(dir.join("run"))
        .arg(&spec_file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run/summary.json")).unwrap())
            .unwrap();
    let v = &summary["variants"][0];
    assert!(v["success_rate"]["mean"].as_f64().unwrap() >= 0.8, "{v}");
    let model = std::fs::read_to_string(dir.join("run/models/options-3/seed-0.json")).unwrap();
    assert!(model.contains("bounded/squashed_gaussian"));
    // What ran is on record and on the screen: the library's path and SHA-256.
    let library = std::fs::canonicalize(lib("optinf_plugin_squashed_gaussian")).unwrap();
    let sha = optinf_framework::plugin::file_sha256(&library).unwrap();
    let recorded: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run/plugins.json")).unwrap())
            .unwrap();
    assert_eq!(recorded[0]["name"], "bounded", "{recorded}");
    assert_eq!(recorded[0]["path"], json!(library), "{recorded}");
    assert_eq!(recorded[0]["sha256"], json!(sha), "{recorded}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!(
            "loaded plugin `bounded` from {}",
            library.display()
        )) && stderr.contains(&sha),
        "{stderr}"
    );
    // The command line's --plugin makes the kinds visible to `optinf list`.
    let list = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .arg("--plugin")
        .arg(lib("optinf_plugin_squashed_gaussian"))
        .arg("list")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&list.stdout);
    assert!(
        text.contains("bounded/squashed_gaussian") && text.contains("plugin `bounded`"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_plugin_kind_brings_its_schema_to_optinf_schema() {
    let out = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .args(["schema", "--model", "--plugin"])
        .arg(lib("optinf_plugin_squashed_gaussian"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let schema: Value = serde_json::from_slice(&out.stdout).unwrap();
    let validator = jsonschema::validator_for(&schema).unwrap();
    let spec = |sub_policy: Value| {
        json!({
            "options": 2,
            "activation": {"type": "softmax"},
            "termination": {"type": "logistic"},
            "sub_policy": sub_policy,
        })
    };
    let good = spec(json!({"type": "bounded/squashed_gaussian", "init_std": 0.5}));
    let errors: Vec<String> = validator
        .iter_errors(&good)
        .map(|e| e.to_string())
        .collect();
    assert!(errors.is_empty(), "{errors:?}");
    // The plugin's own fields are checked: a misspelt one and a negative scale are refused.
    for bad in [
        json!({"type": "bounded/squashed_gaussian", "init_sdt": 0.5}),
        json!({"type": "bounded/squashed_gaussian", "init_std": -1.0}),
    ] {
        assert!(
            !validator.is_valid(&spec(bad.clone())),
            "{bad} passed the schema"
        );
    }
    // Without the plugin, its kind is accepted by its namespaced name alone.
    let plain = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .args(["schema", "--model"])
        .output()
        .unwrap();
    let schema: Value = serde_json::from_slice(&plain.stdout).unwrap();
    let validator = jsonschema::validator_for(&schema).unwrap();
    assert!(validator.is_valid(&spec(
        json!({"type": "bounded/squashed_gaussian", "init_sdt": 0.5})
    )));
}

#[test]
fn plugin_check_catches_every_planted_bug_and_survives_a_crash_and_a_hang() {
    let out = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .args(["plugin", "check", "--timeout", "20"])
        .arg(lib("optinf_test_plugin_planted"))
        .output()
        .unwrap();
    // The host lived on: a table, a summary line and a typed error, not a crash.
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("sha256 "), "{table}");
    for (kind, check, text) in [
        (
            "planted/one_row",
            "one_row_fit",
            "fit on a batch of one row panicked",
        ),
        ("planted/nan_scale", "zero_weights_on_some_rows", "NaN"),
        (
            "planted/overshoot",
            "generalised_em",
            "lowered the objective",
        ),
        // Through the boundary the host refuses NaN parameters as soon as the object exists.
        (
            "planted/nan_parameters",
            "builds",
            "parameters() then gave parameter 2 = NaN",
        ),
        ("planted/segfault", "runs", "SIGSEGV"),
        ("planted/hang", "runs", "timed out after 20 s"),
    ] {
        let line = table
            .lines()
            .find(|l| l.starts_with(kind) && l.contains(&format!(" {check} ")))
            .unwrap_or_else(|| panic!("no `{check}` line for {kind} in\n{table}"));
        assert!(
            line.contains("FAIL") && line.contains(text),
            "{kind}: {line:?} should fail mentioning {text:?}"
        );
    }
    assert!(table.contains("while calling `log_prob`"), "{table}");
    assert!(table.contains("while calling `fit`"), "{table}");
}

/// A run whose jobs of one variant fail (a plugin panics in every method) names each failed job
/// by variant and seed, with the panic and the component, and keeps what the finished jobs
/// produced: their records and models.
#[test]
fn a_failed_job_names_its_variant_and_seed_and_the_finished_jobs_are_kept() {
    let spec_path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join("experiments/pendulum-imitation-plugin.json");
    let mut spec: Value =
        serde_json::from_str(&std::fs::read_to_string(&spec_path).unwrap()).unwrap();
    spec["plugins"] = json!([lib("optinf_test_plugin_misbehaving")]);
    spec["model"]["em"]["iterations"] = json!(3);
    spec["sweep"] = json!({
        "name": "sub",
        "path": "/model/sub_policy",
        "values": [
            {"type": "linear_gaussian", "features": "lin"},
            {"type": "misbehaving/panicky", "features": "lin"}
        ],
        "labels": ["gaussian", "panicky"]
    });
    spec["quick"] = json!({"seeds": 2, "evaluation": {"rollouts": 2}});
    let dir = std::env::temp_dir().join(format!("optinf-failed-job-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let spec_file = dir.join("spec.json");
    std::fs::write(&spec_file, spec.to_string()).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_optinf"))
        .args(["run", "--quick", "--out"])
        .arg(dir.join("run"))
        .arg(&spec_file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    for seed in 0..2 {
        assert!(
            stderr.contains(&format!("job sub-panicky/seed-{seed}: ")),
            "{stderr}"
        );
        // The finished jobs of the other variant: their records and models are kept.
        let run = dir.join("run");
        assert!(
            run.join(format!("jobs/sub-gaussian/seed-{seed}.json"))
                .is_file()
        );
        let model =
            std::fs::read_to_string(run.join(format!("models/sub-gaussian/seed-{seed}.json")))
                .unwrap();
        assert!(model.contains("linear_gaussian"), "{model}");
    }
    assert!(
        stderr.contains("misbehaving/panicky") && stderr.contains("panicked"),
        "{stderr}"
    );
    assert!(stderr.contains("2 of 4 jobs failed"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
