//! The Dinic min cut (`docs/algorithms.md#max-flow`) against a brute-force minimum cut (enumerate
//! all 2^(n−2) cuts) on random directed graphs of at most 10 vertices with `f64` capacities.

#![allow(clippy::unwrap_used)]

use optinf_baselines::maxflow::{DEFAULT_TOLERANCE, min_cut};
use optinf_framework::rng::seeded;
use rand::{Rng, RngExt};

/// Every s–t cut's value: `(value, source-side mask)` for every subset containing `s` and not `t`.
fn all_cuts(n: usize, arcs: &[(usize, usize, f64)], s: usize, t: usize) -> Vec<(f64, u32)> {
    let others: Vec<usize> = (0..n).filter(|&v| v != s && v != t).collect();
    (0..1u32 << others.len())
        .map(|bits| {
            let mut mask = 1u32 << s;
            for (k, &v) in others.iter().enumerate() {
                if bits >> k & 1 == 1 {
                    mask |= 1 << v;
                }
            }
            let value = arcs
                .iter()
                .filter(|&&(u, v, _)| u != v && mask >> u & 1 == 1 && mask >> v & 1 == 0)
                .map(|a| a.2)
                .sum();
            (value, mask)
        })
        .collect()
}

/// A random graph: `n` in 2..=10 vertices, each ordered pair an arc with probability `density`
/// (some pairs twice: parallel arcs), capacities from `cap`.
fn random_graph(
    rng: &mut impl Rng,
    cap: &dyn Fn(&mut dyn Rng) -> f64,
) -> (usize, Vec<(usize, usize, f64)>, usize, usize) {
    let n = rng.random_range(2..=10);
    let density = rng.random_range(0.15..0.9);
    let mut arcs = Vec::new();
    for u in 0..n {
        for v in 0..n {
            if rng.random::<f64>() < density {
                arcs.push((u, v, cap(rng)));
            }
        }
    }
    for _ in 0..rng.random_range(0..3) {
        if let Some(&(u, v, _)) = arcs.get(rng.random_range(0..arcs.len().max(1))) {
            arcs.push((u, v, cap(rng)));
        }
    }
    let s = rng.random_range(0..n);
    let mut t = rng.random_range(0..n - 1);
    if t >= s {
        t += 1;
    }
    (n, arcs, s, t)
}

fn check(family: &str, trials: usize, exact_ties: bool, cap: &dyn Fn(&mut dyn Rng) -> f64) {
    let mut rng = seeded(2024, 0);
    let mut positive = 0;
    for trial in 0..trials {
        let (n, arcs, s, t) = random_graph(&mut rng, cap);
        let cut = min_cut(n, &arcs, s, t, DEFAULT_TOLERANCE).unwrap();
        let cuts = all_cuts(n, &arcs, s, t);
        let best = cuts.iter().map(|c| c.0).fold(f64::INFINITY, f64::min);
        let scale = 1.0 + best.abs();
        assert!(
            (cut.flow - best).abs() <= 1e-9 * scale,
            "{family} {trial}: flow {} vs brute force {best}",
            cut.flow
        );
        assert!(
            (cut.value - best).abs() <= 1e-9 * scale,
            "{family} {trial}: cut {} vs brute force {best}",
            cut.value
        );
        assert!(
            cut.source_side[s] && !cut.source_side[t],
            "{family} {trial}: s and t on the wrong sides"
        );
        if exact_ties {
            // The residual-reachable side is the smallest source side of all minimum cuts: the
            // intersection of every minimum cut's source side (min cuts are closed under ∩).
            let smallest = cuts
                .iter()
                .filter(|c| c.0 <= best + 1e-9)
                .fold(u32::MAX, |acc, c| acc & c.1);
            let ours: u32 = (0..n)
                .filter(|&v| cut.source_side[v])
                .map(|v| 1u32 << v)
                .sum();
            assert_eq!(
                ours, smallest,
                "{family} {trial}: source side {ours:b}, smallest minimum side {smallest:b}"
            );
        }
        if best > 0.0 {
            positive += 1;
        }
    }
    println!("{family}: {trials} graphs, {positive} with a positive min cut");
    assert!(positive * 2 > trials, "too few non-trivial graphs");
}

#[test]
fn dinic_equals_the_brute_force_min_cut_on_continuous_capacities() {
    check("uniform(0, 1)", 300, false, &|r| r.random::<f64>());
}

#[test]
fn dinic_equals_the_brute_force_min_cut_on_relative_frequencies() {
    // Q-Cut's capacities are counts over totals, e.g. 1/3 and 2/7 (inexact in binary).
    check("k/m", 300, false, &|r| {
        r.random_range(1..6) as f64 / r.random_range(6..12) as f64
    });
}

#[test]
fn dinic_finds_the_smallest_source_side_among_tied_minimum_cuts() {
    // Dyadic capacities (multiples of 1/4) add exactly, so ties between cuts are exact.
    check("dyadic", 300, true, &|r| r.random_range(0..5) as f64 / 4.0);
}
