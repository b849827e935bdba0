//! The typed settings of every built-in kind: a settings value and the hand-written spec object
//! it stands for build the same component (the same saved form and the same outputs, to the
//! bit, before and after a fit); the settings serialise and parse back to an equal value; a
//! fitted component's saved form parses into the settings (so a saved model validates against
//! the schema) and rebuilds the same component; misspelt fields and invalid ranges are refused
//! with the messages of the untyped factories.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use std::fmt::Debug;

use nalgebra::DMatrix;
use optinf_components::*;
use optinf_framework::Registry;
use optinf_framework::component::{
    Activation, ComponentContext, FeatureContext, SampleWeights, SubPolicy, Termination,
};
use optinf_framework::conformance::{component_context, feature_context};
use optinf_framework::data::Actions;
use optinf_framework::settings::{KindSettings, KindSettingsExt};
use optinf_framework::space::Space;
use serde_json::{Value, json};

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).unwrap();
    r
}

/// The bits of every entry, so that equal outputs mean equal to the last bit.
fn bits<'a>(values: impl IntoIterator<Item = &'a f64>) -> Vec<u64> {
    values.into_iter().map(|v| v.to_bits()).collect()
}

/// The settings' JSON, after checking that it parses back to an equal value.
fn round_trip<S: KindSettings + PartialEq + Debug>(settings: &S) -> Value {
    let value = serde_json::to_value(settings).unwrap();
    let back: S = serde_json::from_value(value.clone()).unwrap();
    assert_eq!(&back, settings, "{}: {value}", S::KIND);
    value
}

/// A saved form parses into the settings struct (its fields are the struct's) and serialises
/// to the same JSON.
fn saved_form_parses<S: KindSettings + PartialEq + Debug>(saved: &Value) -> Value {
    let parsed: S = serde_json::from_value(saved.clone())
        .unwrap_or_else(|e| panic!("{}: the saved form {saved} does not parse: {e}", S::KIND));
    round_trip(&parsed)
}

/// `rows` rows of the box `space` (a spread of points inside it), or of the states of a
/// `Discrete(n)` space.
fn inputs(space: &Space, rows: usize) -> DMatrix<f64> {
    match space {
        Space::Discrete { n } => DMatrix::from_fn(rows, 1, |t, _| (t % n) as f64),
        _ => DMatrix::from_fn(rows, space.dim(), |t, j| {
            let (lo, hi) = space.bounds(j).unwrap_or((-2.0, 2.0));
            let (lo, hi) = (lo.max(-2.0), hi.min(2.0));
            let u = ((t * 7 + j * 3) % 11) as f64 / 10.0;
            lo + (hi - lo) * u
        }),
    }
}

fn feature_case<S: KindSettings + PartialEq + Debug>(
    typed: S,
    hand: Value,
    ctx: FeatureContext,
) -> &'static str {
    let r = registry();
    let a = r.build_feature_map(S::KIND, &hand, &ctx).unwrap();
    let b = r
        .build_feature_map(S::KIND, &round_trip(&typed), &ctx)
        .unwrap();
    assert_eq!(a.to_spec(), b.to_spec(), "{}", S::KIND);
    let x = inputs(&ctx.input_space, 13);
    let (ya, yb) = (a.transform(&x).unwrap(), b.transform(&x).unwrap());
    assert_eq!(bits(&ya), bits(&yb), "{}", S::KIND);
    assert_eq!(a.output_space(), b.output_space(), "{}", S::KIND);
    let saved = saved_form_parses::<S>(&a.to_spec());
    let c = r.build_feature_map(S::KIND, &saved, &ctx).unwrap();
    assert_eq!(bits(&c.transform(&x).unwrap()), bits(&ya), "{}", S::KIND);
    S::KIND
}

/// Builds the component of kind `S` from `hand` and from `typed`, compares them through
/// `outputs`, fits both through `fit`, compares again, and checks that the fitted saved form
/// parses into `S` and rebuilds a component with the same outputs.
fn component_case<S, C: ?Sized>(
    typed: S,
    hand: Value,
    ctx: &ComponentContext,
    build: impl Fn(&Registry, &Value) -> Box<C>,
    saved: impl Fn(&C) -> Value,
    outputs: impl Fn(&C) -> Vec<u64>,
    fit: impl Fn(&mut C),
) -> &'static str
where
    S: KindSettings + PartialEq + Debug,
{
    let r = registry();
    let mut a = build(&r, &hand);
    let mut b = build(&r, &round_trip(&typed));
    assert_eq!(saved(&*a), saved(&*b), "{} at {}", S::KIND, ctx.place);
    assert_eq!(outputs(&*a), outputs(&*b), "{}", S::KIND);
    fit(&mut *a);
    fit(&mut *b);
    assert_eq!(saved(&*a), saved(&*b), "{} fitted", S::KIND);
    assert_eq!(outputs(&*a), outputs(&*b), "{} fitted", S::KIND);
    let form = saved_form_parses::<S>(&saved(&*a));
    let c = build(&r, &form);
    assert_eq!(saved(&*c), saved(&*a), "{} rebuilt", S::KIND);
    assert_eq!(outputs(&*c), outputs(&*a), "{} rebuilt", S::KIND);
    S::KIND
}

fn activation_case<S: KindSettings + PartialEq + Debug>(
    typed: S,
    hand: Value,
    ctx: ComponentContext,
) -> &'static str {
    let phi = inputs(&ctx.input_space, 17);
    let k = ctx.options;
    let targets = DMatrix::from_fn(17, k, |t, o| {
        if t % k == o {
            0.7
        } else {
            0.3 / (k - 1) as f64
        }
    });
    let w = vec![1.0; 17];
    component_case(
        typed,
        hand,
        &ctx,
        |r, v| r.build_activation(S::KIND, v, &ctx).unwrap(),
        |c: &(dyn Activation + 'static)| c.to_spec(),
        |c: &(dyn Activation + 'static)| bits(&c.log_probs(&phi).unwrap()),
        |c: &mut (dyn Activation + 'static)| {
            c.fit(&phi, &targets, SampleWeights::new(&w)).unwrap();
        },
    )
}

fn termination_case<S: KindSettings + PartialEq + Debug>(
    typed: S,
    hand: Value,
    ctx: ComponentContext,
) -> &'static str {
    let phi = inputs(&ctx.input_space, 17);
    let targets: Vec<f64> = (0..17).map(|t| ((t * 5) % 7) as f64 / 6.0).collect();
    let w = vec![1.0; 17];
    component_case(
        typed,
        hand,
        &ctx,
        |r, v| r.build_termination(S::KIND, v, &ctx).unwrap(),
        |c: &(dyn Termination + 'static)| c.to_spec(),
        |c: &(dyn Termination + 'static)| bits(&c.prob_terminate(&phi).unwrap()),
        |c: &mut (dyn Termination + 'static)| {
            c.fit(&phi, &targets, SampleWeights::new(&w)).unwrap();
        },
    )
}

fn sub_policy_case<S: KindSettings + PartialEq + Debug>(
    typed: S,
    hand: Value,
    ctx: ComponentContext,
) -> &'static str {
    let phi = inputs(&ctx.input_space, 17);
    let actions = match ctx.action_space {
        Space::Discrete { n } => Actions::Discrete((0..17).map(|t| (t * 3) % n).collect()),
        ref space => Actions::Continuous(DMatrix::from_fn(17, space.dim(), |t, j| {
            (t as f64 * 0.3 + j as f64).sin() + phi[(t, 0)]
        })),
    };
    let w = vec![1.0; 17];
    component_case(
        typed,
        hand,
        &ctx,
        |r, v| r.build_sub_policy(S::KIND, v, &ctx).unwrap(),
        |c: &(dyn SubPolicy + 'static)| c.to_spec(),
        |c: &(dyn SubPolicy + 'static)| bits(&c.log_prob(&phi, &actions).unwrap()),
        |c: &mut (dyn SubPolicy + 'static)| {
            c.fit(&phi, &actions, SampleWeights::new(&w)).unwrap();
        },
    )
}

fn cube(d: usize) -> Space {
    Space::boxed(vec![-1.0; d], vec![1.0; d])
}

fn sorted(mut kinds: Vec<&str>) -> Vec<String> {
    kinds.sort_unstable();
    kinds.dedup();
    kinds.into_iter().map(String::from).collect()
}

#[test]
fn feature_map_settings_build_what_the_hand_written_objects_build() {
    let square = Space::boxed(vec![0.0, -1.0], vec![4.0, 1.0]);
    let covered = vec![
        feature_case(
            TabularFeaturesSettings::default(),
            json!({}),
            feature_context(Space::discrete(5)),
        ),
        feature_case(
            PolynomialSettings::degree(2),
            json!({"degree": 2}),
            feature_context(square.clone()),
        ),
        feature_case(
            PolynomialSettings {
                constant: false,
                cross_terms: false,
                scale: Some(ScaleSpec::new(vec![-2.0, -2.0], vec![2.0, 2.0])),
                ..PolynomialSettings::degree(3)
            },
            json!({"degree": 3, "constant": false, "cross_terms": false,
                   "scale": {"low": [-2.0, -2.0], "high": [2.0, 2.0]}}),
            feature_context(Space::unbounded(2)),
        ),
        feature_case(
            FourierSettings::order(3),
            json!({"order": 3}),
            feature_context(square.clone()),
        ),
        feature_case(
            FourierSettings {
                scale: Some(ScaleSpec::new(vec![-3.0], vec![3.0])),
                ..FourierSettings::order(2)
            },
            json!({"order": 2, "scale": {"low": [-3.0], "high": [3.0]}}),
            feature_context(Space::unbounded(1)),
        ),
        feature_case(
            PeriodicSettings::dims(&[0]),
            json!({"dims": [0]}),
            feature_context(square.clone()),
        ),
        feature_case(BiasSettings::default(), json!({}), feature_context(cube(2))),
        feature_case(
            ConcatSettings::default(),
            json!({}),
            feature_context(cube(3)),
        ),
    ];
    assert_eq!(sorted(covered), registry().feature_maps().known());
}

#[test]
fn activation_settings_build_what_the_hand_written_objects_build() {
    let covered = vec![
        activation_case(
            TabularActivationSettings::default(),
            json!({}),
            component_context(Space::discrete(5), 3, Space::discrete(4)),
        ),
        activation_case(
            TabularActivationSettings::pseudo_count(0.5),
            json!({"pseudo_count": 0.5}),
            component_context(Space::discrete(4), 2, Space::discrete(4)),
        ),
        activation_case(
            SoftmaxActivationSettings::default(),
            json!({}),
            component_context(cube(3), 3, Space::unbounded(1)),
        ),
        activation_case(
            SoftmaxActivationSettings {
                max_iterations: 7,
                tolerance: 1e-9,
                gain_tolerance: 1e-3,
                ..SoftmaxActivationSettings::l2(0.1)
            },
            json!({"l2": 0.1, "max_iterations": 7, "tolerance": 1e-9, "gain_tolerance": 1e-3}),
            component_context(cube(2), 2, Space::unbounded(1)),
        ),
    ];
    assert_eq!(sorted(covered), registry().activations().known());
}

#[test]
fn termination_settings_build_what_the_hand_written_objects_build() {
    let ctx = || component_context(cube(3), 2, Space::unbounded(1));
    let covered = vec![
        termination_case(
            TabularTerminationSettings::default(),
            json!({}),
            component_context(Space::discrete(5), 2, Space::discrete(4)),
        ),
        termination_case(
            TabularTerminationSettings {
                pseudo_count: 0.2,
                ..TabularTerminationSettings::init_prob(0.3)
            },
            json!({"init_prob": 0.3, "pseudo_count": 0.2}),
            component_context(Space::discrete(5), 2, Space::discrete(4)),
        ),
        termination_case(
            LogisticTerminationSettings::init_prob(0.2),
            json!({"init_prob": 0.2}),
            ctx(),
        ),
        termination_case(
            LogisticTerminationSettings {
                intercept: false,
                l2: 0.0,
                gain_tolerance: 0.01,
                ..LogisticTerminationSettings::default()
            },
            json!({"intercept": false, "l2": 0.0, "gain_tolerance": 0.01}),
            ctx(),
        ),
        termination_case(AlwaysTerminationSettings::default(), json!({}), ctx()),
        termination_case(
            ConstantTerminationSettings::new(0.2),
            json!({"p": 0.2}),
            ctx(),
        ),
    ];
    assert_eq!(sorted(covered), registry().terminations().known());
}

#[test]
fn sub_policy_settings_build_what_the_hand_written_objects_build() {
    let discrete = || component_context(Space::discrete(5), 2, Space::discrete(4));
    let covered = vec![
        sub_policy_case(CategoricalSettings::default(), json!({}), discrete()),
        sub_policy_case(
            CategoricalSettings {
                pseudo_count: 1.0,
                ..CategoricalSettings::default()
            },
            json!({"pseudo_count": 1.0}),
            discrete(),
        ),
        sub_policy_case(TabularSubPolicySettings::default(), json!({}), discrete()),
        sub_policy_case(
            SoftmaxSubPolicySettings::l2(0.0),
            json!({"l2": 0.0}),
            component_context(cube(3), 2, Space::discrete(4)),
        ),
        sub_policy_case(
            LinearGaussianSettings::default(),
            json!({}),
            component_context(cube(3), 2, Space::unbounded(2)),
        ),
        sub_policy_case(
            LinearGaussianSettings {
                init_std: 0.5,
                shrinkage: 0.05,
                ..LinearGaussianSettings::diagonal()
            },
            json!({"covariance": "diagonal", "init_std": 0.5, "shrinkage": 0.05}),
            component_context(cube(3), 2, Space::unbounded(3)),
        ),
    ];
    assert_eq!(sorted(covered), registry().sub_policies().known());
}

/// The typed constructors build the component the registry builds.
#[test]
fn from_settings_builds_what_the_registry_builds() {
    let ctx = component_context(cube(3), 2, Space::unbounded(1));
    let typed =
        LogisticTermination::from_settings(LogisticTerminationSettings::init_prob(0.3), &ctx)
            .unwrap();
    let registered = registry()
        .build_termination("logistic", &json!({"init_prob": 0.3}), &ctx)
        .unwrap();
    assert_eq!(
        optinf_framework::component::Parametric::to_spec(&typed),
        registered.to_spec()
    );
    let fctx = feature_context(cube(2));
    let poly = PolynomialFeatures::from_settings(PolynomialSettings::degree(2), &fctx).unwrap();
    assert_eq!(poly.count(), 6);
}

/// Every kind publishes the JSON Schema of its settings: `type` fixed to the kind, the link
/// field, and the struct's fields with their doc comments as descriptions.
#[test]
fn every_kind_publishes_its_schema() {
    let r = registry();
    let families = [
        r.feature_maps()
            .entries()
            .map(|(k, e)| (k, e.schema.clone()))
            .collect::<Vec<_>>(),
        r.activations()
            .entries()
            .map(|(k, e)| (k, e.schema.clone()))
            .collect(),
        r.terminations()
            .entries()
            .map(|(k, e)| (k, e.schema.clone()))
            .collect(),
        r.sub_policies()
            .entries()
            .map(|(k, e)| (k, e.schema.clone()))
            .collect(),
    ];
    for (kind, schema) in families.iter().flatten() {
        let schema = schema
            .as_ref()
            .unwrap_or_else(|| panic!("{kind} has no schema"));
        assert_eq!(schema["properties"]["type"]["const"], json!(kind), "{kind}");
        assert_eq!(schema["additionalProperties"], json!(false), "{kind}");
        for (field, property) in schema["properties"].as_object().unwrap() {
            let description = property["description"].as_str().unwrap_or("");
            assert!(
                field == "type" || !description.is_empty(),
                "{kind}.{field} has no description"
            );
        }
    }
    let logistic = r
        .terminations()
        .entries()
        .find(|(k, _)| *k == "logistic")
        .unwrap();
    let schema = logistic.1.schema.as_ref().unwrap();
    assert_eq!(schema["properties"]["init_prob"]["default"], json!(0.5));
    assert!(schema["properties"].get("features").is_some());
}

#[test]
fn a_misspelt_field_is_refused_naming_the_field() {
    let ctx = component_context(cube(3), 2, Space::unbounded(1));
    let err = registry()
        .build_termination("logistic", &json!({"init_porb": 0.5}), &ctx)
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        "conformance (kind `logistic`): field `init_porb`: unknown field `init_porb`, expected one of `init_prob`, `intercept`, `l2`, `max_iterations`, `tolerance`, `gain_tolerance`, `weights`, `bias`"
    );
    let fctx = feature_context(cube(2));
    let err = registry()
        .build_feature_map("polynomial", &json!({"degre": 2}), &fctx)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("features.conformance (kind `polynomial`)")
            && err.contains("unknown field `degre`")
            && err.contains("`degree`"),
        "{err}"
    );
}

#[test]
fn checks_run_before_the_factory_with_the_factories_messages() {
    let ctx = component_context(cube(3), 2, Space::unbounded(1));
    let err = registry()
        .build_termination("logistic", &json!({"init_prob": 1.5}), &ctx)
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        "conformance (kind `logistic`): `init_prob` 1.5 must lie strictly between 0 and 1 (its logit is the initial bias); for a fixed 0 or 1 use the `constant` or `always` termination"
    );
    // The typed settings give the same check, naming the place the builder gives them.
    let typed = LogisticTerminationSettings::init_prob(1.5).check("termination[0]");
    assert_eq!(
        typed.unwrap_err().to_string(),
        "termination[0] (kind `logistic`): `init_prob` 1.5 must lie strictly between 0 and 1 (its logit is the initial bias); for a fixed 0 or 1 use the `constant` or `always` termination"
    );
    // And `from_settings` checks them too: a Rust caller cannot skip the checks.
    assert!(
        LogisticTermination::from_settings(LogisticTerminationSettings::init_prob(1.5), &ctx)
            .is_err()
    );

    let fctx = feature_context(cube(2));
    let err = registry()
        .build_feature_map(
            "polynomial",
            &json!({"degree": 0, "constant": false}),
            &fctx,
        )
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        "features.conformance (kind `polynomial`): degree 0 without the constant gives no features; raise `degree`"
    );
    let object = PolynomialSettings {
        constant: false,
        ..PolynomialSettings::degree(0)
    }
    .on("state")
    .to_value_at("features.quad");
    assert_eq!(
        object.unwrap_err().to_string(),
        "features.quad (kind `polynomial`): degree 0 without the constant gives no features; raise `degree`"
    );

    let r = registry();
    let message = |e: Option<optinf_framework::Error>| e.map(|e| e.to_string());
    assert_eq!(
        message(
            r.build_termination("constant", &json!({"p": -0.5}), &ctx)
                .err()
        )
        .as_deref(),
        Some("conformance (kind `constant`): `p` -0.5 must be a probability in [0, 1]")
    );
    assert_eq!(
        message(
            r.build_sub_policy(
                "linear_gaussian",
                &json!({"min_std": 0.5, "init_std": 0.1}),
                &ctx
            )
            .err()
        )
        .as_deref(),
        Some(
            "conformance (kind `linear_gaussian`): `init_std` 0.1 must be finite and at least `min_std` (0.5)"
        )
    );
    assert_eq!(
        message(
            r.build_activation("softmax", &json!({"l2": -1.0}), &ctx)
                .err()
        )
        .as_deref(),
        Some("conformance (kind `softmax`): `l2` -1 must be a finite number ≥ 0")
    );
    assert_eq!(
        message(
            r.build_feature_map("periodic", &json!({"dims": [1, 0, 1]}), &fctx)
                .err()
        )
        .as_deref(),
        Some("features.conformance (kind `periodic`): `dims` lists 1 twice")
    );
}
