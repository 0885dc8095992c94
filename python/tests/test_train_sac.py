"""The Python SAC script's short run (python/train_sac.py): on a fixed seed, 4,000 environment steps
(1,504 updates) must lift the deterministic policy's mean return on 32 held-out episodes by at least
150 over the same policy untrained (measured: 611 untrained, 994 trained; the demonstration 3,205)."""

import importlib.util
import json
import os

import pytest

torch = pytest.importorskip("torch") if not os.environ.get("CI") else __import__("torch")

SCRIPT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "train_sac.py")
MARGIN = 150.0


def test_a_short_sac_run_improves_on_the_untrained_policy(tmp_path):
    spec = importlib.util.spec_from_file_location("train_sac", SCRIPT)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "sac.json"
    rc = script.main(["--envs", "16", "--env-steps", "4000", "--learning-starts", "1000", "--demo-episodes", "16",
                      "--eval-episodes", "32", "--seed", "1", "--no-q-filter", "--bc-weight", "2", "--threads", "1",
                      "--out", str(out), "--check-margin", str(MARGIN)])
    r = json.loads(out.read_text())
    assert r["updates"] > 1000 and r["env_steps"] == 4000
    assert r["demonstration"]["success_rate"] > 0.9  # the episodes are the task's, not broken ones
    assert rc == 0, (r["trained"], r["untrained"])
