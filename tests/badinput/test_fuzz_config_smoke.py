"""Smoke run of bench/fuzz_config.py: a small seeded fuzz of every config loader.

Each mutated document gives a valid config or the loader's typed error, nothing else. The
full run (100,000 documents per loader) is ``.venv/bin/python bench/fuzz_config.py``.
"""

from __future__ import annotations

import importlib.util
import sys

import pytest
from support import REPO


@pytest.fixture(scope="module")
def fuzz_module():
    spec = importlib.util.spec_from_file_location("fuzz_config", REPO / "bench/fuzz_config.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["fuzz_config"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def all_loaders(fuzz_module, tmp_path_factory):
    import components.settings as settings

    saved = settings.tomllib
    try:
        yield {ld.name: ld for ld in fuzz_module.loaders(tmp_path_factory.mktemp("fuzz"))}
    finally:
        settings.tomllib = saved


@pytest.mark.parametrize(
    "name",
    [
        "firmware_sim",
        "camera_sim",
        "gateway",
        "vision_bridge",
        "estimator",
        "controller",
        "deploy_profile",
    ],
)
def test_small_fuzz_gives_valid_configs_or_typed_errors(name, all_loaders, fuzz_module):
    outcomes, examples, _secs = fuzz_module.fuzz(all_loaders[name], 3000, seed=7)
    assert sum(outcomes.values()) == 3000
    assert outcomes["valid"] > 100 and outcomes["rejected (typed error)"] > 1000
    assert not examples, examples
    assert set(outcomes) == {"valid", "rejected (typed error)"}


def test_the_writer_round_trips_through_tomllib(fuzz_module):
    import math
    import tomllib

    doc = {"a": 1, "b": [1.5, "x"], "t": {"u": math.inf, "v": {"w": True}}, "n": math.nan}
    back = tomllib.loads(fuzz_module.dumps(doc))
    assert math.isnan(back.pop("n"))
    doc.pop("n")
    assert back == doc
