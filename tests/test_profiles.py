"""The book's profiles: each cell's settings, overrides by flat name, workers."""

import pytest

from trexbook import profiles


def test_cell_config_profiles_and_overrides():
    full = profiles.cell_config("swimmer", (0.25, 0.75), "full")
    assert (full.sample.m, full.sample.epsilon, full.sample.T, full.segment.l, full.segment.alpha) == (
        25,
        0.05,
        500,
        20,
        5,
    )
    smoke = profiles.cell_config("swimmer", (0.25, 0.75), "smoke", m=4, proxy_steps=3, l=None)
    assert smoke.sample.m == 4 and smoke.proxy.steps == 3 and smoke.segment.l == 10
    with pytest.raises(ValueError, match="unknown cell setting 'mm'"):
        profiles.cell_config("swimmer", (0.5, 0.5), "smoke", mm=3)
    with pytest.raises(ValueError, match="unknown profile 'huge'"):
        profiles.cell_config("swimmer", (0.5, 0.5), "huge")


def test_proxy_workers(monkeypatch):
    monkeypatch.delenv("TREX_PROXY_WORKERS", raising=False)
    assert profiles.proxy_workers("smoke") == 1
    assert profiles.proxy_workers("full") >= 1
    assert profiles.proxy_workers("full", 3) == 3
    monkeypatch.setenv("TREX_PROXY_WORKERS", "1")
    assert profiles.proxy_workers("full") == 1


def test_cell_workers_per_profile(monkeypatch):
    monkeypatch.setattr(profiles.os, "cpu_count", lambda: 4)
    assert (
        profiles.cell_workers("quick") == 4
        and profiles.cell_workers("full") == 1
        and profiles.cell_workers("smoke") == 1
    )
    assert profiles.cell_workers("full", 3) == 3


def test_settings_say_where_each_came_from():
    """Full: the environment's proxy and the defaults; quick: the profile's whole proxy; overrides: the notebook."""
    full = profiles.settings("halfcheetah", (0.5, 0.5), "full").set_index("setting")["from"]
    assert full["proxy.eval_every"].startswith("environment") and full["sample.m"] == "default"
    quick = profiles.settings("halfcheetah", (0.5, 0.5), "quick", m=4).set_index("setting")
    assert quick.loc["proxy.eval_every", "from"] == "profile quick" and quick.loc["proxy.steps", "value"] == 50
    assert quick.loc["sample.m", "from"] == "notebook override" and quick.loc["sample.m", "value"] == 4
    assert quick.loc["runs", "from"] == "profile quick"
