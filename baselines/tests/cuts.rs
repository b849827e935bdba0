//! Q-Cut and L-Cut (`docs/algorithms.md#q-cut`, `#l-cut`) on random-walk experience: the toy two
//! 5×5 rooms, the shared 20×20 `two_rooms` map (the doorway asserted) and `obstacles` (reported
//! only).
//!
//! `cargo test -p optinf-baselines --release --test cuts -- --nocapture` prints what each
//! method finds.

#![allow(clippy::unwrap_used)]

use optinf_baselines::experience::{GridDynamics, Transition, random_walk};
use optinf_baselines::graph::TransitionCounts;
use optinf_baselines::lcut::{LCutDiscovery, LCutSettings};
use optinf_baselines::qcut::{CutCandidate, QCutDiscovery, QCutSettings, cut_procedure};
use optinf_baselines::replay::ReplaySettings;
use optinf_envs::grid::{Direction, GridSettings, MapSource};
use optinf_envs::{GridMap, GridWorld};
use optinf_framework::rng::seeded;
use rand::RngExt;

/// Two 5×5 rooms joined by a door in the middle of the wall column (51 free cells), start
/// top-left, goal bottom-right.
const TOY: &str = "S....#.....\n.....#.....\n...........\n.....#.....\n.....#....G\n";

fn toy() -> GridWorld {
    GridWorld::new(
        "toy_two_rooms",
        GridMap::parse(TOY).unwrap(),
        MapSource::Text,
        GridSettings::default(),
    )
    .unwrap()
}

/// `n` random walks from the start until the goal.
fn walks_to_goal(world: &GridWorld, n: usize, seed: u64) -> Vec<Vec<Transition>> {
    let mut rng = seeded(seed, 0);
    (0..n)
        .map(|_| random_walk(world, world.map().start(), 10_000_000, true, &mut rng).unwrap())
        .collect()
}

/// `n` random walks of `steps` steps from uniformly random free cells (the goal walked through).
fn walks_from_random_starts(
    world: &GridWorld,
    n: usize,
    steps: usize,
    seed: u64,
) -> Vec<Vec<Transition>> {
    let starts = GridDynamics::new(world).start_cells();
    let mut rng = seeded(seed, 0);
    (0..n)
        .map(|_| {
            let s = starts[rng.random_range(0..starts.len())];
            random_walk(world, s, steps, false, &mut rng).unwrap()
        })
        .collect()
}

fn pos(world: &GridWorld, cells: &[usize]) -> Vec<(usize, usize)> {
    cells.iter().map(|&c| world.map().position(c)).collect()
}

fn describe(world: &GridWorld, c: &CutCandidate) -> String {
    format!(
        "depth {} |V|={} |N_s|={} |N_t|={} c={:.3} |N_s||N_t|/c={:.0} (needs ≥ {:.0}, n_min {}) {} targets {:?}",
        c.depth,
        c.segment_size,
        c.source_side.len(),
        c.sink_side.len(),
        c.value,
        c.ratio,
        c.ratio_threshold,
        c.n_min,
        if c.accepted { "ACCEPTED" } else { "rejected" },
        pos(world, &c.targets)
    )
}

/// The cells of the doorway of a map whose rooms are split by the wall column `wall_col`:
/// (door, its left neighbour, its right neighbour).
fn doorway(world: &GridWorld, wall_col: usize) -> (usize, usize, usize) {
    let m = world.map();
    let door = (0..m.rows())
        .map(|r| m.index(r, wall_col))
        .find(|&c| !m.is_blocked(c))
        .unwrap();
    (
        door,
        m.neighbour(door, Direction::Left),
        m.neighbour(door, Direction::Right),
    )
}

/// Follows `policy` with deterministic moves from `from`; the cell reached when it first leaves
/// `init`, or `None` after `limit` moves.
fn follow(
    world: &GridWorld,
    init: &[usize],
    policy: &[(usize, usize)],
    from: usize,
    limit: usize,
) -> Option<usize> {
    let mut s = from;
    for _ in 0..limit {
        if !init.contains(&s) {
            return Some(s);
        }
        let a = policy.iter().find(|p| p.0 == s).unwrap().1;
        s = world.map().neighbour(s, Direction::from_action(a).unwrap());
    }
    None
}

/// Asserts that `cut` is one of the two doorway cuts: `N_s` = the left room (+ the door) and the
/// targets the first cell past the cut.
fn assert_doorway_cut(world: &GridWorld, wall_col: usize, cut: &CutCandidate) {
    let m = world.map();
    let (door, left, right) = doorway(world, wall_col);
    let left_room: Vec<usize> = (0..m.cells())
        .filter(|&c| !m.is_blocked(c) && m.position(c).1 < wall_col)
        .collect();
    assert!(cut.accepted, "{}", describe(world, cut));
    let mut expected = left_room.clone();
    if cut.targets == [door] {
        assert_eq!(
            cut.source_side, expected,
            "cut before the door: N_s is the left room"
        );
        assert_eq!(cut.cut_arcs.len(), 1);
        assert_eq!((cut.cut_arcs[0].0, cut.cut_arcs[0].1), (left, door));
    } else {
        assert_eq!(cut.targets, [right], "{}", describe(world, cut));
        expected.push(door);
        expected.sort_unstable();
        assert_eq!(
            cut.source_side, expected,
            "cut after the door: N_s is the left room and the door"
        );
        assert_eq!((cut.cut_arcs[0].0, cut.cut_arcs[0].1), (door, right));
    }
    assert_eq!(
        cut.source_side.len() + cut.sink_side.len(),
        m.cells() - (0..m.cells()).filter(|&c| m.is_blocked(c)).count()
    );
}

#[test]
fn q_cut_on_the_toy_two_rooms_cuts_the_doorway() {
    // 30 random-walk episodes from the top-left until the goal, s = start, t = goal.
    let world = toy();
    let m = world.map();
    let (door, _, right) = doorway(&world, 5);
    let mut sizes = Vec::new();
    for seed in 0..10 {
        let episodes = walks_to_goal(&world, 30, seed);
        let counts = TransitionCounts::from_episodes(m.cells(), episodes.iter().map(Vec::as_slice));
        assert_eq!(counts.visited().len(), 51);
        let cuts =
            cut_procedure(&counts, &[m.start()], m.goal(), &QCutSettings::default()).unwrap();
        for c in &cuts {
            println!("toy seed {seed}: {}", describe(&world, c));
        }
        let top = &cuts[0];
        assert_doorway_cut(&world, 5, top);
        assert!(
            (0.15..=0.35).contains(&top.value),
            "cut value {}",
            top.value
        );
        assert!((top.value - top.flow).abs() < 1e-12);
        assert!(
            top.ratio >= 10.0 * 51.0 * 4.0,
            "far above q_min |V| = 510: {}",
            top.ratio
        );
        // No sub-cut of the segments passes (they would only cut off a corner or the door).
        assert!(cuts[1..].iter().all(|c| !c.accepted));
        sizes.push((top.source_side.len(), top.sink_side.len(), top.value));

        // The same experience through Q-Cut's schedule (a cut after episode 30) makes one option.
        let settings = QCutSettings {
            k_cut: 30,
            ..QCutSettings::default()
        };
        let mut q = QCutDiscovery::new(settings, ReplaySettings::default(), m.cells(), m.goal());
        let mut made = Vec::new();
        for (e, ep) in episodes.iter().enumerate() {
            made.extend(
                q.after_episode(e, m.start(), ep, &mut seeded(seed, 1))
                    .unwrap(),
            );
        }
        assert_eq!(made.len(), 1);
        let info = &made[0].info;
        assert_eq!(info.episode, 29);
        assert_eq!(info.targets, top.targets);
        assert_eq!(info.initiation, top.source_side);
        // Its replayed policy walks from every initiation state to the target (deterministic moves).
        let policy: Vec<(usize, usize)> =
            serde_json::from_value(info.detail["policy"].clone()).unwrap();
        for &s in &info.initiation {
            assert_eq!(
                follow(&world, &info.initiation, &policy, s, 60),
                Some(info.targets[0]),
                "from {:?}",
                m.position(s)
            );
        }
    }
    println!("toy (|N_s|, |N_t|, c) over seeds 0..10: {sizes:?}");
    // A reference run of this experiment, written independently of this crate, found |N_s| = 26,
    // |N_t| = 25, c = 0.197 (target right of the door) for its seed; the cut before the door
    // (25/26, target the door) has the same expected capacity 1/4.
    assert!(
        sizes.iter().any(|s| s.0 == 26) && sizes.iter().any(|s| s.0 == 25),
        "both doorway cuts occur"
    );
    let _ = (door, right);
}

#[test]
fn l_cut_on_the_toy_two_rooms_finds_the_door() {
    // 60 episodes of 300 random-walk steps from random starts, one local graph each.
    let world = toy();
    let m = world.map();
    let (door, left, right) = doorway(&world, 5);
    for seed in 0..5 {
        let mut l = LCutDiscovery::new(
            LCutSettings::default(),
            ReplaySettings::default(),
            m.cells(),
            m.goal(),
        );
        let mut made = Vec::new();
        for (e, w) in walks_from_random_starts(&world, 60, 300, seed)
            .iter()
            .enumerate()
        {
            made.extend(l.after_episode(e, w, &mut seeded(seed, 1)).unwrap());
        }
        let mut ranked: Vec<usize> = (0..m.cells()).filter(|&s| l.hits(s).0 > 0).collect();
        ranked.sort_by(|&a, &b| l.hit_ratio(b).total_cmp(&l.hit_ratio(a)).then(a.cmp(&b)));
        let shown: Vec<String> = ranked[..5]
            .iter()
            .map(|&s| format!("{:?} {:.2}", m.position(s), l.hit_ratio(s)))
            .collect();
        println!(
            "toy seed {seed}: hit ratios {}; subgoals {:?}; accepted {}/60",
            shown.join(", "),
            pos(&world, l.subgoals()),
            l.accepted_splits
        );
        assert!(
            [door, left, right].contains(&ranked[0]),
            "highest hit ratio at {:?}",
            m.position(ranked[0])
        );
        assert_eq!(
            l.subgoals().len(),
            1,
            "one subgoal after neighbour suppression: {:?}",
            pos(&world, l.subgoals())
        );
        assert!([door, left, right].contains(&l.subgoals()[0]));
        // Away from the doorway every ratio is small (the reference run: ≤ 0.05 with t_c = 0.05).
        for &s in &ranked {
            if ![door, left, right].contains(&s) {
                assert!(
                    l.hit_ratio(s) < 0.2,
                    "{:?}: {}",
                    m.position(s),
                    l.hit_ratio(s)
                );
            }
        }
        assert_eq!(made.len(), 1);
        assert_eq!(made[0].info.targets, l.subgoals());
    }
}

#[test]
fn both_find_the_doorway_of_the_20x20_two_rooms() {
    let world = GridWorld::named("two_rooms").unwrap();
    let m = world.map();
    let (door, left, right) = doorway(&world, 9);
    for seed in 0..3 {
        // Q-Cut: 10 random walks from the start to the goal.
        let episodes = walks_to_goal(&world, 10, seed);
        let counts = TransitionCounts::from_episodes(m.cells(), episodes.iter().map(Vec::as_slice));
        let cuts =
            cut_procedure(&counts, &[m.start()], m.goal(), &QCutSettings::default()).unwrap();
        let steps: usize = episodes.iter().map(Vec::len).sum();
        for c in &cuts {
            println!(
                "two_rooms seed {seed} ({steps} steps): Q-Cut {}",
                describe(&world, c)
            );
        }
        assert_doorway_cut(&world, 9, &cuts[0]);
        assert!(cuts[1..].iter().all(|c| !c.accepted));

        // L-Cut: 200 local graphs of 1000 random-walk steps (h_max) from random starts.
        let mut l = LCutDiscovery::new(
            LCutSettings::default(),
            ReplaySettings::default(),
            m.cells(),
            m.goal(),
        );
        for (e, w) in walks_from_random_starts(&world, 200, 1000, seed)
            .iter()
            .enumerate()
        {
            l.after_episode(e, w, &mut seeded(seed, 1)).unwrap();
        }
        let mut ranked: Vec<usize> = (0..m.cells()).filter(|&s| l.hits(s).0 > 0).collect();
        ranked.sort_by(|&a, &b| l.hit_ratio(b).total_cmp(&l.hit_ratio(a)).then(a.cmp(&b)));
        let shown: Vec<String> = ranked[..6]
            .iter()
            .map(|&s| format!("{:?} {:.2}", m.position(s), l.hit_ratio(s)))
            .collect();
        println!(
            "two_rooms seed {seed}: L-Cut hit ratios {}; subgoals (in order) {:?}; accepted {}/200",
            shown.join(", "),
            pos(&world, l.subgoals()),
            l.accepted_splits
        );
        assert!(
            [door, left, right].contains(&ranked[0]),
            "highest hit ratio at {:?}",
            m.position(ranked[0])
        );
        assert!(
            l.subgoals().iter().any(|s| [door, left, right].contains(s)),
            "a doorway subgoal"
        );
    }
}

#[test]
fn report_what_both_find_on_obstacles_and_corridors() {
    for name in ["obstacles", "corridors"] {
        let world = GridWorld::named(name).unwrap();
        let m = world.map();
        for seed in 0..2 {
            let episodes = walks_to_goal(&world, 10, seed);
            let counts =
                TransitionCounts::from_episodes(m.cells(), episodes.iter().map(Vec::as_slice));
            let cuts =
                cut_procedure(&counts, &[m.start()], m.goal(), &QCutSettings::default()).unwrap();
            for c in &cuts {
                println!("{name} seed {seed}: Q-Cut {}", describe(&world, c));
            }
            let mut l = LCutDiscovery::new(
                LCutSettings::default(),
                ReplaySettings::default(),
                m.cells(),
                m.goal(),
            );
            for (e, w) in walks_from_random_starts(&world, 200, 1000, seed)
                .iter()
                .enumerate()
            {
                l.after_episode(e, w, &mut seeded(seed, 1)).unwrap();
            }
            let mut ranked: Vec<usize> = (0..m.cells()).filter(|&s| l.hits(s).0 > 0).collect();
            ranked.sort_by(|&a, &b| l.hit_ratio(b).total_cmp(&l.hit_ratio(a)).then(a.cmp(&b)));
            let shown: Vec<String> = ranked[..6]
                .iter()
                .map(|&s| format!("{:?} {:.2}", m.position(s), l.hit_ratio(s)))
                .collect();
            println!(
                "{name} seed {seed}: L-Cut hit ratios {}; subgoals {:?}; accepted {}/200",
                shown.join(", "),
                pos(&world, l.subgoals()),
                l.accepted_splits
            );
            if name == "obstacles" {
                // No bottleneck: the only s–t cuts worth the name cut off the start corner.
                assert!(
                    cuts.iter().all(|c| !c.accepted),
                    "obstacles: Q-Cut accepted a cut"
                );
            }
        }
    }
}
