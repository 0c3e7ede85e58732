"""scripts/official-bench/random_weights.py, which gives the official model the weights of
`uoais bench`, against the values the Rust RandomWeights is tested on
(tests/fixtures/random_weights.json): a side-by-side timing is only fair with the same network."""

import importlib.util
import json

import numpy as np

from conftest import REPO


def load_script():
    path = REPO / "scripts" / "official-bench" / "random_weights.py"
    spec = importlib.util.spec_from_file_location("random_weights", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_script_weights_match_the_rust_benchmark_bit_for_bit():
    rw = load_script()
    cases = json.loads((REPO / "tests" / "fixtures" / "random_weights.json").read_text())["cases"]
    assert len(cases) >= 5
    for case in cases:
        v = rw.value(case["name"], tuple(case["shape"]), case["seed"]).astype(np.float32).ravel()
        assert v.size == int(np.prod(case["shape"]))
        for i, bits in case["at"].items():
            got = int(v[int(i) : int(i) + 1].view(np.uint32)[0])
            assert got == bits, f"{case['name']} (seed {case['seed']}) [{i}]: {v[int(i)]} vs {np.uint32(bits).view(np.float32)}"
