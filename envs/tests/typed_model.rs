//! The typed builder reproduces the model of `experiments/pendulum-imitation.json`: the spec built
//! from the kinds' settings structs and the file's `"model"` object build the same model (their
//! saved forms are identical) and fit to the same model from the same seed on the same
//! demonstrations. The environment of that experiment, built from [`PendulumSettings`], is the
//! one its `"environment"` object gives.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use optinf_components::{
    BiasSettings, LinearGaussianSettings, LogisticTerminationSettings, PolynomialSettings,
    SoftmaxActivationSettings,
};
use optinf_envs::{Pendulum, PendulumSettings, demos};
use optinf_framework::registry::EnvironmentContext;
use optinf_framework::settings::{KindSettingsExt, Linked};
use optinf_framework::spec::{EmSpec, InitSpec, ModelSpec};
use optinf_framework::{OptionModel, Registry};
use serde_json::Value;

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).unwrap();
    optinf_envs::register(&mut r).unwrap();
    r
}

fn experiment() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../experiments/pendulum-imitation.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The model of the pendulum imitation experiment, from the typed settings.
fn typed_spec() -> ModelSpec {
    typed_spec_with(0.5)
}

/// That model with the terminations' initial probability `init_prob`.
fn typed_spec_with(init_prob: f64) -> ModelSpec {
    ModelSpec::builder()
        .options(3)
        .feature("quad", PolynomialSettings::degree(2).on("state"))
        .feature("lin", BiasSettings::default().on("state"))
        .activation(SoftmaxActivationSettings::default().on("quad"))
        .termination(LogisticTerminationSettings::init_prob(init_prob).on("quad"))
        .sub_policy(LinearGaussianSettings::default().on("lin"))
        .init(InitSpec::default())
        .em(EmSpec {
            iterations: 30,
            tolerance: 1e-6,
            ..EmSpec::default()
        })
        .build()
        .unwrap()
}

fn file_spec() -> ModelSpec {
    OptionModel::spec_from_value(experiment()["model"].clone(), "model").unwrap()
}

#[test]
fn the_typed_builder_gives_the_model_of_the_pendulum_imitation_experiment() {
    let (typed, file) = (typed_spec(), file_spec());
    assert_eq!(typed.options, file.options);
    assert_eq!(typed.init, file.init);
    assert_eq!(typed.em, file.em);
    let reg = registry();
    let env = Pendulum::default();
    let (obs, act) = (
        optinf_framework::env::Environment::observation_space(&env),
        optinf_framework::env::Environment::action_space(&env),
    );
    let a = OptionModel::build(&typed, &reg, Some(&obs), Some(&act)).unwrap();
    let b = OptionModel::build(&file, &reg, Some(&obs), Some(&act)).unwrap();
    assert_eq!(a.to_json_string(), b.to_json_string());

    // A setting that differs gives a different saved model: the comparison can fail.
    let other = typed_spec_with(0.4);
    let c = OptionModel::build(&other, &reg, Some(&obs), Some(&act)).unwrap();
    assert_ne!(c.to_json_string(), b.to_json_string());
}

#[test]
fn both_specs_fit_to_the_same_model() {
    let mut env = Pendulum::default();
    let mut demo = demos::demonstrator_for(&env, &Value::Null).unwrap();
    let data = demos::record(&mut env, demo.as_mut(), 5, 11).unwrap();
    let reg = registry();
    let fitted = |mut spec: ModelSpec| {
        spec.em.iterations = 3;
        spec.seed = 4;
        let mut model = OptionModel::for_data(&spec, &reg, &data).unwrap();
        let unfitted = model.to_json_string();
        let outcome = model.fit(&data).unwrap();
        assert!(outcome.iterations() > 0);
        let fitted = model.to_json_string();
        assert_ne!(fitted, unfitted, "the fit changes the parameters");
        fitted
    };
    let (a, b) = (fitted(typed_spec()), fitted(file_spec()));
    assert_eq!(a, b);
}

#[test]
fn the_experiments_environment_is_the_default_pendulum_settings() {
    let spec = experiment()["environment"].clone();
    // An environment has no graph link: its object is the kind and the settings.
    let object = Linked::unlinked(PendulumSettings::default())
        .to_value()
        .unwrap();
    assert_eq!(object["type"], spec["type"]);
    let reg = registry();
    let ctx = EnvironmentContext {
        place: "environment".into(),
    };
    let mut fields = object.as_object().unwrap().clone();
    fields.remove("type");
    let a = reg
        .build_environment("pendulum", &Value::Object(fields), &ctx)
        .unwrap();
    let b = reg
        .build_environment("pendulum", &Value::Null, &ctx)
        .unwrap();
    assert_eq!(a.to_spec(), b.to_spec());
}
