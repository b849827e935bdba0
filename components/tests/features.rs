//! Feature maps on hand-computed values: the exact count and order of the polynomial and Fourier
//! features, the periodic, bias and concat layouts, and the spec errors for unbounded inputs.

// Test helpers as well as tests may unwrap: a failed unwrap is a failed test (clippy.toml's
// allow-unwrap-in-tests covers only #[test] functions).
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::f64::consts::PI;

use nalgebra::DMatrix;
use optinf_components::FourierFeatures;
use optinf_framework::Registry;
use optinf_framework::component::{FeatureContext, FeatureMap};
use optinf_framework::conformance::feature_context;
use optinf_framework::error::{Error, SpecError};
use optinf_framework::graph::FeatureGraph;
use optinf_framework::space::Space;
use serde_json::{Value, json};

fn registry() -> Registry {
    let mut r = Registry::new();
    optinf_components::register(&mut r).unwrap();
    r
}

fn build(kind: &str, params: Value, ctx: &FeatureContext) -> Box<dyn FeatureMap> {
    registry()
        .build_feature_map(kind, &params, ctx)
        .unwrap_or_else(|e| panic!("{kind}: {e}"))
}

fn row(map: &dyn FeatureMap, x: &[f64]) -> Vec<f64> {
    let out = map
        .transform(&DMatrix::from_row_slice(1, x.len(), x))
        .unwrap();
    out.row(0).iter().copied().collect()
}

fn binomial(n: usize, k: usize) -> usize {
    (1..=k).fold(1, |c, i| c * (n + 1 - i) / i)
}

#[test]
fn squared_expansion_in_two_dimensions_is_1_x1_x2_x1sq_x1x2_x2sq() {
    // Bounds [0, 4] × [−1, 1]: x = (3, −0.5) scales to x̃ = (0.5, −0.5).
    let ctx = feature_context(Space::boxed(vec![0.0, -1.0], vec![4.0, 1.0]));
    let p = build("polynomial", json!({"degree": 2}), &ctx);
    assert_eq!(p.output_dim(), 6);
    assert_eq!(
        row(p.as_ref(), &[3.0, -0.5]),
        vec![1.0, 0.5, -0.5, 0.25, -0.25, 0.25]
    );
    // Inside the bounds every feature lies in [−1, 1], the constant in [1, 1].
    assert_eq!(
        p.output_space(),
        Space::boxed(vec![1.0, -1.0, -1.0, -1.0, -1.0, -1.0], vec![1.0; 6])
    );
}

#[test]
fn cubic_terms_follow_in_lexicographic_order() {
    let ctx = feature_context(Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0]));
    let p = build("polynomial", json!({"degree": 3}), &ctx);
    let (a, b) = (0.5, -0.25);
    assert_eq!(
        row(p.as_ref(), &[a, b]),
        vec![
            1.0,
            a,
            b,
            a * a,
            a * b,
            b * b,
            a * a * a,
            a * a * b,
            a * b * b,
            b * b * b
        ]
    );
}

#[test]
fn three_inputs_degree_two_has_ten_features_in_order() {
    let ctx = feature_context(Space::boxed(vec![-2.0; 3], vec![2.0; 3]));
    let p = build("polynomial", json!({"degree": 2}), &ctx);
    let (a, b, c) = (0.5, -0.25, 0.75); // inputs 1, −0.5, 1.5 on [−2, 2]
    assert_eq!(
        row(p.as_ref(), &[1.0, -0.5, 1.5]),
        vec![1.0, a, b, c, a * a, a * b, a * c, b * b, b * c, c * c]
    );
}

#[test]
fn polynomial_counts_are_binomial_coefficients() {
    for d in 1..=4 {
        for n in 0..=4 {
            let ctx = feature_context(Space::boxed(vec![-1.0; d], vec![1.0; d]));
            let p = build("polynomial", json!({"degree": n}), &ctx);
            assert_eq!(p.output_dim(), binomial(d + n, n), "d {d}, n {n}");
            let q = build(
                "polynomial",
                json!({"degree": n.max(1), "constant": false}),
                &ctx,
            );
            assert_eq!(q.output_dim(), binomial(d + n.max(1), n.max(1)) - 1);
            let r = build(
                "polynomial",
                json!({"degree": n, "cross_terms": false}),
                &ctx,
            );
            assert_eq!(r.output_dim(), 1 + n * d);
        }
    }
}

#[test]
fn pure_powers_without_cross_terms_are_degree_major() {
    let ctx = feature_context(Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0]));
    let p = build(
        "polynomial",
        json!({"degree": 3, "cross_terms": false, "constant": false}),
        &ctx,
    );
    let (a, b) = (0.5, -0.25);
    assert_eq!(
        row(p.as_ref(), &[a, b]),
        vec![a, b, a * a, b * b, a * a * a, b * b * b]
    );
}

#[test]
fn polynomial_refuses_unbounded_inputs_and_accepts_a_scale() {
    let ctx = feature_context(Space::boxed(
        vec![-1.0, f64::NEG_INFINITY],
        vec![1.0, f64::INFINITY],
    ));
    let err = registry()
        .build_feature_map("polynomial", &json!({"degree": 2}), &ctx)
        .unwrap_err();
    assert!(
        matches!(err, Error::Spec(SpecError::Invalid { .. })),
        "{err}"
    );
    let msg = err.to_string();
    assert!(msg.contains("features.conformance"), "{msg}");
    assert!(
        msg.contains("dimension 1") && msg.contains("unbounded"),
        "{msg}"
    );
    assert!(
        msg.contains("bound the space") && msg.contains("\"scale\""),
        "{msg}"
    );
    let p = build(
        "polynomial",
        json!({"degree": 1, "scale": {"low": [0.0, -10.0], "high": [2.0, 10.0]}}),
        &ctx,
    );
    assert_eq!(row(p.as_ref(), &[1.5, 5.0]), vec![1.0, 0.5, 0.5]);
    let bad = registry()
        .build_feature_map(
            "polynomial",
            &json!({"degree": 1, "scale": {"low": [0.0], "high": [1.0]}}),
            &ctx,
        )
        .unwrap_err()
        .to_string();
    assert!(
        bad.contains("`scale` has 1 low and 1 high bounds") && bad.contains("width 2"),
        "{bad}"
    );
    let typo = registry()
        .build_feature_map("polynomial", &json!({"degre": 2}), &ctx)
        .unwrap_err()
        .to_string();
    assert!(typo.contains("unknown field `degre`"), "{typo}");
}

#[test]
fn fourier_order_two_in_two_dimensions_hand_computed() {
    let ctx = feature_context(Space::boxed(vec![0.0, 0.0], vec![1.0, 1.0]));
    let f = build("fourier", json!({"order": 2}), &ctx);
    assert_eq!(f.output_dim(), 9);
    // c in mixed-radix order, last dimension fastest: [0 0] [0 1] [0 2] [1 0] [1 1] [1 2] [2 0] [2 1] [2 2];
    // x̄ = (0.25, 0.5): cos(π (c₁/4 + c₂/2)).
    let h = (PI / 4.0).cos();
    let expected = [1.0, 0.0, -1.0, h, -h, -h, 0.0, -1.0, 0.0];
    let got = row(f.as_ref(), &[0.25, 0.5]);
    for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
        assert!((g - e).abs() < 1e-15, "feature {i}: {g} vs {e}");
    }
}

#[test]
fn fourier_coefficients_count_and_clipping() {
    let ctx = feature_context(Space::boxed(vec![-2.0, 0.0, 0.0], vec![2.0, 1.0, 1.0]));
    let reg = registry();
    let f = reg
        .build_feature_map("fourier", &json!({"order": 3}), &ctx)
        .unwrap();
    assert_eq!(f.output_dim(), 64);
    // Feature 27 = 1·16 + 2·4 + 3 has c = (1, 2, 3).
    let concrete = FourierFeatures::build(
        &optinf_framework::registry::Params::new("fourier", "features.f", &json!({"order": 3})),
        &ctx,
    )
    .unwrap();
    let x = [0.0, 0.25, 0.5]; // x̄ = (0.5, 0.25, 0.5)
    let v = row(concrete.as_ref(), &x);
    assert!((v[27] - (PI * (0.5 + 0.5 + 1.5)).cos()).abs() < 1e-14);
    assert!((v[1] - (PI * 0.5).cos()).abs() < 1e-15);
    // Inputs outside the bounds are clipped to them.
    assert_eq!(
        row(f.as_ref(), &[5.0, -3.0, 2.0]),
        row(f.as_ref(), &[2.0, 0.0, 1.0])
    );
    let err = reg
        .build_feature_map(
            "fourier",
            &json!({"order": 3}),
            &feature_context(Space::unbounded(1)),
        )
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("unbounded") && err.contains("\"scale\""),
        "{err}"
    );
    let err = reg
        .build_feature_map(
            "fourier",
            &json!({"order": 20}),
            &feature_context(Space::boxed(vec![0.0; 5], vec![1.0; 5])),
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("(n + 1)^d"), "{err}");
}

#[test]
fn fourier_coefficient_vectors_are_mixed_radix_last_fastest() {
    let ctx = feature_context(Space::boxed(vec![0.0, 0.0], vec![1.0, 1.0]));
    let params = json!({"order": 2});
    let p = optinf_framework::registry::Params::new("fourier", "features.f", &params);
    let f = FourierFeatures::build(&p, &ctx).unwrap();
    // Re-derive every coefficient vector from the features: φ at x̄ = (t, 0) and (0, t).
    let order: Vec<[f64; 2]> = (0..3)
        .flat_map(|a| (0..3).map(move |b| [a as f64, b as f64]))
        .collect();
    let at = |x: [f64; 2]| row(f.as_ref(), &x);
    for (i, c) in order.iter().enumerate() {
        let x = [0.1, 0.3];
        assert!(
            (at(x)[i] - (PI * (c[0] * x[0] + c[1] * x[1])).cos()).abs() < 1e-14,
            "feature {i}"
        );
    }
}

#[test]
fn periodic_replaces_each_angle_by_sine_and_cosine_in_place() {
    let ctx = feature_context(Space::boxed(vec![-PI, -16.0], vec![PI, 16.0]));
    let p = build("periodic", json!({"dims": [0]}), &ctx);
    let th = 0.7;
    assert_eq!(row(p.as_ref(), &[th, 3.0]), vec![th.sin(), th.cos(), 3.0]);
    assert_eq!(
        p.output_space(),
        Space::boxed(vec![-1.0, -1.0, -16.0], vec![1.0, 1.0, 16.0])
    );
    let ctx3 = feature_context(Space::unbounded(3));
    let q = build("periodic", json!({"dims": [1]}), &ctx3);
    assert_eq!(
        row(q.as_ref(), &[1.0, th, 2.0]),
        vec![1.0, th.sin(), th.cos(), 2.0]
    );
    let err = registry()
        .build_feature_map("periodic", &json!({"dims": [3]}), &ctx3)
        .unwrap_err()
        .to_string();
    assert!(err.contains("lists 3") && err.contains("width 3"), "{err}");
}

#[test]
fn bias_appends_a_constant_and_concat_is_the_identity() {
    let ctx = feature_context(Space::boxed(vec![-1.0, 0.0], vec![1.0, 2.0]));
    let b = build("bias", json!({}), &ctx);
    assert_eq!(row(b.as_ref(), &[0.3, 1.5]), vec![0.3, 1.5, 1.0]);
    assert_eq!(
        b.output_space(),
        Space::boxed(vec![-1.0, 0.0, 1.0], vec![1.0, 2.0, 1.0])
    );
    let c = build("concat", json!({}), &ctx);
    assert_eq!(row(c.as_ref(), &[0.3, 1.5]), vec![0.3, 1.5]);
}

#[test]
fn a_concat_node_names_the_graph_concatenation_of_its_inputs() {
    let specs: BTreeMap<String, Value> = serde_json::from_value(json!({
        "angle": {"type": "periodic", "input": "state", "dims": [0]},
        "lin":   {"type": "polynomial", "input": "state", "degree": 1, "constant": false},
        "both":  {"type": "concat", "input": ["angle", "lin"]},
        "quad":  {"type": "polynomial", "input": "both", "degree": 2}
    }))
    .unwrap();
    let state = Space::boxed(vec![-PI, -8.0], vec![PI, 8.0]);
    let g = FeatureGraph::build(&specs, &state, &registry()).unwrap();
    let x = DMatrix::from_row_slice(1, 2, &[0.5, 4.0]);
    let f = g.evaluate(&x).unwrap();
    let both = f.get(g.node_ref("both").unwrap());
    // angle = (sin θ, cos θ, θ̇), then lin = (θ / π, θ̇ / 8).
    let expected = [0.5f64.sin(), 0.5f64.cos(), 4.0, 0.5 / PI, 0.5];
    assert_eq!(both.ncols(), 5);
    for (j, e) in expected.iter().enumerate() {
        assert!((both[(0, j)] - e).abs() < 1e-15);
    }
    // The quadratic expansion of 5 inputs: C(7, 2) = 21 features.
    assert_eq!(f.get(g.node_ref("quad").unwrap()).ncols(), 21);
}

#[test]
fn wrong_width_nan_and_empty_input_are_typed_errors() {
    let reg = registry();
    let ctx = feature_context(Space::boxed(vec![-1.0; 2], vec![1.0; 2]));
    for (kind, params) in [
        ("polynomial", json!({"degree": 2})),
        ("fourier", json!({"order": 2})),
        ("periodic", json!({"dims": [1]})),
        ("bias", json!({})),
        ("concat", json!({})),
    ] {
        let m = reg.build_feature_map(kind, &params, &ctx).unwrap();
        for (what, x) in [
            ("wide", DMatrix::zeros(2, 3)),
            ("empty", DMatrix::zeros(0, 2)),
            ("nan", DMatrix::from_element(2, 2, f64::NAN)),
        ] {
            let e = m.transform(&x).unwrap_err();
            assert!(matches!(e, Error::Input { .. }), "{kind} {what}: {e}");
            assert!(
                e.to_string().contains("features.conformance"),
                "{kind} {what}: {e}"
            );
        }
    }
}
