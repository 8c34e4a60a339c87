"""The training example runs and reports (a few generations: its learning is measured in
docs/python.md)."""

import pathlib
import subprocess
import sys

EXAMPLE = pathlib.Path(__file__).parent.parent / "examples" / "train_cem.py"


def test_the_cem_example_runs():
    out = subprocess.run(
        [sys.executable, str(EXAMPLE), "--generations", "3", "--population", "8", "--worlds", "4"],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    ).stdout
    assert out.count("generation") == 3
    assert "held-out worlds: CEM linear policy goal rate" in out


def test_the_bench_prints_its_headline_last():
    out = subprocess.run(
        [sys.executable, "-m", "tamp.bench", "--worlds", "64", "--steps", "5", "--rounds", "1", "--highway-seconds", "0.2"],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    ).stdout
    last = out.strip().splitlines()[-1]
    name, value = last.split(": ")
    assert name == "python_rust_ratio" and 0.0 < float(value) < 10.0
