"""Experiments from Python: optinf.run gives the summary that optinf run writes."""

import json

from conftest import REPO

import optinf


def test_run_quick_pendulum_imitation(tmp_path):
    out = tmp_path / "run"
    summary = optinf.run(REPO / "experiments" / "pendulum-imitation.json", out=out, quick=True, progress=False)
    on_disk = json.loads((out / "summary.json").read_text())
    assert summary["folder"] == str(out)
    assert {k: v for k, v in summary.items() if k != "folder"} == on_disk
    assert summary["jobs"] and (out / "spec.json").exists()


def test_list_kinds_has_every_family():
    kinds = optinf.list_kinds()
    families = {k["family"] for k in kinds}
    assert {"feature map", "activation", "termination", "sub_policy", "environment", "weighter"} <= families
    assert {"kind": "hireps", "family": "weighter"}.items() <= next(k for k in kinds if k["kind"] == "hireps").items()
