//! The bad-input catalogue (issue 9): every way a user can hand the program bad input that we know
//! of, each a named case. A library case builds the thing and checks the typed [`Error`] variant
//! and that the message names the place; a command-line case runs `optinf` and checks a non-zero
//! exit (not a panic) with exactly one line on stderr, `error: ...`, naming the file and the fix.
//! Each test runs its whole table and lists every failing case, not only the first; with
//! `--nocapture` it prints every case with its message. `docs/troubleshooting.md` is drawn from
//! these messages.
//!
//! Elsewhere, and not repeated here: the graph errors with a test-only feature map
//! (`tests/spec_graph.rs`), broken components under the conformance kit
//! (`components/tests/broken_components/`), the data-file checks of `framework/src/data.rs`'s
//! unit tests, and the grid-map errors of `envs/src/grid/map.rs`.

#![allow(clippy::unwrap_used)]

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use nalgebra::{DMatrix, DVector};
use optinf::experiment::RunOptions;
use optinf_framework::component::SampleWeights;
use optinf_framework::em::{PreparedData, Silent, fit};
use optinf_framework::error::{DataError, Error, RegistryError, SpecError};
use optinf_framework::plugin::{PluginError, load_plugin};
use optinf_framework::registry::{EnvironmentContext, WeighterContext};
use optinf_framework::rng::seeded;
use optinf_framework::spec::{EmSpec, InitSpec};
use optinf_framework::{
    Action, Actions, Dataset, OptionModel, Registry, RlWeights, Space, Trajectory,
};
use serde_json::{Value, json};

type Res = optinf_framework::Result<()>;

// ---------------------------------------------------------------------------------------------
// Fixtures
// ---------------------------------------------------------------------------------------------

/// The folder the test binary's profile writes libraries to (`target/<profile>`).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().unwrap().parent().unwrap().to_path_buf()
}

/// Builds the broken plugin fixtures once, with the profile of this test (as `tests/plugins.rs`).
fn built() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .arg("build")
            .arg("--quiet");
        if !cfg!(debug_assertions) {
            cmd.arg("--release");
        }
        for p in [
            "optinf-test-plugin-broken-abi",
            "optinf-test-plugin-no-entry",
            "optinf-test-plugin-misbehaving",
            "optinf-test-plugin-unnamed",
            "optinf-test-plugin-panicking-declaration",
        ] {
            cmd.args(["-p", p]);
        }
        let out = cmd.output().unwrap();
        assert!(
            out.status.success(),
            "building the plugin fixtures failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        profile_dir()
    })
}

fn lib(name: &str) -> PathBuf {
    let file = format!(
        "{}{name}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    built().join(file)
}

fn registry() -> Registry {
    optinf::registry().unwrap()
}

fn examples() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("examples")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("optinf-bad-input-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A small tabular spec: 2 options on Discrete states and actions.
fn base() -> Value {
    json!({
        "options": 2,
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular"},
        "sub_policy": {"type": "categorical"}
    })
}

/// A continuous spec on `Box(2)` states and a `Box(1)` action.
fn continuous() -> Value {
    json!({
        "options": 2,
        "activation": {"type": "softmax"},
        "termination": {"type": "logistic"},
        "sub_policy": {"type": "linear_gaussian"}
    })
}

fn parse(spec: &Value) -> optinf_framework::Result<optinf_framework::ModelSpec> {
    OptionModel::parse_spec(&spec.to_string(), "spec.json")
}

/// Builds `spec` for Discrete(3) states and Discrete(2) actions.
fn build_discrete(spec: Value) -> Res {
    build(spec, Space::discrete(3), Space::discrete(2))
}

fn build(spec: Value, obs: Space, act: Space) -> Res {
    let spec = parse(&spec)?;
    OptionModel::build(&spec, &registry(), Some(&obs), Some(&act)).map(|_| ())
}

/// Header of a demonstrations file on Discrete(2) states and Discrete(3) actions.
const HEAD_D: &str = r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":"#;
/// Header of a demonstrations file on Box(2) states and Box(1) actions.
const HEAD_B: &str = r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[null,null],"high":[null,null]},"action_space":{"type":"box","low":[-2],"high":[2]},"trajectories":"#;

fn demos(text: &str) -> Res {
    Dataset::from_json_str(text, "demos.json").map(|_| ())
}

fn demos_d(trajectories: &str) -> Res {
    demos(&format!("{HEAD_D}{trajectories}}}"))
}

fn demos_b(trajectories: &str) -> Res {
    demos(&format!("{HEAD_B}{trajectories}}}"))
}

/// A valid small data set on Discrete(3) states and Discrete(2) actions.
fn small_data() -> Dataset {
    let t = Trajectory::from_rows(
        &[vec![0.0], vec![1.0], vec![2.0], vec![1.0]],
        Actions::Discrete(vec![0, 1, 1, 0]),
    )
    .unwrap();
    Dataset::new(Space::discrete(3), Space::discrete(2), vec![t]).unwrap()
}

/// EM on `small_data` with the given RL weights.
fn fit_weighted(w: RlWeights) -> Res {
    let data = small_data();
    let spec = parse(&base()).unwrap();
    let mut model = OptionModel::for_data(&spec, &registry(), &data).unwrap();
    fit(
        &mut model,
        &data,
        Some(&w),
        &InitSpec::Perturb { scale: 0.5 },
        1,
        &EmSpec::default(),
        &mut Silent,
    )
    .map(|_| ())
}

fn env(
    kind: &str,
    params: Value,
) -> optinf_framework::Result<Box<dyn optinf_framework::Environment>> {
    registry().build_environment(
        kind,
        &params,
        &EnvironmentContext {
            place: "environment".into(),
        },
    )
}

fn grid(map: &str) -> Res {
    env("grid", json!({ "map_text": map })).map(|_| ())
}

fn grid_step(action: Action) -> Res {
    let mut e = env("two_rooms", json!({}))?;
    let mut rng = seeded(1, 0);
    e.reset(&mut rng)?;
    e.step(&action, &mut rng).map(|_| ())
}

fn load(path: &Path) -> Res {
    load_plugin(path, &mut registry()).map(|_| ())
}

/// Writes `text` to a fresh file `name` and gives its path.
fn file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("optinf-bad-input-{}-files", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn experiment(name: &str, spec: Value) -> Res {
    let p = file(name, &spec.to_string());
    optinf::experiment::read_spec(&p, false).map(|_| ())
}

/// Runs an experiment spec (which must fail before any work).
fn run_experiment(name: &str, spec: Value, resume: bool, out: Option<PathBuf>) -> Res {
    let p = file(name, &spec.to_string());
    let options = RunOptions {
        out,
        resume,
        ..RunOptions::default()
    };
    optinf::experiment::run(&p, &options).map(|_| ())
}

/// A minimal valid imitation experiment on the two-rooms grid.
fn imitation() -> Value {
    json!({
        "name": "bad-input",
        "environment": {"type": "two_rooms"},
        "data": {"type": "demonstrator", "episodes": 1},
        "model": base(),
        "seeds": 1,
        "evaluation": {"rollouts": 1}
    })
}

/// `v` with the setting at `pointer` set to `value` (its parent must exist).
fn with(mut v: Value, pointer: &str, value: Value) -> Value {
    let (parent, key) = pointer.rsplit_once('/').unwrap();
    v.pointer_mut(parent).unwrap()[key] = value;
    v
}

fn without(mut v: Value, key: &str) -> Value {
    v.as_object_mut().unwrap().remove(key);
    v
}

fn plugin_err(e: &Error) -> Option<&PluginError> {
    match e {
        Error::Plugin(p) => Some(p),
        _ => None,
    }
}

// ---------------------------------------------------------------------------------------------
// The library catalogue
// ---------------------------------------------------------------------------------------------

/// A library case: `run` must fail with an error whose root satisfies `expect` and whose message
/// (with its places) contains every string of `contains`.
struct LibCase {
    name: &'static str,
    run: fn() -> Res,
    expect: fn(&Error) -> bool,
    contains: &'static [&'static str],
}

fn lib_cases() -> Vec<LibCase> {
    vec![
        // --- malformed JSON ---
        LibCase {
            name: "spec: malformed JSON",
            run: || OptionModel::parse_spec(r#"{"options": 2,"#, "spec.json").map(|_| ()),
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["spec.json", "line 1"],
        },
        LibCase {
            name: "demonstrations: malformed JSON",
            run: || demos(r#"{"format": "optinf-demonstrations", "version": 1"#),
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["demos.json", "line 1"],
        },
        LibCase {
            name: "demonstrations: NaN is not JSON",
            run: || demos_b(r#"[{"states": [[0, NaN]], "actions": [0]}]"#),
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["demos.json", "column"],
        },
        LibCase {
            name: "demonstrations: a number too large for a float",
            run: || demos_b(r#"[{"states": [[0, 1e999]], "actions": [0]}]"#),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["demos.json", "out of range"],
        },
        // --- unknown kinds ---
        LibCase {
            name: "spec: unknown component kind",
            run: || build_discrete(with(base(), "/termination/type", json!("logisitc"))),
            expect: |e| matches!(e, Error::Registry(RegistryError::UnknownKind { kind, .. }) if kind == "logisitc"),
            contains: &["termination", "`logisitc`", "known kinds", "tabular"],
        },
        LibCase {
            name: "unknown feature-map kind",
            run: || {
                let mut s = base();
                s["features"] = json!({"f": {"type": "polynomal", "degree": 2}});
                build(s, Space::unbounded(2), Space::discrete(2))
            },
            expect: |e| matches!(e, Error::Registry(RegistryError::UnknownKind { .. })),
            contains: &["`polynomal`", "polynomial"],
        },
        LibCase {
            name: "unknown environment kind",
            run: || env("pendlum", json!({})).map(|_| ()),
            expect: |e| {
                matches!(
                    e,
                    Error::Registry(RegistryError::UnknownKind {
                        family: "environment",
                        ..
                    })
                )
            },
            contains: &["`pendlum`", "pendulum", "two_rooms"],
        },
        LibCase {
            name: "unknown weighter kind",
            run: || {
                let ctx = WeighterContext {
                    place: "weighter".into(),
                    options: 2,
                    observation_space: Space::discrete(3),
                    action_space: Space::discrete(2),
                };
                registry()
                    .build_weighter("lspj", &json!({}), &ctx)
                    .map(|_| ())
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Registry(RegistryError::UnknownKind {
                        family: "weighter",
                        ..
                    })
                )
            },
            contains: &["`lspj`", "lspi"],
        },
        // --- missing, extra, wrongly typed fields ---
        LibCase {
            name: "spec: missing field",
            run: || parse(&without(base(), "sub_policy")).map(|_| ()),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["spec.json", "missing field `sub_policy`"],
        },
        LibCase {
            name: "spec: component without \"type\"",
            run: || build_discrete(with(base(), "/sub_policy", json!({"pseudo_count": 1}))),
            expect: |e| matches!(e, Error::Registry(RegistryError::MissingType { .. })),
            contains: &["sub_policy[0]", "missing \"type\"", "categorical"],
        },
        LibCase {
            name: "spec: unknown top-level field",
            run: || {
                let mut s = base();
                s["optoins"] = json!(3);
                parse(&s).map(|_| ())
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["spec.json", "unknown field `optoins`", "expected one of"],
        },
        LibCase {
            name: "spec: unknown component field",
            run: || build_discrete(with(base(), "/sub_policy/pseudo_cont", json!(1))),
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &[
                "sub_policy[0]",
                "categorical",
                "unknown field `pseudo_cont`",
            ],
        },
        LibCase {
            name: "spec: unknown em field",
            run: || parse(&with(base(), "/em", json!({"iteratons": 5}))).map(|_| ()),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["spec.json", "em", "unknown field `iteratons`", "iterations"],
        },
        LibCase {
            name: "spec: unknown init kind",
            run: || parse(&with(base(), "/init", json!({"type": "kmeans++"}))).map(|_| ()),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["spec.json", "init", "kmeans++", "perturb"],
        },
        LibCase {
            name: "spec: wrongly typed field",
            run: || parse(&with(base(), "/options", json!("two"))).map(|_| ()),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["spec.json", "field `options`", "invalid type"],
        },
        LibCase {
            name: "spec: wrongly typed component field",
            run: || build_discrete(with(base(), "/termination/init_prob", json!("half"))),
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &["termination[0]", "field `init_prob`", "invalid type"],
        },
        LibCase {
            name: "spec: \"type\" is not a string",
            run: || build_discrete(with(base(), "/activation/type", json!(3))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["activation", "\"type\" must be a string"],
        },
        LibCase {
            name: "spec: \"features\" is not a node name",
            run: || build_discrete(with(base(), "/activation/features", json!(["state"]))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["activation", "must name one feature node"],
        },
        // --- the feature graph ---
        LibCase {
            name: "feature graph: cycle",
            run: || {
                let mut s = base();
                s["features"] = json!({
                    "a": {"type": "bias", "input": "b"},
                    "b": {"type": "bias", "input": "a"}
                });
                build(s, Space::unbounded(2), Space::discrete(2))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Cycle { .. })),
            contains: &["a -> b -> a", "cycle"],
        },
        LibCase {
            name: "feature graph: a node reads an unknown node",
            run: || {
                let mut s = base();
                s["features"] = json!({"a": {"type": "bias", "input": "b"}});
                build(s, Space::unbounded(2), Space::discrete(2))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::UnknownNode { .. })),
            contains: &["features.a", "`b`", "known nodes: state, a"],
        },
        LibCase {
            name: "feature graph: a component reads an unknown node",
            run: || build_discrete(with(base(), "/activation/features", json!("quad"))),
            expect: |e| matches!(e, Error::Spec(SpecError::UnknownNode { .. })),
            contains: &["activation", "`quad`", "known nodes"],
        },
        LibCase {
            name: "feature graph: a node named `state`",
            run: || {
                let mut s = base();
                s["features"] = json!({"state": {"type": "bias"}});
                build(s, Space::unbounded(2), Space::discrete(2))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["features.state", "raw observation"],
        },
        LibCase {
            name: "feature map: periodic dimension outside its node",
            run: || {
                let mut s = continuous();
                s["features"] = json!({"f": {"type": "periodic", "dims": [5]}});
                s["activation"]["features"] = json!("f");
                build(s, Space::unbounded(2), Space::unbounded(1))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &["features.f", "`dims` lists 5", "dimensions 0..2"],
        },
        LibCase {
            name: "feature graph: an empty input list",
            run: || {
                let mut s = continuous();
                s["features"] = json!({"f": {"type": "concat", "input": []}});
                s["activation"]["features"] = json!("f");
                build(s, Space::unbounded(2), Space::unbounded(1))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["features.f", "non-empty list"],
        },
        LibCase {
            name: "feature map: polynomial on an unbounded state",
            run: || {
                let mut s = continuous();
                s["features"] = json!({"f": {"type": "polynomial", "degree": 0}});
                s["activation"]["features"] = json!("f");
                build(s, Space::unbounded(2), Space::unbounded(1))
            },
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["features.f", "unbounded", "\"scale\""],
        },
        LibCase {
            name: "feature map: polynomial of a huge degree",
            run: || {
                let mut s = continuous();
                s["features"] = json!({"f": {"type": "polynomial", "degree": 1000000}});
                s["activation"]["features"] = json!("f");
                build(s, Space::unbounded(8), Space::unbounded(1))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &["features.f", "degree 1000000", "lower the degree"],
        },
        LibCase {
            name: "feature map: Fourier basis of a huge order",
            run: || {
                let mut s = continuous();
                s["features"] = json!({"f": {"type": "fourier", "order": 1000}});
                s["activation"]["features"] = json!("f");
                build(
                    s,
                    Space::boxed(vec![0.0; 8], vec![1.0; 8]),
                    Space::unbounded(1),
                )
            },
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &["features.f", "order 1000", "lower the order"],
        },
        LibCase {
            name: "a table too large to allocate (was an abort)",
            run: || build(base(), Space::discrete(1usize << 40), Space::discrete(2)),
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &["activation", "too large", "fourier"],
        },
        LibCase {
            name: "parameters: probability row of the wrong length",
            run: || build_discrete(with(base(), "/sub_policy/probs", json!([0.5, 0.2, 0.3]))),
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &["sub_policy[0]", "`probs` row 0 has 3 entries, expected 2"],
        },
        LibCase {
            name: "parameters: a negative probability",
            run: || build_discrete(with(base(), "/sub_policy/probs", json!([1.5, -0.5]))),
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &["sub_policy[0]", "not a probability"],
        },
        LibCase {
            name: "space: Box with low and high of other lengths",
            run: || {
                demos(
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[0, 0],"high":[1]},"action_space":{"type":"discrete","n":2},"trajectories":[]}"#,
                )
            },
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["demos.json", "low has 2 entries but high has 1"],
        },
        LibCase {
            name: "environment: negative time step",
            run: || env("pendulum", json!({"dt": -0.1})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["environment", "`dt` is -0.1", "> 0"],
        },
        LibCase {
            name: "environment: zero steps per episode",
            run: || env("two_rooms", json!({"steps": 0})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["environment", "`steps` is 0", "at least 1"],
        },
        LibCase {
            name: "weighter: discount outside [0, 1)",
            run: || {
                let ctx = WeighterContext {
                    place: "weighter".into(),
                    options: 2,
                    observation_space: Space::discrete(3),
                    action_space: Space::discrete(2),
                };
                registry()
                    .build_weighter("lspi", &json!({"gamma": 1.5}), &ctx)
                    .map(|_| ())
            },
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["weighter", "gamma = 1.5", "[0, 1)"],
        },
        LibCase {
            name: "data: final state of the wrong width",
            run: || demos_b(r#"[{"states": [[0, 0]], "actions": [0], "final_state": [1]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::Ragged {
                        field: "final_state",
                        ..
                    })
                )
            },
            contains: &["demos.json", "final_state has 1 values, expected 2"],
        },
        LibCase {
            name: "width mismatch: parameters of another width than the node",
            run: || {
                let s = with(
                    continuous(),
                    "/activation/weights",
                    json!([[1.0, 2.0, 3.0, 4.0]]),
                );
                build(s, Space::unbounded(2), Space::unbounded(1))
            },
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["activation"],
        },
        LibCase {
            name: "space mismatch: categorical sub-policy on a Box action",
            run: || build(base(), Space::discrete(3), Space::unbounded(1)),
            expect: |e| matches!(e, Error::Spec(SpecError::SpaceMismatch { .. })),
            contains: &["sub_policy[0]", "linear_gaussian"],
        },
        LibCase {
            name: "space mismatch: tabular activation on a Box state",
            run: || build(base(), Space::unbounded(2), Space::discrete(2)),
            expect: |e| matches!(e, Error::Spec(SpecError::SpaceMismatch { .. })),
            contains: &["activation"],
        },
        LibCase {
            name: "space mismatch: the spec's space disagrees with the data's",
            run: || {
                let s = with(
                    base(),
                    "/observation_space",
                    json!({"type": "discrete", "n": 5}),
                );
                build_discrete(s)
            },
            expect: |e| matches!(e, Error::Data(DataError::SpaceMismatch { .. })),
            contains: &["Discrete(3)", "Discrete(5)", "the model spec"],
        },
        LibCase {
            name: "space mismatch: data of other spaces than the model",
            run: || {
                let spec = parse(&base()).unwrap();
                let model = OptionModel::build(
                    &spec,
                    &registry(),
                    Some(&Space::discrete(5)),
                    Some(&Space::discrete(2)),
                )
                .unwrap();
                PreparedData::new(&model, &small_data()).map(|_| ())
            },
            expect: |e| matches!(e, Error::Data(DataError::SpaceMismatch { .. })),
            contains: &["observation", "Discrete(3)", "Discrete(5)"],
        },
        LibCase {
            name: "space: Discrete(0)",
            run: || {
                demos(
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":0},"action_space":{"type":"discrete","n":2},"trajectories":[]}"#,
                )
            },
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["demos.json", "invalid space: Discrete(0)", "at least 1"],
        },
        LibCase {
            name: "space: Box with low above high",
            run: || {
                demos(
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[1],"high":[0]},"action_space":{"type":"discrete","n":2},"trajectories":[]}"#,
                )
            },
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["demos.json", "invalid space: dimension 0", "interval"],
        },
        // --- NaN and infinities ---
        LibCase {
            name: "data: NaN in a state (API)",
            run: || {
                let t = Trajectory::from_rows(
                    &[vec![0.0, f64::NAN]],
                    Actions::Continuous(DMatrix::zeros(1, 1)),
                )?;
                Dataset::new(Space::unbounded(2), Space::unbounded(1), vec![t])
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::NonFinite {
                        field: "states",
                        column: 1,
                        ..
                    })
                )
            },
            contains: &["trajectory 0, step 0", "states[1] is NaN", "finite"],
        },
        LibCase {
            name: "data: infinite action (API)",
            run: || {
                let t = Trajectory::from_rows(
                    &[vec![0.0, 0.0], vec![1.0, 1.0]],
                    Actions::Continuous(DMatrix::from_row_slice(2, 1, &[0.0, f64::INFINITY])),
                )?;
                Dataset::new(Space::unbounded(2), Space::unbounded(1), vec![t])
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::NonFinite {
                        field: "actions",
                        step: 1,
                        ..
                    })
                )
            },
            contains: &["trajectory 0, step 1", "inf"],
        },
        LibCase {
            name: "data: infinite reward (API)",
            run: || {
                let t = Trajectory::from_rows(&[vec![0.0]], Actions::Discrete(vec![0]))?
                    .with_rewards(vec![f64::NEG_INFINITY])?;
                Dataset::new(Space::discrete(3), Space::discrete(2), vec![t])
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::NonFinite {
                        field: "rewards",
                        ..
                    })
                )
            },
            contains: &["rewards[0] is -inf"],
        },
        // --- empty data ---
        LibCase {
            name: "data: empty data set (file)",
            run: || demos_d("[]"),
            expect: |e| matches!(e, Error::Data(DataError::NoTrajectories)),
            contains: &["demos.json", "no trajectories"],
        },
        LibCase {
            name: "data: empty data set (API)",
            run: || {
                Dataset::new(Space::discrete(3), Space::discrete(2), vec![])
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| matches!(e, Error::Data(DataError::NoTrajectories)),
            contains: &["at least one"],
        },
        LibCase {
            name: "data: zero-length trajectory (file)",
            run: || {
                demos_d(r#"[{"states": [[0]], "actions": [0]}, {"states": [], "actions": []}]"#)
            },
            expect: |e| matches!(e, Error::Data(DataError::EmptyTrajectory { trajectory: 1 })),
            contains: &["demos.json", "trajectory 1 has no steps"],
        },
        LibCase {
            name: "data: zero-length trajectory (API)",
            run: || {
                Trajectory::new(DMatrix::zeros(0, 1), Actions::Discrete(vec![]))
                    .map(|_| ())
                    .map_err(Error::from)
            },
            expect: |e| matches!(e, Error::Data(DataError::EmptyTrajectory { .. })),
            contains: &["no steps"],
        },
        // --- rows that do not fit their space ---
        LibCase {
            name: "data: action outside its Discrete space",
            run: || demos_d(r#"[{"states": [[0], [1]], "actions": [2, 3]}]"#),
            expect: |e| matches!(e, Error::Data(DataError::OutOfSpace { step: 1, .. })),
            contains: &["demos.json", "trajectory 0, step 1", "Discrete(3)", "0..3"],
        },
        LibCase {
            name: "data: a fractional discrete action",
            run: || demos_d(r#"[{"states": [[0]], "actions": [1.5]}]"#),
            expect: |e| matches!(e, Error::Data(DataError::OutOfSpace { .. })),
            contains: &["demos.json", "1.5", "integer"],
        },
        LibCase {
            name: "data: a state outside its Discrete space",
            run: || demos_d(r#"[{"states": [[0], [-1]], "actions": [0, 0]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::OutOfSpace {
                        field: "states",
                        ..
                    })
                )
            },
            contains: &["demos.json", "trajectory 0, step 1", "Discrete(2)"],
        },
        LibCase {
            name: "data: a continuous action for a discrete space",
            run: || demos_d(r#"[{"states": [[0]], "actions": [[0.5, 1]]}]"#),
            expect: |e| matches!(e, Error::Data(DataError::ActionKind { .. })),
            contains: &["demos.json", "expected a discrete"],
        },
        LibCase {
            name: "data: state row of the wrong width",
            run: || demos_b(r#"[{"states": [[0, 0], [1]], "actions": [0, 0]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::Ragged {
                        step: 1,
                        expected: 2,
                        found: 1,
                        ..
                    })
                )
            },
            contains: &["demos.json", "trajectory 0, step 1", "expected 2"],
        },
        LibCase {
            name: "data: action row of the wrong width",
            run: || demos_b(r#"[{"states": [[0, 0]], "actions": [[1, 2]]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::Ragged {
                        field: "actions",
                        ..
                    })
                )
            },
            contains: &["demos.json", "actions has 2 values, expected 1"],
        },
        LibCase {
            name: "data: fewer actions than states",
            run: || demos_d(r#"[{"states": [[0], [1]], "actions": [0]}]"#),
            expect: |e| matches!(e, Error::Data(DataError::LengthMismatch { .. })),
            contains: &["demos.json", "actions has 1 entries but there are 2 states"],
        },
        LibCase {
            name: "data: rewards of the wrong length",
            run: || demos_d(r#"[{"states": [[0], [1]], "actions": [0, 1], "rewards": [1]}]"#),
            expect: |e| {
                matches!(
                    e,
                    Error::Data(DataError::LengthMismatch {
                        field: "rewards",
                        ..
                    })
                )
            },
            contains: &["demos.json", "rewards has 1 entries"],
        },
        LibCase {
            name: "data: latent options without terminations",
            run: || demos_d(r#"[{"states": [[0]], "actions": [0], "options": [0]}]"#),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["demos.json", "trajectory 0", "give both or neither"],
        },
        LibCase {
            name: "data: unknown trajectory field",
            run: || demos_d(r#"[{"states": [[0]], "actions": [0], "reward": [1]}]"#),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["demos.json", "unknown field `reward`", "rewards"],
        },
        LibCase {
            name: "demonstrations: wrong format name",
            run: || {
                demos(&format!(
                    "{}[]}}",
                    HEAD_D.replace("optinf-demonstrations", "optinf-model")
                ))
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &[
                "demos.json",
                "\"optinf-model\"",
                "expected \"optinf-demonstrations\"",
            ],
        },
        LibCase {
            name: "demonstrations: unsupported version",
            run: || {
                demos(&format!(
                    "{}[]}}",
                    HEAD_D.replace("\"version\":1", "\"version\":2")
                ))
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["demos.json", "version 2", "reads version 1"],
        },
        LibCase {
            name: "action outside its space: environment step",
            run: || grid_step(Action::Discrete(7)),
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["two_rooms", "action 7 is outside Discrete(4)"],
        },
        LibCase {
            name: "action of the wrong kind: environment step",
            run: || grid_step(Action::Continuous(vec![0.5])),
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["two_rooms", "discrete action in 0..4"],
        },
        LibCase {
            name: "environment: step before reset",
            run: || {
                let mut e = env("two_rooms", json!({}))?;
                e.step(&Action::Discrete(0), &mut seeded(1, 0)).map(|_| ())
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["two_rooms", "call reset"],
        },
        LibCase {
            name: "environment: unknown setting",
            run: || env("pendulum", json!({"max_torqe": 5})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(SpecError::InvalidParams { .. })),
            contains: &["environment", "unknown field `max_torqe`"],
        },
        // --- RL weights ---
        LibCase {
            name: "RL weights: NaN",
            run: || {
                fit_weighted(RlWeights::new(vec![DVector::from_vec(vec![
                    0.0,
                    f64::NAN,
                    0.0,
                    0.0,
                ])]))
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "trajectory 0, step 1", "NaN"],
        },
        LibCase {
            name: "RL weights: infinite",
            run: || {
                fit_weighted(RlWeights::new(vec![DVector::from_vec(vec![
                    0.0,
                    0.0,
                    f64::INFINITY,
                    0.0,
                ])]))
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "step 2", "finite"],
        },
        LibCase {
            name: "RL weights: one per trajectory",
            run: || fit_weighted(RlWeights::new(vec![DVector::zeros(4), DVector::zeros(4)])),
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "2 weight vectors for 1 trajectories"],
        },
        LibCase {
            name: "RL weights: one per step",
            run: || fit_weighted(RlWeights::new(vec![DVector::zeros(3)])),
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "3 weights for 4 steps"],
        },
        LibCase {
            name: "RL weights: negative posterior power",
            run: || {
                let mut w = RlWeights::new(vec![DVector::zeros(4)]);
                w.posterior_power = -1.0;
                fit_weighted(w)
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["RL weights", "posterior power -1"],
        },
        LibCase {
            name: "sample weights: negative",
            run: || {
                let spec = parse(&base()).unwrap();
                let mut model = OptionModel::for_data(&spec, &registry(), &small_data()).unwrap();
                let phi = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
                model
                    .sub_policy_mut(0)
                    .fit(
                        &phi,
                        &Actions::Discrete(vec![0, 1]),
                        SampleWeights::new(&[1.0, -1.0]),
                    )
                    .map(|_| ())
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["weight 1 is -1", "non-negative"],
        },
        LibCase {
            name: "sample weights: NaN",
            run: || {
                let spec = parse(&base()).unwrap();
                let mut model = OptionModel::for_data(&spec, &registry(), &small_data()).unwrap();
                let phi = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
                model
                    .termination_mut(0)
                    .fit(&phi, &[1.0, 0.0], SampleWeights::new(&[f64::NAN, 1.0]))
                    .map(|_| ())
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["weight 0 is NaN", "finite"],
        },
        // --- model settings ---
        LibCase {
            name: "zero options",
            run: || build_discrete(with(base(), "/options", json!(0))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "options"),
            contains: &["options", "at least one"],
        },
        LibCase {
            name: "too many options (was an abort)",
            run: || build_discrete(with(base(), "/options", json!(1u64 << 40))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "options"),
            contains: &["options", "exceed the limit of 1000"],
        },
        LibCase {
            name: "per-option list of the wrong length",
            run: || build_discrete(with(base(), "/termination", json!([{"type": "tabular"}]))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["termination", "lists 1 objects for 2 options"],
        },
        LibCase {
            name: "em: damping 0",
            run: || build_discrete(with(base(), "/em", json!({"damping": 0.0}))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["em.damping", "(0, 1]"],
        },
        LibCase {
            name: "em: zero restarts",
            run: || build_discrete(with(base(), "/em", json!({"restarts": 0}))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["em.restarts", "at least 1"],
        },
        LibCase {
            name: "em: negative tolerance",
            run: || build_discrete(with(base(), "/em", json!({"tolerance": -1.0}))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["em.tolerance", "≥ 0"],
        },
        LibCase {
            name: "init: k-means with zero restarts",
            run: || {
                build_discrete(with(
                    base(),
                    "/init",
                    json!({"type": "kmeans", "restarts": 0}),
                ))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["init.restarts", "at least 1"],
        },
        LibCase {
            name: "init: negative perturbation",
            run: || {
                build_discrete(with(
                    base(),
                    "/init",
                    json!({"type": "perturb", "scale": -1.0}),
                ))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["init.scale", "≥ 0"],
        },
        LibCase {
            name: "saved model: unsupported version",
            run: || {
                build_discrete(with(
                    with(base(), "/format", json!("optinf-model")),
                    "/version",
                    json!(99),
                ))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "version"),
            contains: &["version 99", "reads version 1"],
        },
        LibCase {
            name: "saved model: wrong format name",
            run: || build_discrete(with(base(), "/format", json!("optinf-demonstrations"))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "format"),
            contains: &["format", "\"optinf-model\""],
        },
        LibCase {
            name: "saved model: file that does not exist",
            run: || OptionModel::load("no/such/model.json", &registry()).map(|_| ()),
            expect: |e| matches!(e, Error::Io { .. }),
            contains: &["no/such/model.json"],
        },
        LibCase {
            name: "saved model: a spec without its spaces",
            run: || {
                let p = file("spaceless.json", &base().to_string());
                OptionModel::load(&p, &registry()).map(|_| ())
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["spaceless.json", "observation_space", "unknown"],
        },
        // --- grid maps ---
        LibCase {
            name: "grid map: no start",
            run: || grid("...\n..G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &[
                "environment",
                "map_text",
                "line 2, column 4",
                "without a start `S`",
                "mark exactly one",
            ],
        },
        LibCase {
            name: "grid map: no goal",
            run: || grid("S..\n...\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["without a goal `G`"],
        },
        LibCase {
            name: "grid map: two starts",
            run: || grid("S.S\n..G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["line 1, column 3", "second start"],
        },
        LibCase {
            name: "grid map: goal walled off",
            run: || grid("S#.\n##G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["cannot be reached", "open a path"],
        },
        LibCase {
            name: "grid map: unknown character",
            run: || grid("S.x\n..G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["line 1, column 3", "'x'"],
        },
        LibCase {
            name: "grid map: ragged rows",
            run: || grid("S..\n.G\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["line 2", "same length"],
        },
        LibCase {
            name: "grid map: empty",
            run: || grid("\n\n"),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["map is empty"],
        },
        LibCase {
            name: "grid map: file that does not exist",
            run: || env("grid", json!({"map": "no-such-map.txt"})).map(|_| ()),
            expect: |e| matches!(e, Error::Io { .. }),
            contains: &["no-such-map.txt"],
        },
        LibCase {
            name: "grid map: both a file and a text",
            run: || env("grid", json!({"map": "m.txt", "map_text": "S.G"})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["not both"],
        },
        LibCase {
            name: "grid: success probability above 1",
            run: || env("two_rooms", json!({"success_prob": 1.5})).map(|_| ()),
            expect: |e| matches!(e, Error::Spec(_)),
            contains: &["success_prob"],
        },
        // --- plugins ---
        LibCase {
            name: "plugin: missing file",
            run: || load(Path::new("no/such/plugin.so")),
            expect: |e| matches!(plugin_err(e), Some(PluginError::Open { .. })),
            contains: &["no/such/plugin.so", "cannot load the plugin library"],
        },
        LibCase {
            name: "plugin: not a library",
            run: || load(&file("not-a-library.so", "not a library")),
            expect: |e| matches!(plugin_err(e), Some(PluginError::Open { .. })),
            contains: &["not-a-library.so", "cdylib"],
        },
        LibCase {
            name: "plugin: another ABI version",
            run: || load(&lib("optinf_test_plugin_broken_abi")),
            expect: |e| {
                matches!(
                    plugin_err(e),
                    Some(PluginError::AbiMismatch { plugin: 999, .. })
                )
            },
            contains: &[
                "optinf_test_plugin_broken_abi",
                "ABI version 999",
                "rebuild",
            ],
        },
        LibCase {
            name: "plugin: no entry point",
            run: || load(&lib("optinf_test_plugin_no_entry")),
            expect: |e| matches!(plugin_err(e), Some(PluginError::MissingEntryPoint { .. })),
            contains: &["optinf_test_plugin_no_entry", "export_plugin!"],
        },
        LibCase {
            name: "plugin: panics while declaring",
            run: || load(&lib("optinf_test_plugin_panicking_declaration")),
            expect: |e| matches!(plugin_err(e), Some(PluginError::BadPlugin { .. })),
            contains: &[
                "optinf_test_plugin_panicking_declaration",
                "panicked while declaring",
                "this declaration is broken on purpose",
            ],
        },
        LibCase {
            name: "plugin: kinds that clash with built-ins",
            run: || load(&lib("optinf_test_plugin_unnamed")),
            expect: |e| plugin_err(e).is_some(),
            contains: &["optinf_test_plugin_unnamed", "clash with built-in"],
        },
        LibCase {
            name: "plugin: a method that panics",
            run: || {
                let mut r = registry();
                load_plugin(&lib("optinf_test_plugin_misbehaving"), &mut r)?;
                let s = with(
                    continuous(),
                    "/sub_policy",
                    json!({"type": "misbehaving/panicky"}),
                );
                let spec = parse(&s)?;
                let model = OptionModel::build(
                    &spec,
                    &r,
                    Some(&Space::unbounded(2)),
                    Some(&Space::unbounded(1)),
                )?;
                let phi = DMatrix::zeros(1, 2);
                model.sub_policies()[0]
                    .component
                    .log_prob(&phi, &Actions::Continuous(DMatrix::zeros(1, 1)))
                    .map(|_| ())
            },
            expect: |e| matches!(plugin_err(e), Some(PluginError::Panic { .. })),
            contains: &[
                "misbehaving/panicky",
                "log_prob panicked",
                "broken on purpose",
            ],
        },
        LibCase {
            name: "plugin: a method that returns NaN",
            run: || {
                let mut r = registry();
                load_plugin(&lib("optinf_test_plugin_misbehaving"), &mut r)?;
                let s = with(
                    continuous(),
                    "/activation",
                    json!({"type": "misbehaving/nan"}),
                );
                let spec = parse(&s)?;
                let model = OptionModel::build(
                    &spec,
                    &r,
                    Some(&Space::unbounded(2)),
                    Some(&Space::unbounded(1)),
                )?;
                model
                    .activation()
                    .component
                    .log_probs(&DMatrix::zeros(1, 2))
                    .map(|_| ())
            },
            expect: |e| matches!(plugin_err(e), Some(PluginError::BadOutput { .. })),
            contains: &["misbehaving/nan", "NaN"],
        },
        // --- experiment specs ---
        LibCase {
            name: "experiment: unknown field",
            run: || {
                let mut s = imitation();
                s["sede"] = json!(1);
                experiment("exp-extra.json", s)
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["exp-extra.json", "unknown field `sede`"],
        },
        LibCase {
            name: "experiment: zero seeds",
            run: || experiment("exp-seeds.json", with(imitation(), "/seeds", json!(0))),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "seeds"),
            contains: &["exp-seeds.json", "seeds", "a count ≥ 1"],
        },
        LibCase {
            name: "experiment: negative seed",
            run: || experiment("exp-neg.json", with(imitation(), "/seeds", json!([0, -1]))),
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["exp-neg.json", "field `seeds`", "whole numbers ≥ 0"],
        },
        LibCase {
            name: "experiment: imitation without data",
            run: || experiment("exp-nodata.json", without(imitation(), "data")),
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "data"),
            contains: &["exp-nodata.json", "\"type\": \"demonstrator\""],
        },
        LibCase {
            name: "experiment: reinforcement without a weighter",
            run: || {
                experiment(
                    "exp-rl.json",
                    with(imitation(), "/kind", json!("reinforcement")),
                )
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "weighter"),
            contains: &["exp-rl.json", "lspi", "optinf list"],
        },
        LibCase {
            name: "experiment: RL loop with zero episodes",
            run: || {
                let mut s = with(imitation(), "/kind", json!("reinforcement"));
                s["weighter"] = json!({"type": "lspi"});
                s["rl"] = json!({"iterations": 3, "episodes": 0});
                experiment("exp-rl0.json", s)
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["exp-rl0.json", "episodes must be at least 1"],
        },
        LibCase {
            name: "experiment: sweep with a misspelt field",
            run: || {
                let mut s = imitation();
                s["sweep"] = json!({"name": "options", "pth": "/model/options", "values": [1, 2]});
                experiment("exp-sweep-field.json", s)
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &["exp-sweep-field.json", "sweep", "unknown field `pth`"],
        },
        LibCase {
            name: "experiment: sweep labels of the wrong count",
            run: || {
                let mut s = imitation();
                s["sweep"] = json!({"name": "options", "path": "/model/options", "values": [1, 2], "labels": ["one"]});
                experiment("exp-labels.json", s)
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { .. })),
            contains: &["exp-labels.json", "1 labels for 2 values"],
        },
        LibCase {
            name: "experiment: sweep path that names no setting",
            run: || {
                let mut s = imitation();
                s["sweep"] = json!({"name": "options", "path": "/model/optoins", "values": [1, 2]});
                let dir = scratch("sweep-path");
                run_experiment("exp-path.json", s, false, Some(dir.join("run")))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "sweep.path"),
            contains: &["exp-path.json", "/model/optoins", "JSON pointer"],
        },
        LibCase {
            name: "experiment: a variant that does not build",
            run: || {
                let mut s = imitation();
                s["sweep"] = json!({"name": "options", "path": "/model/options", "values": [2, 0]});
                let dir = scratch("sweep-zero");
                run_experiment("exp-zero.json", s, false, Some(dir.join("run")))
            },
            expect: |e| matches!(e, Error::Spec(SpecError::Invalid { place, .. }) if place == "options"),
            contains: &["exp-zero.json", "variant options-0", "at least one"],
        },
        LibCase {
            name: "experiment: --resume of a folder that does not exist",
            run: || {
                let dir = scratch("resume");
                run_experiment(
                    "exp-resume.json",
                    imitation(),
                    true,
                    Some(dir.join("nowhere")),
                )
            },
            expect: |e| matches!(e, Error::Input { .. }),
            contains: &["nowhere", "not a run folder"],
        },
    ]
}

#[test]
fn library_bad_input_catalogue() {
    let cases = lib_cases();
    let mut failures = Vec::new();
    for case in &cases {
        let outcome = catch_unwind(AssertUnwindSafe(case.run));
        let problem = match outcome {
            Err(_) => Some("panicked".to_string()),
            Ok(Ok(())) => Some("did not fail".to_string()),
            Ok(Err(e)) => {
                let message = e.to_string();
                println!("{} → {message}", case.name);
                let mut problems = Vec::new();
                if !(case.expect)(e.root()) {
                    problems.push(format!("unexpected variant {:?}", e.root()));
                }
                for s in case.contains {
                    if !message.contains(s) {
                        problems.push(format!("lacks {s:?}"));
                    }
                }
                if message.contains('\n') {
                    problems.push("is more than one line".into());
                }
                (!problems.is_empty())
                    .then(|| format!("{}; message: {message}", problems.join(", ")))
            }
        };
        if let Some(p) = problem {
            failures.push(format!("  {}: {p}", case.name));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} library cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// The command-line catalogue
// ---------------------------------------------------------------------------------------------

/// A command-line case: the files to write into a fresh folder (the working directory), the
/// arguments, and what the one-line message must contain. In files and arguments, `{ex}` is the
/// examples folder and `{lib:NAME}` the path of plugin library NAME.
struct CliCase {
    name: &'static str,
    files: &'static [(&'static str, &'static str)],
    args: &'static [&'static str],
    contains: &'static [&'static str],
}

const EXP_OK: &str = r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}, "seeds": 1, "evaluation": {"rollouts": 1}}"#;

const FIT: &[&str] = &[
    "fit",
    "--spec",
    "spec.json",
    "--data",
    "{ex}/tabular-demos.json",
    "--out",
    "model.json",
];
const FIT_DATA: &[&str] = &[
    "fit",
    "--spec",
    "{ex}/tabular-spec.json",
    "--data",
    "demos.json",
    "--out",
    "model.json",
];

fn cli_cases() -> Vec<CliCase> {
    vec![
        // --- optinf fit: the spec ---
        CliCase {
            name: "fit: malformed spec JSON",
            files: &[("spec.json", r#"{"options": 2,"#)],
            args: FIT,
            contains: &["spec.json", "line 1"],
        },
        CliCase {
            name: "fit: unknown kind",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "logisitc"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "termination[0]", "`logisitc`", "known kinds"],
        },
        CliCase {
            name: "fit: unknown field",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "extra": 1}"#,
            )],
            args: FIT,
            contains: &["spec.json", "unknown field `extra`", "expected one of"],
        },
        CliCase {
            name: "fit: unknown component field",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular", "init_prb": 0.5}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &[
                "spec.json",
                "termination[0]",
                "unknown field `init_prb`",
                "init_prob",
            ],
        },
        CliCase {
            name: "fit: missing field",
            files: &[(
                "spec.json",
                r#"{"options": 2, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "missing field `activation`"],
        },
        CliCase {
            name: "fit: wrongly typed field",
            files: &[(
                "spec.json",
                r#"{"options": "two", "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "field `options`", "invalid type"],
        },
        CliCase {
            name: "fit: feature-graph cycle",
            files: &[(
                "spec.json",
                r#"{"options": 2, "features": {"a": {"type": "concat", "input": ["b"]}, "b": {"type": "concat", "input": ["a"]}}, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "a -> b -> a", "lead back to `state`"],
        },
        CliCase {
            name: "fit: unknown feature node",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular", "features": "quad"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "activation", "`quad`", "known nodes: state"],
        },
        CliCase {
            name: "fit: component that does not fit the action space",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "linear_gaussian"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "sub_policy[0]", "categorical"],
        },
        CliCase {
            name: "fit: spec space that disagrees with the data",
            files: &[(
                "spec.json",
                r#"{"options": 2, "observation_space": {"type": "discrete", "n": 5}, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "Discrete(5)", "Discrete(2)"],
        },
        CliCase {
            name: "fit: zero options",
            files: &[(
                "spec.json",
                r#"{"options": 0, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "options", "at least one"],
        },
        CliCase {
            name: "fit: damping 0",
            files: &[(
                "spec.json",
                r#"{"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "em": {"damping": 0}}"#,
            )],
            args: FIT,
            contains: &["spec.json", "em.damping", "(0, 1]"],
        },
        CliCase {
            name: "fit: spec names a plugin that does not exist",
            files: &[(
                "spec.json",
                r#"{"options": 2, "plugins": ["no-such-plugin.so"], "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}"#,
            )],
            args: FIT,
            contains: &["no-such-plugin.so", "cannot load the plugin library"],
        },
        // --- optinf fit: the data ---
        CliCase {
            name: "fit: malformed demonstrations JSON (was in tests/cli.rs)",
            files: &[(
                "demos.json",
                r#"{"format": "optinf-demonstrations", "version": 1,"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "line 1"],
        },
        CliCase {
            name: "fit: NaN in the data",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[NaN]],"actions":[0]}]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "line 1, column"],
        },
        CliCase {
            name: "fit: empty data set",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "no trajectories", "give at least one"],
        },
        CliCase {
            name: "fit: zero-length trajectory",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[],"actions":[]}]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "trajectory 0 has no steps", "remove it"],
        },
        CliCase {
            name: "fit: action outside its space",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0],[1]],"actions":[0,3]}]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "trajectory 0, step 1", "Discrete(3)", "0..3"],
        },
        CliCase {
            name: "fit: state row of the wrong width",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0],[1,0]],"actions":[0,1]}]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "trajectory 0, step 1", "expected 1"],
        },
        CliCase {
            name: "fit: demonstrations of another version",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":7,"observation_space":{"type":"discrete","n":2},"action_space":{"type":"discrete","n":3},"trajectories":[]}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json", "version 7", "reads version 1"],
        },
        CliCase {
            name: "fit: a model file given as demonstrations",
            files: &[(
                "demos.json",
                r#"{"format": "optinf-model", "version": 1, "options": 2}"#,
            )],
            args: FIT_DATA,
            contains: &["demos.json"],
        },
        CliCase {
            name: "fit: data file that does not exist",
            files: &[],
            args: FIT_DATA,
            contains: &["demos.json", "No such file"],
        },
        CliCase {
            name: "fit: data whose spaces do not fit the spec",
            files: &[(
                "demos.json",
                r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[null],"high":[null]},"action_space":{"type":"discrete","n":3},"trajectories":[{"states":[[0.5]],"actions":[0]}]}"#,
            )],
            args: FIT_DATA,
            contains: &["tabular-spec.json", "activation"],
        },
        // --- optinf fit: the command line ---
        CliCase {
            name: "fit: --out exists",
            files: &[("model.json", "{}")],
            args: &[
                "fit",
                "--spec",
                "{ex}/tabular-spec.json",
                "--data",
                "{ex}/tabular-demos.json",
                "--out",
                "model.json",
            ],
            contains: &["model.json", "already exists", "--force"],
        },
        CliCase {
            name: "fit: --seed that is not a number",
            files: &[],
            args: &[
                "fit",
                "--spec",
                "{ex}/tabular-spec.json",
                "--data",
                "{ex}/tabular-demos.json",
                "--out",
                "model.json",
                "--seed",
                "seven",
            ],
            contains: &["'seven'", "--seed <SEED>", "invalid digit", "--help"],
        },
        CliCase {
            name: "fit: a required flag left out",
            files: &[],
            args: &[
                "fit",
                "--spec",
                "{ex}/tabular-spec.json",
                "--out",
                "model.json",
            ],
            contains: &["--data <DATA>", "usage: optinf fit", "--help"],
        },
        CliCase {
            name: "unknown subcommand",
            files: &[],
            args: &["fitt"],
            contains: &["fitt", "fit", "--help"],
        },
        CliCase {
            name: "fit: a plugin method panics during EM",
            files: &[
                (
                    "spec.json",
                    r#"{"options": 1, "plugins": ["{lib:optinf_test_plugin_misbehaving}"], "activation": {"type": "softmax"}, "termination": {"type": "constant", "p": 0.5}, "sub_policy": {"type": "misbehaving/panicky"}, "init": {"type": "none"}}"#,
                ),
                (
                    "demos.json",
                    r#"{"format":"optinf-demonstrations","version":1,"observation_space":{"type":"box","low":[-1,-1],"high":[1,1]},"action_space":{"type":"box","low":[-1],"high":[1]},"trajectories":[{"states":[[0,0],[0.5,0.5]],"actions":[0,0.5]}]}"#,
                ),
            ],
            args: &[
                "fit",
                "--quiet",
                "--spec",
                "spec.json",
                "--data",
                "demos.json",
                "--out",
                "model.json",
            ],
            contains: &[
                "demos.json",
                "misbehaving/panicky",
                "panicked",
                "broken on purpose",
            ],
        },
        // --- optinf score ---
        CliCase {
            name: "score: model file that does not exist",
            files: &[],
            args: &[
                "score",
                "--model",
                "nope.json",
                "--data",
                "{ex}/tabular-demos.json",
            ],
            contains: &["nope.json", "No such file"],
        },
        CliCase {
            name: "score: corrupted model file",
            files: &[(
                "model.json",
                "{\"format\": \"optinf-model\", \"version\": 1, \"options\": 2, \"activation\": {\"type\": \"tab",
            )],
            args: &[
                "score",
                "--model",
                "model.json",
                "--data",
                "{ex}/tabular-demos.json",
            ],
            contains: &["model.json", "line 1"],
        },
        CliCase {
            name: "score: a demonstrations file given as the model",
            files: &[],
            args: &[
                "score",
                "--model",
                "{ex}/tabular-demos.json",
                "--data",
                "{ex}/tabular-demos.json",
            ],
            contains: &["tabular-demos.json", "unknown field"],
        },
        CliCase {
            name: "score: a spec without spaces given as the model",
            files: &[],
            args: &[
                "score",
                "--model",
                "{ex}/tabular-spec.json",
                "--data",
                "{ex}/tabular-demos.json",
            ],
            contains: &[
                "tabular-spec.json",
                "observation_space",
                "saved by `optinf fit`",
            ],
        },
        CliCase {
            name: "score: model of another format version",
            files: &[(
                "model.json",
                r#"{"format": "optinf-model", "version": 99, "options": 2, "observation_space": {"type": "discrete", "n": 2}, "action_space": {"type": "discrete", "n": 3}, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "init": {"type": "none"}}"#,
            )],
            args: &[
                "score",
                "--model",
                "model.json",
                "--data",
                "{ex}/tabular-demos.json",
            ],
            contains: &["model.json", "version 99", "reads version 1"],
        },
        CliCase {
            name: "score: data of other spaces than the model",
            files: &[(
                "model.json",
                r#"{"format": "optinf-model", "version": 1, "options": 2, "observation_space": {"type": "discrete", "n": 5}, "action_space": {"type": "discrete", "n": 3}, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "init": {"type": "none"}}"#,
            )],
            args: &[
                "score",
                "--model",
                "model.json",
                "--data",
                "{ex}/tabular-demos.json",
            ],
            contains: &[
                "tabular-demos.json",
                "observation space is Discrete(2)",
                "Discrete(5)",
            ],
        },
        CliCase {
            name: "score: --posteriors exists",
            files: &[("post.json", "{}")],
            args: &[
                "score",
                "--model",
                "{ex}/tabular-spec.json",
                "--data",
                "{ex}/tabular-demos.json",
                "--posteriors",
                "post.json",
            ],
            contains: &["post.json", "already exists", "--force"],
        },
        // --- optinf run / plot ---
        CliCase {
            name: "run: experiment spec that does not exist",
            files: &[],
            args: &["run", "nope.json", "--out", "run"],
            contains: &["nope.json", "No such file"],
        },
        CliCase {
            name: "run: malformed experiment spec",
            files: &[("exp.json", r#"{"name": "x",,}"#)],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "line 1, column 14", "key must be a string"],
        },
        CliCase {
            name: "run: unknown field",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {}, "sedes": 3}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "unknown field `sedes`", "seeds"],
        },
        CliCase {
            name: "run: sweep path that names no setting",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}, "sweep": {"name": "k", "path": "model/options", "values": [1, 2]}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &[
                "exp.json",
                "sweep.path",
                "`model/options`",
                "JSON pointer such as /model/options",
            ],
        },
        CliCase {
            name: "run: zero seeds",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {}, "seeds": 0}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "seeds", "a count ≥ 1"],
        },
        CliCase {
            name: "run: seeds that are not whole numbers",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {}, "seeds": 2.5}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "field `seeds`", "2.5", "whole number"],
        },
        CliCase {
            name: "run: unknown environment kind",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_room"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "`two_room`", "known kinds", "two_rooms"],
        },
        CliCase {
            name: "run: grid map without a start",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "grid", "map_text": "...\n..G"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &[
                "exp.json",
                "environment",
                "without a start `S`",
                "mark exactly one",
            ],
        },
        CliCase {
            name: "run: model with zero options",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 0, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "variant main: model", "at least one"],
        },
        CliCase {
            name: "run: model with an unknown field",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "demonstrator", "episodes": 1}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}, "em": {"iters": 3}}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["exp.json", "model", "em", "unknown field `iters`"],
        },
        CliCase {
            name: "run: --resume of a folder that does not exist",
            files: &[("exp.json", EXP_OK)],
            args: &["run", "exp.json", "--resume", "--out", "nowhere"],
            contains: &["nowhere", "not a run folder", "optinf run"],
        },
        CliCase {
            name: "run: --resume without --out",
            files: &[("exp.json", EXP_OK)],
            args: &["run", "exp.json", "--resume"],
            contains: &["--resume", "--out DIR"],
        },
        CliCase {
            name: "run: --out exists",
            files: &[("exp.json", EXP_OK), ("run/x", "")],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["run", "already exists", "--force"],
        },
        CliCase {
            name: "run: data file that does not exist",
            files: &[(
                "exp.json",
                r#"{"name": "bad-input", "environment": {"type": "two_rooms"}, "data": {"type": "file", "path": "missing-demos.json"}, "model": {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"}, "sub_policy": {"type": "categorical"}}, "evaluation": {"rollouts": 1}}"#,
            )],
            args: &["run", "exp.json", "--out", "run"],
            contains: &["missing-demos.json", "No such file"],
        },
        CliCase {
            name: "plot: not a run folder",
            files: &[("empty/x", "")],
            args: &["plot", "empty"],
            contains: &["empty", "not a run folder", "spec.json"],
        },
        // --- plugins ---
        CliCase {
            name: "--plugin: missing file",
            files: &[],
            args: &["--plugin", "no-such-plugin.so", "list"],
            contains: &[
                "no-such-plugin.so",
                "cannot load the plugin library",
                "cdylib",
            ],
        },
        CliCase {
            name: "--plugin: not a library",
            files: &[("fake.so", "this is text")],
            args: &["--plugin", "fake.so", "list"],
            contains: &["fake.so", "cannot load the plugin library"],
        },
        CliCase {
            name: "--plugin: another ABI version",
            files: &[],
            args: &["--plugin", "{lib:optinf_test_plugin_broken_abi}", "list"],
            contains: &[
                "optinf_test_plugin_broken_abi",
                "ABI version 999",
                "rebuild the plugin",
            ],
        },
        CliCase {
            name: "--plugin: no entry point",
            files: &[],
            args: &["--plugin", "{lib:optinf_test_plugin_no_entry}", "list"],
            contains: &[
                "optinf_test_plugin_no_entry",
                "not an optinf plugin",
                "export_plugin!",
            ],
        },
        CliCase {
            name: "--plugin: panics while declaring",
            files: &[],
            args: &[
                "--plugin",
                "{lib:optinf_test_plugin_panicking_declaration}",
                "list",
            ],
            contains: &[
                "optinf_test_plugin_panicking_declaration",
                "panicked while declaring",
            ],
        },
        CliCase {
            name: "plugin check: missing file",
            files: &[],
            args: &["plugin", "check", "no-such-plugin.so"],
            contains: &["no-such-plugin.so", "cannot load the plugin library"],
        },
        // --- optinf demos ---
        CliCase {
            name: "demos: grid map file without a start",
            files: &[("map.txt", "....\n...G\n")],
            args: &[
                "demos",
                "--env",
                "grid",
                "--env-params",
                r#"{"map": "map.txt"}"#,
                "--out",
                "d.json",
            ],
            contains: &[
                "map file map.txt",
                "line 2, column 5",
                "without a start `S`",
            ],
        },
        CliCase {
            name: "demos: malformed --env-params",
            files: &[],
            args: &[
                "demos",
                "--env",
                "pendulum",
                "--env-params",
                "{steps: 3}",
                "--out",
                "d.json",
            ],
            contains: &["--env-params", "line 1, column 2"],
        },
        CliCase {
            name: "demos: unknown environment kind",
            files: &[],
            args: &["demos", "--env", "pendlum", "--out", "d.json"],
            contains: &["`pendlum`", "known kinds", "pendulum"],
        },
        CliCase {
            name: "demos: unknown demonstrator setting",
            files: &[],
            args: &[
                "demos",
                "--env",
                "pendulum",
                "--settings",
                r#"{"noise": 1}"#,
                "--out",
                "d.json",
            ],
            contains: &[
                "--settings",
                "demonstrator",
                "unknown field `noise`",
                "noise_std",
            ],
        },
    ]
}

fn expand(text: &str) -> String {
    let mut out = text.replace("{ex}", &examples().display().to_string());
    while let Some(i) = out.find("{lib:") {
        let end = i + out[i..].find('}').unwrap();
        let path = lib(&out[i + 5..end]);
        out.replace_range(i..=end, &path.display().to_string());
    }
    out
}

#[test]
fn command_line_bad_input_catalogue() {
    let cases = cli_cases();
    let mut failures = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        let dir = scratch(&format!("cli-{i}"));
        for (name, text) in case.files {
            let p = dir.join(name);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(&p, expand(text)).unwrap();
        }
        let out = Command::new(env!("CARGO_BIN_EXE_optinf"))
            .current_dir(&dir)
            .env("RUST_BACKTRACE", "0")
            .args(case.args.iter().map(|a| expand(a)))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        println!("{} → {}", case.name, stderr.trim_end());
        let mut problems = Vec::new();
        match out.status.code() {
            Some(0) => problems.push("exited 0".to_string()),
            Some(101) => problems.push("panicked (exit 101)".to_string()),
            None => problems.push("killed by a signal".to_string()),
            Some(_) => {}
        }
        let lines: Vec<&str> = stderr.lines().collect();
        if lines.len() != 1 {
            problems.push(format!("{} lines on stderr", lines.len()));
        }
        if !stderr.starts_with("error: ") {
            problems.push("stderr does not start with `error: `".into());
        }
        for s in case.contains {
            let s = expand(s);
            if !stderr.contains(&s) {
                problems.push(format!("lacks {s:?}"));
            }
        }
        if case.args[0] == "fit"
            && dir.join("model.json").exists()
            && !case.files.iter().any(|(n, _)| *n == "model.json")
        {
            problems.push("wrote model.json".into());
        }
        if !problems.is_empty() {
            failures.push(format!(
                "  {}: {}; stderr: {}",
                case.name,
                problems.join(", "),
                stderr.trim_end()
            ));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(
        failures.is_empty(),
        "{} of {} command-line cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
