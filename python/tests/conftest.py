"""Shared fixtures: the `optinf` program and the example plugin, built by `cargo` (the script
scripts/test-all builds both and names them in OPTINF_BIN and OPTINF_PLUGIN_DIR)."""

import json
import os
import pathlib
import shutil
import signal

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session", autouse=True)
def sigint_raises_keyboard_interrupt():
    """The Ctrl-C tests send SIGINT to this process. A shell starts a background job (`cmd &`)
    with SIGINT ignored, and so would every Ray worker started from here: give the process
    Python's own handler back for the session."""
    before = signal.getsignal(signal.SIGINT)
    if before == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def _target_dirs():
    dirs = []
    if os.environ.get("CARGO_TARGET_DIR"):
        dirs.append(pathlib.Path(os.environ["CARGO_TARGET_DIR"]))
    dirs.append(REPO / "target")
    return [d / p for d in dirs for p in ("release", "debug")]


def _find(env, name):
    given = os.environ.get(env)
    if given:
        path = pathlib.Path(given)
        if env == "OPTINF_PLUGIN_DIR":
            path = path / name
        if not path.exists():
            pytest.fail(f"{env} is set but {path} does not exist")
        return path
    for d in _target_dirs():
        if (d / name).exists():
            return d / name
    if name == "optinf" and shutil.which("optinf"):
        return pathlib.Path(shutil.which("optinf"))
    pytest.skip(f"{name} is not built (run scripts/test-all, or cargo build, or set {env})")


@pytest.fixture(scope="session")
def optinf_bin():
    """The `optinf` program."""
    return _find("OPTINF_BIN", "optinf")


@pytest.fixture(scope="session")
def squashed_gaussian():
    """The example plugin library plugins/squashed-gaussian."""
    return _find("OPTINF_PLUGIN_DIR", "liboptinf_plugin_squashed_gaussian.so")


@pytest.fixture(scope="session")
def pendulum_model_spec():
    """The model of the pendulum imitation experiment, with fewer EM iterations."""
    spec = json.loads((REPO / "experiments" / "pendulum-imitation.json").read_text())["model"]
    spec["em"] = {"iterations": 12, "tolerance": 1e-6}
    return spec


@pytest.fixture(scope="session")
def demos():
    """Five pendulum demonstrations of the swing-up expert."""
    import optinf

    return optinf.record_demonstrations({"type": "pendulum"}, episodes=5, seed=0)
