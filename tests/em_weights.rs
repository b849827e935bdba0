//! The M-step's handling of RL weights, damping and options without data.

#![allow(clippy::unwrap_used)]

mod common;

use common::{IidStates, all_parameters, sample, tabular_model, two_option_truth};
use nalgebra::DVector;
use optinf_framework::em::{PreparedData, e_step, m_step};
use optinf_framework::spec::EmSpec;
use optinf_framework::{Dataset, OptionModel, RlWeights, Space};

fn start() -> OptionModel {
    tabular_model(
        &[vec![0.5, 0.5], vec![0.5, 0.5]],
        &[vec![0.4, 0.4], vec![0.4, 0.4]],
        &[vec![0.5, 0.3, 0.2], vec![0.2, 0.3, 0.5]],
        0.0,
    )
}

fn em() -> EmSpec {
    EmSpec {
        iterations: 1,
        tolerance: 0.0,
        damping: 1.0,
        min_option_mass: 1e-3,
        restarts: 1,
    }
}

/// Trajectories of different lengths (horizons 30, 50, 80).
fn data() -> Dataset {
    let t = two_option_truth(0.0);
    let mut parts = Vec::new();
    for (i, h) in [30usize, 50, 80].iter().enumerate() {
        let mut env = IidStates::new(2, 3, *h);
        parts.extend(sample(&t, &mut env, 1, 100 + i as u64).into_trajectories());
    }
    Dataset::new(Space::discrete(2), Space::discrete(3), parts).unwrap()
}

/// RL weights multiply every M-step weight: weights that are zero on one trajectory (log-weight
/// −∞) and equal elsewhere give exactly the M-step of the data without that trajectory (the
/// posteriors of the others do not change, and with zero pseudo-counts the mass plays no role).
#[test]
fn zero_rl_weight_removes_a_trajectory_from_the_m_step() {
    let data = data();
    let lens: Vec<usize> = data.trajectories().iter().map(|t| t.len()).collect();
    let weights = RlWeights::new(vec![
        DVector::from_element(lens[0], 3.0),
        DVector::from_element(lens[1], f64::NEG_INFINITY),
        DVector::from_element(lens[2], 3.0),
    ]);
    let mut a = start();
    let prepared = PreparedData::new(&a, &data).unwrap();
    let e = e_step(&a, &prepared).unwrap();
    m_step(&mut a, &prepared, &e.posteriors, Some(&weights), &em()).unwrap();

    let kept = vec![
        data.trajectories()[0].clone(),
        data.trajectories()[2].clone(),
    ];
    let reduced = Dataset::new(Space::discrete(2), Space::discrete(3), kept).unwrap();
    let mut b = start();
    let prepared_b = PreparedData::new(&b, &reduced).unwrap();
    let e_b = e_step(&b, &prepared_b).unwrap();
    m_step(&mut b, &prepared_b, &e_b.posteriors, None, &em()).unwrap();
    let (pa, pb) = (all_parameters(&a), all_parameters(&b));
    for (x, y) in pa.iter().zip(&pb) {
        assert!((x - y).abs() < 1e-12, "{pa:?}\nvs\n{pb:?}");
    }
}

/// Non-uniform RL weights change the fit, and scaling all of them by a constant does not.
#[test]
fn rl_weights_change_the_fit_but_not_their_scale() {
    let data = data();
    let weights = |scale: f64| {
        RlWeights::new(
            data.trajectories()
                .iter()
                .map(|t| {
                    DVector::from_fn(t.len(), |i, _| scale + if i % 3 == 0 { 2.0 } else { 0.0 })
                })
                .collect(),
        )
    };
    let fit = |w: Option<&RlWeights>| {
        let mut m = start();
        let p = PreparedData::new(&m, &data).unwrap();
        let e = e_step(&m, &p).unwrap();
        m_step(&mut m, &p, &e.posteriors, w, &em()).unwrap();
        all_parameters(&m)
    };
    let (plain, w1, w2) = (
        fit(None),
        fit(Some(&weights(0.0))),
        fit(Some(&weights(40.0))),
    );
    assert!(
        plain.iter().zip(&w1).any(|(x, y)| (x - y).abs() > 1e-3),
        "weights had no effect"
    );
    for (x, y) in w1.iter().zip(&w2) {
        assert!((x - y).abs() < 1e-12, "scale changed the fit: {x} vs {y}");
    }
}

/// Damping mixes the tables exactly: π̃ = α π_new + (1 − α) π_old.
#[test]
fn damping_is_an_exact_convex_mix() {
    let data = data();
    let old = all_parameters(&start());
    let fit = |alpha: f64| {
        let mut m = start();
        let p = PreparedData::new(&m, &data).unwrap();
        let e = e_step(&m, &p).unwrap();
        m_step(
            &mut m,
            &p,
            &e.posteriors,
            None,
            &EmSpec {
                damping: alpha,
                ..em()
            },
        )
        .unwrap();
        all_parameters(&m)
    };
    let (new, damped) = (fit(1.0), fit(0.1));
    for ((n, o), d) in new.iter().zip(&old).zip(&damped) {
        assert!((d - (0.1 * n + 0.9 * o)).abs() < 1e-14);
    }
}

/// An option that explains no data (its sub-policy gives every observed action probability
/// ≈ 0) keeps its sub-policy and termination parameters; nothing becomes NaN.
#[test]
fn an_option_without_posterior_mass_keeps_its_parameters() {
    // Actions 0 and 2 only; option 1 puts all its mass on action 1.
    let t = tabular_model(
        &[vec![1.0, 0.0], vec![1.0, 0.0]],
        &[vec![0.2, 0.2], vec![0.2, 0.2]],
        &[vec![0.5, 0.0, 0.5], vec![0.0, 1.0, 0.0]],
        0.0,
    );
    let mut env = IidStates::new(2, 3, 60);
    let data = sample(&t, &mut env, 3, 9);
    let mut m = tabular_model(
        &[vec![0.5, 0.5], vec![0.5, 0.5]],
        &[vec![0.3, 0.3], vec![0.7, 0.6]],
        &[vec![0.4, 0.2, 0.4], vec![1e-300, 1.0 - 2e-300, 1e-300]],
        0.0,
    );
    let before_sub = m.sub_policies()[1].component.parameters();
    let before_term = m.terminations()[1].component.parameters();
    let p = PreparedData::new(&m, &data).unwrap();
    let e = e_step(&m, &p).unwrap();
    let report = m_step(&mut m, &p, &e.posteriors, None, &em()).unwrap();
    assert_eq!(report.kept_options, vec![1]);
    assert_eq!(m.sub_policies()[1].component.parameters(), before_sub);
    assert_eq!(m.terminations()[1].component.parameters(), before_term);
    assert!(all_parameters(&m).iter().all(|v| v.is_finite()));
    let e2 = e_step(&m, &p).unwrap();
    assert!(e2.log_likelihood.is_finite() && e2.log_likelihood >= e.log_likelihood - 1e-9);
}
