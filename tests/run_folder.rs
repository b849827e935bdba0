//! Run folders (issue 9): an interrupted run resumes to the result of an uninterrupted one, and
//! the same spec and seed give byte-identical model files for any thread count.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

fn optinf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_optinf"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("optinf-runfolder-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A small reinforcement experiment: two learners × two seeds on the obstacle world, each with
/// one initialisation and with restarts of the initialisation (`rl.restarts`: the candidates
/// learn before the first checkpoint, and the choice must survive a resume), long enough (60
/// iterations) that an interrupt lands in the middle of it.
fn write_spec(dir: &Path, iterations: usize) -> PathBuf {
    let spec = json!({
        "name": "resume-check",
        "kind": "reinforcement",
        "environment": {"type": "obstacles"},
        "model": {
            "options": 4,
            "activation": {"type": "tabular"},
            "termination": {"type": "tabular", "init_prob": 0.5},
            "sub_policy": {"type": "categorical"},
            "init": {"type": "perturb", "scale": 0.5}
        },
        "weighter": {"type": "lspi", "gamma": 0.99, "v": "max"},
        "rl": {"iterations": iterations, "episodes": 20, "em_iterations": 1, "damping": 0.1, "reuse": 3, "restarts": null},
        "seeds": 2,
        "evaluation": {"rollouts": 10, "success": {"type": "terminated"}},
        "sweep": [{"name": "learner", "path": "/weighter", "values": [
            {"type": "lspi", "gamma": 0.99, "v": "max"},
            {"type": "q_learning", "gamma": 0.99, "v": "max"}
        ], "labels": ["lspi", "q_learning"]},
        {"name": "start", "path": "/rl/restarts", "values": [
            null,
            {"candidates": 2, "iterations": 8, "window": 3}
        ], "labels": ["one", "restarts"]}]
    });
    let path = dir.join("spec.json");
    std::fs::write(&path, serde_json::to_string_pretty(&spec).unwrap()).unwrap();
    path
}

fn run(spec: &Path, out: &Path, extra: &[&str], threads: usize) -> std::process::Output {
    optinf()
        .arg("run")
        .arg(spec)
        .arg("--out")
        .arg(out)
        .args(extra)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .output()
        .unwrap()
}

/// Every file under `dir/sub`, relative to `dir`, sorted.
fn files(dir: &Path, sub: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.join(sub)];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// A job record without its wall-clock fields (the only thing that may differ between runs).
fn without_seconds(mut v: Value) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(m) => {
                m.remove("seconds");
                m.values_mut().for_each(strip);
            }
            Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Models byte-identical, job records identical but for timings.
fn assert_same_results(a: &Path, b: &Path) {
    let models = files(a, "models");
    assert!(!models.is_empty());
    assert_eq!(models, files(b, "models"));
    for m in &models {
        assert!(
            std::fs::read(a.join(m)).unwrap() == std::fs::read(b.join(m)).unwrap(),
            "{} differs between {} and {}",
            m.display(),
            a.display(),
            b.display()
        );
    }
    let jobs = files(a, "jobs");
    assert_eq!(jobs, files(b, "jobs"));
    for j in &jobs {
        assert_eq!(
            without_seconds(read_json(&a.join(j))),
            without_seconds(read_json(&b.join(j))),
            "{}",
            j.display()
        );
    }
}

#[test]
fn an_interrupted_run_resumes_to_the_uninterrupted_result() {
    let dir = scratch("resume");
    let spec = write_spec(&dir, 60);
    let whole = dir.join("whole");
    let out = run(&spec, &whole, &[], 2);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // Start again, and interrupt it once a checkpoint exists (the run is then mid-way).
    let cut = dir.join("cut");
    let child = optinf()
        .arg("run")
        .arg(&spec)
        .arg("--out")
        .arg(&cut)
        .env("RAYON_NUM_THREADS", "2")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    let checkpoints = cut.join("checkpoints");
    loop {
        let any = checkpoints.exists() && !files(&cut, "checkpoints").is_empty();
        if any || Instant::now() > deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let interrupted = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&interrupted.stderr);
    // The interrupt landed before the run finished: exit 130, a message naming --resume, the
    // checkpoints on disk and no summary yet.
    assert_eq!(interrupted.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("--resume"), "{stderr}");
    assert!(!cut.join("summary.json").exists());
    let saved = files(&cut, "checkpoints");
    assert!(!saved.is_empty());
    for c in &saved {
        // Each checkpoint is a complete JSON document (written atomically).
        let v = read_json(&cut.join(c));
        assert!(v.is_object(), "{}", c.display());
    }

    // A plain second start refuses to overwrite the folder; --resume finishes it.
    let again = run(&spec, &cut, &[], 2);
    assert!(!again.status.success());
    let resumed = run(&spec, &cut, &["--resume"], 2);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert!(!cut.join("checkpoints").exists());
    assert_same_results(&whole, &cut);

    // Resuming a finished folder reads every saved job back and gives the same results.
    let again = run(&spec, &cut, &["--resume"], 1);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_same_results(&whole, &cut);
    // A damaged job record is a typed error naming the field, not a job read as empty.
    let job = cut.join(&files(&cut, "jobs")[0]);
    let mut record = read_json(&job);
    record.as_object_mut().unwrap().remove("iterations");
    std::fs::write(&job, record.to_string()).unwrap();
    let damaged = run(&spec, &cut, &["--resume"], 1);
    assert!(!damaged.status.success());
    let err = String::from_utf8_lossy(&damaged.stderr);
    assert!(err.contains("missing field `iterations`"), "{err}");

    // Resuming with another spec is refused.
    let other_dir = dir.join("other");
    std::fs::create_dir_all(&other_dir).unwrap();
    let other = write_spec(&other_dir, 61);
    let wrong = run(&other, &cut, &["--resume"], 2);
    assert!(!wrong.status.success());
    assert!(String::from_utf8_lossy(&wrong.stderr).contains("another spec"));
}

#[test]
fn model_files_are_byte_identical_for_one_and_two_threads() {
    let dir = scratch("threads");
    let spec = write_spec(&dir, 15);
    let one = dir.join("one");
    let two = dir.join("two");
    for (out, threads) in [(&one, 1), (&two, 2)] {
        let r = run(&spec, out, &[], threads);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    assert_same_results(&one, &two);
}

#[test]
fn imitation_models_are_byte_identical_for_one_and_two_threads() {
    let dir = scratch("threads-imitation");
    let spec = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join("experiments/pendulum-imitation.json");
    let one = dir.join("one");
    let two = dir.join("two");
    for (out, threads) in [(&one, 1), (&two, 2)] {
        let r = run(&spec, out, &["--quick"], threads);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    }
    assert_same_results(&one, &two);
}
