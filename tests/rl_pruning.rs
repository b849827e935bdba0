//! Pruning unused options while learning (`docs/algorithms.md#rl-pruning`): the smaller model
//! keeps the kept options' terminations and sub-policies and calls them as the old activation
//! did, conditioned on them; the RL loop removes options that its episodes stop using.

#![allow(clippy::unwrap_used)]

mod common;

use optinf::experiment::parse_spec_str;
use optinf::experiment::reinforcement::run_job;
use optinf_framework::data::{Actions, Dataset, Trajectory};
use optinf_framework::select::restrict_options;
use optinf_framework::space::Space;
use optinf_framework::{OptionModel, Registry};
use optinf_rl::rl_loop::Pruning;
use serde_json::json;

fn registry() -> Registry {
    optinf::registry().unwrap()
}

/// Four options over three states, each state's activation different.
fn four_options() -> OptionModel {
    common::tabular_model(
        &[
            vec![0.4, 0.1, 0.3, 0.2],
            vec![0.1, 0.6, 0.1, 0.2],
            vec![0.25, 0.25, 0.25, 0.25],
        ],
        &[
            vec![0.1, 0.2, 0.3],
            vec![0.5, 0.5, 0.5],
            vec![0.9, 0.2, 0.4],
            vec![0.3, 0.3, 0.3],
        ],
        &[
            vec![0.7, 0.3],
            vec![0.5, 0.5],
            vec![0.2, 0.8],
            vec![0.9, 0.1],
        ],
        0.0,
    )
}

#[test]
fn the_kept_options_are_called_as_the_old_activation_called_them() {
    let model = four_options();
    // The spec a user writes: no tables (the activation over the kept options is fitted).
    let spec = OptionModel::spec_from_value(
        json!({
            "options": 4,
            "activation": {"type": "tabular", "pseudo_count": 0.0},
            "termination": {"type": "tabular"},
            "sub_policy": {"type": "categorical"}
        }),
        "spec",
    )
    .unwrap();
    // Every state visited (state 1 twice: the fit is per state, not per visit).
    let states = nalgebra::DMatrix::from_column_slice(4, 1, &[0.0, 1.0, 2.0, 1.0]);
    let trajectory = Trajectory::new(states, Actions::Discrete(vec![0; 4])).unwrap();
    let data = Dataset::new(Space::discrete(3), Space::discrete(2), vec![trajectory]).unwrap();
    let keep = [0, 2, 3];
    let small = restrict_options(&model, &spec, &registry(), &keep, &data).unwrap();
    assert_eq!(small.options(), 3);
    let table = |m: &OptionModel| {
        let phi = m
            .features(&nalgebra::DMatrix::from_column_slice(
                3,
                1,
                &[0.0, 1.0, 2.0],
            ))
            .unwrap();
        m.activation()
            .component
            .log_probs(phi.get(m.activation().node))
            .unwrap()
    };
    let (old, new) = (table(&model), table(&small));
    for s in 0..3 {
        let total: f64 = keep.iter().map(|&o| old[(s, o)].exp()).sum();
        for (i, &o) in keep.iter().enumerate() {
            let want = old[(s, o)].exp() / total;
            assert!(
                (new[(s, i)].exp() - want).abs() < 1e-12,
                "state {s}, option {o}"
            );
        }
    }
    // The kept options' own parameters are unchanged.
    for (i, &o) in keep.iter().enumerate() {
        assert_eq!(
            small.terminations()[i].component.parameters(),
            model.terminations()[o].component.parameters()
        );
        assert_eq!(
            small.sub_policies()[i].component.parameters(),
            model.sub_policies()[o].component.parameters()
        );
    }
}

/// A `Restrict` for the tests of the keep rule, which builds no model.
fn never_builds(
    _: &OptionModel,
    _: &Dataset,
    _: &[usize],
) -> optinf_framework::Result<OptionModel> {
    Err(optinf_framework::Error::input(
        "test",
        "keep() does not build models",
    ))
}

#[test]
fn options_below_the_usage_threshold_go_while_the_floor_allows() {
    let pruning = |min_options| Pruning {
        min_usage: 0.02,
        patience: 1,
        min_options,
        restrict: &never_builds,
    };
    let keep = |p: &Pruning<'_>, usage: &[f64]| {
        let mut low = vec![0; usage.len()];
        p.advance(&mut low, usage);
        p.keep(usage, &low)
    };
    assert_eq!(
        keep(&pruning(1), &[0.5, 0.01, 0.3, 0.19]),
        Some(vec![0, 2, 3])
    );
    assert_eq!(keep(&pruning(1), &[0.5, 0.2, 0.3]), None);
    // The floor keeps the most used; of two equally used, the lower index.
    assert_eq!(
        keep(&pruning(3), &[0.9, 0.01, 0.01, 0.08]),
        Some(vec![0, 1, 3])
    );
    assert_eq!(keep(&pruning(3), &[0.9, 0.05, 0.05]), None);
}

#[test]
fn an_option_goes_only_after_patience_iterations_in_a_row_below_the_threshold() {
    let p = Pruning {
        min_usage: 0.02,
        patience: 3,
        min_options: 1,
        restrict: &never_builds,
    };
    let mut low = vec![0; 3];
    let (rare, used) = ([0.6, 0.39, 0.01], [0.6, 0.37, 0.03]);
    for usage in [rare, rare] {
        p.advance(&mut low, &usage);
        assert_eq!(p.keep(&usage, &low), None, "{low:?}");
    }
    // One iteration above the threshold starts the count again.
    p.advance(&mut low, &used);
    assert_eq!(low, vec![0, 0, 0]);
    for usage in [rare, rare] {
        p.advance(&mut low, &usage);
        assert_eq!(p.keep(&usage, &low), None);
    }
    p.advance(&mut low, &rare);
    assert_eq!(low, vec![0, 0, 3]);
    assert_eq!(p.keep(&rare, &low), Some(vec![0, 1]));
}

fn grid_spec(strategy: &str) -> String {
    json!({
        "name": "pruning-check",
        "kind": "reinforcement",
        "environment": {"type": "obstacles"},
        "model": {
            "options": {"auto": {"max": 12, "min": 2, "strategy": strategy, "prune_mass": 0.05, "patience": 2}},
            "activation": {"type": "tabular"},
            "termination": {"type": "tabular", "init_prob": 0.5},
            "sub_policy": {"type": "categorical"},
            "init": {"type": "perturb", "scale": 0.5}
        },
        "weighter": {"type": "lspi", "gamma": 0.99, "v": "max"},
        "rl": {"iterations": 30, "episodes": 10, "damping": 0.1, "reuse": 2},
        "seeds": 1,
        "evaluation": {"rollouts": 5}
    })
    .to_string()
}

#[test]
fn a_reinforcement_run_with_auto_options_prunes_the_unused_ones() {
    let (spec, _) = parse_spec_str(&grid_spec("prune_merge"), "spec", false).unwrap();
    let record = run_job(&registry(), &spec, "auto", 3).unwrap();
    // K over the iterations: the length of each iteration's option usage.
    let ks: Vec<usize> = record
        .iterations
        .iter()
        .map(|r| r.training.option_usage.len())
        .collect();
    assert_eq!(ks[0], 12);
    assert!(ks.windows(2).all(|w| w[1] <= w[0]), "K grew: {ks:?}");
    let removed: usize = record.iterations.iter().map(|r| r.pruned.len()).sum();
    assert!(removed > 0, "nothing was pruned: {ks:?}");
    // Nothing is removed after the last update (nothing would learn to cover its states).
    assert!(record.iterations.last().unwrap().pruned.is_empty());
    let model = OptionModel::build(&record.model, &registry(), None, None).unwrap();
    assert_eq!(model.options(), 12 - removed);
    assert!(model.options() >= 2);
    // Each iteration after a removal samples from the smaller model.
    for w in record.iterations.windows(2) {
        assert_eq!(
            w[1].training.option_usage.len(),
            w[0].training.option_usage.len() - w[0].pruned.len()
        );
    }
    // The same seed gives the same run.
    let again = run_job(&registry(), &spec, "auto", 3).unwrap();
    assert_eq!(
        serde_json::to_value(&again.model).unwrap(),
        serde_json::to_value(&record.model).unwrap()
    );
}

#[test]
fn selection_is_refused_in_reinforcement_learning() {
    let (spec, _) = parse_spec_str(&grid_spec("select"), "spec", false).unwrap();
    let e = run_job(&registry(), &spec, "auto", 3)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("model.options.auto.strategy") && e.contains("prune_merge"),
        "{e}"
    );
}
