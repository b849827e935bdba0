//! Choosing the number of options automatically (`docs/algorithms.md#auto-options`), on data
//! from known tabular option models (20 trajectories of 200 steps, distinct options). The
//! measurement of the issue — K = 2, 3 and 5, 10 seeds, each strategy must find the true K on at
//! least 8 — is `cargo test --release --test auto_options -- --ignored --nocapture` (10 minutes
//! for `select` on two cores, 1.5 for `prune_merge`; one `select` fit per seed gives the choices
//! of both its criteria);
//! the tests CI runs take K = 2 and 3 on two seeds each, where every strategy must be right. A
//! spec's auto form must round-trip and be checked.

#![allow(clippy::unwrap_used)]

mod common;

use optinf_framework::OptionModel;
use optinf_framework::em::Silent;
use optinf_framework::select::{AutoReport, fit_auto};
use optinf_framework::space::Space;
use serde_json::{Value, json};

const STATES: usize = 6;
const ACTIONS: usize = 6;

/// The true model with `k` options: option o takes action o with probability 0.75 (the rest
/// spread evenly), ends with probability 0.05 per step in every state, and is activated
/// uniformly.
fn truth(k: usize) -> OptionModel {
    let activation = vec![vec![1.0 / k as f64; k]; STATES];
    let termination = vec![vec![0.05; STATES]; k];
    let sub_policy: Vec<Vec<f64>> = (0..k)
        .map(|o| {
            (0..ACTIONS)
                .map(|a| {
                    if a == o {
                        0.75
                    } else {
                        0.25 / (ACTIONS - 1) as f64
                    }
                })
                .collect()
        })
        .collect();
    common::tabular_model(&activation, &termination, &sub_policy, 0.0)
}

/// The spec a user would write: tabular activation and terminations, categorical sub-policies,
/// k-means initialisation with restarts (EM finds local optima, and a comparison of K is only as
/// good as each K's fit), K chosen automatically up to 8.
fn auto_spec(strategy: &str, criterion: &str, seed: u64, max: usize) -> Value {
    json!({
        "options": {"auto": {"max": max, "strategy": strategy, "criterion": criterion}},
        "seed": seed,
        "activation": {"type": "tabular"},
        "termination": {"type": "tabular", "init_prob": 0.1},
        "sub_policy": {"type": "categorical"},
        "init": {"type": "kmeans"},
        "em": {"iterations": 200, "tolerance": 1e-7, "restarts": 4}
    })
}

/// The report of each (strategy, criterion) fit, with K_max = `max`, on data from the true K of
/// each of `seeds`.
fn reports(
    true_k: usize,
    strategy: &str,
    criterion: &str,
    max: usize,
    seeds: std::ops::Range<u64>,
) -> Vec<AutoReport> {
    let registry = optinf::registry().unwrap();
    let model = truth(true_k);
    seeds
        .map(|seed| {
            let mut env = common::IidStates::new(STATES, ACTIONS, 200);
            let data = common::sample(&model, &mut env, 20, 1000 + seed);
            let spec =
                OptionModel::spec_from_value(auto_spec(strategy, criterion, seed, max), "spec")
                    .unwrap();
            let fit = fit_auto(&spec, &registry, &data, &mut Silent).unwrap();
            assert_eq!(fit.model.options(), fit.report.chosen);
            fit.report
        })
        .collect()
}

/// The K that held-out selection chooses from a `select` report's table (both criteria are in
/// it, whichever decided): the smallest K whose summed held-out log-likelihood is within its
/// standard error of the best (`docs/algorithms.md#auto-options`).
fn held_out_choice(report: &AutoReport) -> usize {
    let held: Vec<(usize, f64, f64)> = report
        .candidates
        .iter()
        .map(|c| (c.options, c.held_out.unwrap(), c.held_out_se.unwrap()))
        .collect();
    let best = held.iter().map(|h| h.1).fold(f64::NEG_INFINITY, f64::max);
    held.iter()
        .find(|(_, score, se)| best - score <= *se)
        .map_or(report.chosen, |h| h.0)
}

/// The BIC's choice from a `select` report's table.
fn bic_choice(report: &AutoReport) -> usize {
    report
        .candidates
        .iter()
        .min_by(|a, b| a.bic.total_cmp(&b.bic))
        .map_or(report.chosen, |c| c.options)
}

/// The bar, for `name`'s choices `ks` of true K `true_k`: at least 8 of 10 right.
fn tally(name: &str, true_k: usize, ks: &[usize], failures: &mut Vec<String>) {
    let right = ks.iter().filter(|k| **k == true_k).count();
    eprintln!("{name}: true K = {true_k}: chosen {ks:?} ({right}/10)");
    if right < 8 {
        failures.push(format!("{name}: true K = {true_k}: chosen {ks:?}"));
    }
}

/// The bar: the true K on at least 8 of 10 seeds, for K = 2, 3, 5 and K_max = 8. One
/// `select` fit per seed gives both criteria's choices (it computes both tables).
fn measure(strategy: &str) {
    let mut failures = Vec::new();
    for true_k in [2, 3, 5] {
        let reports = reports(true_k, strategy, "bic", 8, 0..10);
        if strategy == "select" {
            let bic: Vec<usize> = reports.iter().map(bic_choice).collect();
            let held: Vec<usize> = reports.iter().map(held_out_choice).collect();
            tally("select/bic", true_k, &bic, &mut failures);
            tally("select/held_out", true_k, &held, &mut failures);
        } else {
            let ks: Vec<usize> = reports.iter().map(|r| r.chosen).collect();
            tally(strategy, true_k, &ks, &mut failures);
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}

/// The CI check: the true K on each of two seeds, for K = 2 and 3 and K_max = 5. For `select`,
/// the choice read from the report's table (as the measurement reads both criteria) is the
/// choice the fit made.
fn check(strategy: &str, criterion: &str) {
    for true_k in [2, 3] {
        let reports = reports(true_k, strategy, criterion, 5, 20..22);
        let ks: Vec<usize> = reports.iter().map(|r| r.chosen).collect();
        assert_eq!(
            ks,
            vec![true_k; 2],
            "{strategy}/{criterion}, true K = {true_k}"
        );
        if strategy == "select" {
            let read = if criterion == "bic" {
                bic_choice
            } else {
                held_out_choice
            };
            for r in &reports {
                assert_eq!(read(r), r.chosen, "{criterion}: {}", r.table());
            }
        }
    }
}

#[test]
fn selection_by_bic_finds_the_true_number_of_options() {
    check("select", "bic");
}

#[test]
fn selection_by_held_out_likelihood_finds_the_true_number_of_options() {
    check("select", "held_out");
}

#[test]
fn prune_and_merge_finds_the_true_number_of_options() {
    check("prune_merge", "bic");
}

#[test]
#[ignore = "the 10-seed measurement (about 10 minutes): --ignored"]
fn measure_selection_by_bic_and_held_out_likelihood() {
    measure("select");
}

#[test]
#[ignore = "the 10-seed measurement (minutes): --ignored"]
fn measure_prune_and_merge() {
    measure("prune_merge");
}

#[test]
fn the_auto_form_round_trips_and_bad_values_name_the_field() {
    let spec = OptionModel::spec_from_value(auto_spec("prune_merge", "bic", 0, 8), "spec").unwrap();
    assert_eq!(spec.options.max(), 8);
    let text = serde_json::to_value(&spec).unwrap();
    assert_eq!(text["options"]["auto"]["strategy"], "prune_merge");
    assert_eq!(OptionModel::spec_from_value(text, "again").unwrap(), spec);
    let mut bad = auto_spec("select", "bic", 0, 8);
    bad["options"]["auto"]["max"] = json!(0);
    let registry = optinf::registry().unwrap();
    let spec = OptionModel::spec_from_value(bad, "spec").unwrap();
    let e = OptionModel::build(
        &spec,
        &registry,
        Some(&Space::discrete(2)),
        Some(&Space::discrete(2)),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("options.auto") && e.contains("`max` 0"), "{e}");
    for (value, says) in [
        (json!(-4), "expected a whole number of options"),
        (
            json!({"auto": {"max": 3, "strategy": "grow"}}),
            "auto: unknown variant `grow`",
        ),
        (json!({"max": 3}), "or {\"auto\""),
    ] {
        let mut s = auto_spec("select", "bic", 0, 8);
        s["options"] = value;
        let e = OptionModel::spec_from_value(s, "spec")
            .unwrap_err()
            .to_string();
        assert!(e.contains(says) && e.contains("options"), "{e}");
    }
}

#[test]
fn an_imitation_run_with_auto_options_plots_the_criterion_against_k() {
    let out = std::env::temp_dir().join(format!("optinf-auto-plot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let report =
        optinf::experiment::Experiment::from_file("experiments/pendulum-imitation-auto.json")
            .unwrap()
            .run(&optinf::experiment::RunOptions {
                quick: true,
                out: Some(out.clone()),
                ..Default::default()
            })
            .unwrap();
    let plot = out.join("plots/criterion-strategy-select-bic.png");
    assert!(report.plots.contains(&plot), "{:?}", report.plots);
    assert!(std::fs::metadata(&plot).unwrap().len() > 1000);
    let _ = std::fs::remove_dir_all(&out);
}
