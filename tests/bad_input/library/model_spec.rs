//! Library cases: the model spec (a spec file or a saved model): its JSON, the component and
//! feature-map kinds, its fields, the feature graph, parameters, components that do not fit the
//! spaces, and the model, EM and initialisation settings.

use optinf_framework::error::{DataError, Error, RegistryError, SpecError};
use optinf_framework::{OptionModel, Space};
use serde_json::json;

use super::{base, build, build_discrete, continuous, file, parse, registry, with, without};
use crate::harness::LibCase;

pub fn cases() -> Vec<LibCase> {
    vec![
        // --- malformed JSON ---
        LibCase {
            name: "spec: malformed JSON",
            run: || OptionModel::parse_spec(r#"{"options": 2,"#, "spec.json").map(|_| ()),
            expect: |e| matches!(e, Error::Json { line: 1, .. }),
            contains: &["spec.json", "line 1"],
        },
        LibCase {
            name: "spec: Infinity is not JSON",
            run: || {
                OptionModel::parse_spec(
                    r#"{"options": 2, "em": {"tolerance": Infinity}}"#,
                    "spec.json",
                )
                .map(|_| ())
            },
            expect: |e| {
                matches!(
                    e,
                    Error::Json {
                        line: 1,
                        column: 36,
                        ..
                    }
                )
            },
            contains: &[
                "spec.json: line 1, column 36: `Infinity` is not a number in JSON",
                "must be finite",
            ],
        },
        LibCase {
            name: "spec: a discrete space with a negative n",
            run: || {
                let s = with(
                    base(),
                    "/observation_space",
                    json!({"type": "discrete", "n": -4}),
                );
                parse(&s).map(|_| ())
            },
            expect: |e| matches!(e, Error::Json { .. }),
            contains: &[
                "spec.json: field `observation_space`: invalid space: field `n`",
                "must be a whole number ≥ 1; it is -4",
            ],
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
            contains: &[
                "spec.json",
                "field `options`",
                "expected a whole number of options",
                "found \"two\"",
            ],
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
        // --- parameters ---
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
        // --- components that do not fit the spaces ---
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
        // --- saved models ---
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
    ]
}
