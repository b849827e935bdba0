"""The GIL is released during a fit; a plugin loaded from Python is used in a fit."""

import threading
import time

import pytest

import optinf


def test_fit_in_one_thread_while_another_keeps_running(demos, pendulum_model_spec):
    # Long enough that a fit holding the GIL would leave the loop below a handful of ticks.
    spec = dict(pendulum_model_spec, em={"iterations": 300, "tolerance": 0.0})
    model = optinf.OptionModel.from_spec(spec, demos)
    done = threading.Event()
    box = {}

    def work():
        box["report"] = model.fit(demos)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    ticks = 0
    while not done.is_set():
        ticks += 1  # pure Python work: it runs only while the fit does not hold the GIL
        time.sleep(0)
    t.join()
    assert box["report"].iterations == 300
    # The loop ran while the fit did: the fit released the GIL (no claim on the time it took).
    assert ticks > 100, ticks


def test_plugin_loaded_from_python_is_used_in_a_fit(squashed_gaussian, demos, pendulum_model_spec):
    info = optinf.load_plugin(squashed_gaussian)
    assert info["name"] == "bounded" and len(info["sha256"]) == 64
    assert any(k["kind"] == "bounded/squashed_gaussian" for k in optinf.list_kinds())
    spec = dict(pendulum_model_spec)
    spec["sub_policy"] = {"type": "bounded/squashed_gaussian", "features": "lin", "low": [-350.0], "high": [350.0]}
    model = optinf.OptionModel.from_spec(spec, demos)
    report = model.fit(demos)
    assert report.log_likelihood[-1] > report.log_likelihood[0]
    saved = model.to_dict()
    assert saved["sub_policy"][0]["type"] == "bounded/squashed_gaussian"


def test_unknown_plugin_kind_without_the_plugin_is_a_spec_error(demos, pendulum_model_spec):
    spec = dict(pendulum_model_spec, sub_policy={"type": "nobody/nothing", "features": "lin"})
    with pytest.raises(optinf.SpecError, match="nobody/nothing"):
        optinf.OptionModel.from_spec(spec, demos)


def test_ctrl_c_raises_keyboard_interrupt_between_iterations(demos, pendulum_model_spec):
    import os
    import signal

    spec = dict(pendulum_model_spec, em={"iterations": 100000, "tolerance": 0.0})
    model = optinf.OptionModel.from_spec(spec, demos)
    seen = []
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    started = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        model.fit(demos, callback=lambda r: seen.append(r["iteration"]))
    timer.cancel()
    assert time.perf_counter() - started < 30
    assert 0 < len(seen) < 100000
    # The stop request is cleared: the next fit runs to its end.
    quick = optinf.OptionModel.from_spec(pendulum_model_spec, demos)
    assert quick.fit(demos).iterations > 0
