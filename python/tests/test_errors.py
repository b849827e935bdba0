"""Each exception type, raised by a bad input, with the CLI's one-line message."""

import json
import subprocess

import numpy as np
import pytest

import optinf

BOX3 = {"type": "box", "low": [None] * 3, "high": [None] * 3}
BOX1 = {"type": "box", "low": [None], "high": [None]}


def _data(states, actions, **kw):
    return optinf.Dataset.from_arrays(states, actions, observation_space=BOX3, action_space=BOX1, **kw)


def test_hierarchy():
    for cls in (optinf.SpecError, optinf.DataError, optinf.PluginError, optinf.FileError):
        assert issubclass(cls, optinf.Error)
    assert issubclass(optinf.InferenceError, optinf.DataError)


def test_nan_names_trajectory_and_step():
    s = [np.zeros((4, 3)), np.zeros((5, 3))]
    s[1][3, 2] = np.nan
    with pytest.raises(optinf.DataError, match=r"^trajectory 1, step 3: states\[2\] is NaN; all values must be finite numbers$"):
        _data(s, [np.zeros((4, 1)), np.zeros((5, 1))])


def test_wrong_width_names_step():
    with pytest.raises(optinf.DataError, match=r"^trajectory 0, step 0: states has 2 values, expected 3"):
        _data([np.zeros((4, 2))], [np.zeros((4, 1))])


def test_mismatched_lengths():
    with pytest.raises(optinf.DataError, match=r"^trajectory 1: actions has 4 entries but there are 5 states$"):
        _data([np.zeros((3, 3)), np.zeros((5, 3))], [np.zeros((3, 1)), np.zeros((4, 1))])


def test_wrong_dtype_and_shape():
    with pytest.raises(optinf.DataError, match=r"^trajectory 0: states has dtype <U1"):
        _data([np.array([["a", "b", "c"]])], [np.zeros((1, 1))])
    with pytest.raises(optinf.DataError, match=r"^trajectory 0: states has shape \(2, 3, 1\)"):
        _data([np.zeros((2, 3, 1))], [np.zeros((2, 1))])


def test_discrete_action_out_of_space():
    with pytest.raises(optinf.DataError, match=r"^trajectory 0, step 1: actions value 7 is outside Discrete\(3\)"):
        optinf.Dataset.from_arrays(
            [np.zeros((2, 1))], [np.array([0, 7])],
            observation_space={"type": "discrete", "n": 2}, action_space={"type": "discrete", "n": 3},
        )


def test_spec_error_carries_the_cli_message(tmp_path, monkeypatch, optinf_bin, demos):
    monkeypatch.chdir(tmp_path)
    spec = {"options": 2, "activation": {"type": "softmax"}, "termination": {"type": "logistic"},
            "sub_policy": {"type": "no_such_policy"}}
    (tmp_path / "bad.json").write_text(json.dumps(spec))
    demos.save("demo.json")
    with pytest.raises(optinf.SpecError) as e:
        optinf.OptionModel.from_spec("bad.json", demos)
    message = str(e.value)
    assert "unknown sub_policy kind `no_such_policy`" in message and message.startswith("bad.json")
    cli = subprocess.run(
        [optinf_bin, "fit", "--spec", "bad.json", "--data", "demo.json", "--out", "m.json"],
        capture_output=True, text=True, check=False,
    )
    assert cli.returncode != 0 and message in cli.stderr
    with pytest.raises(optinf.SpecError, match=r"options"):
        optinf.OptionModel.from_spec({**spec, "options": 0, "sub_policy": {"type": "linear_gaussian"}}, demos)


def test_plugin_error(tmp_path):
    fake = tmp_path / "libnot_a_plugin.so"
    fake.write_bytes(b"not a shared library")
    with pytest.raises(optinf.PluginError, match="libnot_a_plugin.so"):
        optinf.load_plugin(fake)


def test_file_errors(tmp_path, demos):
    with pytest.raises(optinf.FileError, match="missing.json"):
        optinf.Dataset.load(tmp_path / "missing.json")
    demos.save(tmp_path / "d.json")
    with pytest.raises(optinf.FileError, match="already exists"):
        demos.save(tmp_path / "d.json")
    demos.save(tmp_path / "d.json", overwrite=True)


def test_malformed_data_file_is_a_data_error(tmp_path):
    (tmp_path / "d.json").write_text('{"format": "optinf-demonstrations", "version": 1,')
    with pytest.raises(optinf.DataError, match=r"d.json: line 1"):
        optinf.Dataset.load(tmp_path / "d.json")


def test_callback_exception_stops_the_fit(demos, pendulum_model_spec):
    model = optinf.OptionModel.from_spec(pendulum_model_spec, demos)
    seen = []

    def callback(report):
        seen.append(report["iteration"])
        if report["iteration"] == 2:
            raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        model.fit(demos, callback=callback)
    assert seen == [0, 1, 2]


@pytest.mark.parametrize("in_thread", [False, True])
def test_a_rust_panic_is_an_optinf_error_not_a_crash(in_thread):
    from optinf import _optinf

    with pytest.raises(optinf.Error, match=r"^internal error \(a bug, please report it\): broken on purpose$"):
        _optinf._panic_for_tests("broken on purpose", in_thread)


def test_run_with_a_bad_spec_is_a_spec_error(tmp_path):
    (tmp_path / "exp.json").write_text(json.dumps({"name": "x", "kind": "imitation"}))
    with pytest.raises(optinf.SpecError, match=r"exp.json"):
        optinf.run(tmp_path / "exp.json", out=tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_fit_warnings_are_python_warnings():
    discrete = {"type": "discrete", "n": 3}
    data = optinf.Dataset.from_arrays(
        [np.array([0]), np.array([1])], [np.array([1]), np.array([0])],
        observation_space=discrete, action_space={"type": "discrete", "n": 2},
    )
    spec = {"options": 2, "activation": {"type": "tabular"}, "termination": {"type": "tabular"},
            "sub_policy": {"type": "categorical"}, "init": {"type": "perturb", "scale": 0.5}}
    model = optinf.OptionModel.from_spec(spec, data)
    with pytest.warns(optinf.FitWarning, match=r"^none of the 2 trajectories has a second step"):
        report = model.fit(data)
    assert report.warnings == report.summary["warnings"] and len(report.warnings) == 1

