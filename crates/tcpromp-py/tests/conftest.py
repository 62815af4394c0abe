"""Shared fixtures: the repository's files and the `tcpromp` CLI the results are compared with.

The CLI binary is $TCPROMP_BIN when set (CI sets it; a missing file is then an error), else
target/release/tcpromp, else target/debug/tcpromp. Without any, the CLI comparisons fail with
a message saying how to build it (they are the point of this suite, so they never skip).
"""
import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
SCENES = ROOT / "scenes"
DEMOS = ROOT / "data" / "demos"


def _cli_path():
    env = os.environ.get("TCPROMP_BIN")
    if env:
        p = pathlib.Path(env)
        if not p.is_file():
            raise RuntimeError(f"TCPROMP_BIN={env} does not exist")
        return p
    for profile in ("release", "debug"):
        p = ROOT / "target" / profile / "tcpromp"
        if p.is_file():
            return p
    raise RuntimeError(
        "no tcpromp binary: run `cargo build --release -p tcpromp-cli` or set TCPROMP_BIN")


@pytest.fixture(scope="session")
def cli():
    """Runs the CLI; returns the CompletedProcess (text)."""
    path = _cli_path()

    def run(*args, expect=0):
        r = subprocess.run([str(path), *map(str, args)], capture_output=True, text=True,
                           cwd=ROOT)
        assert expect is None or r.returncode == expect, f"{args}: exit {r.returncode}\n{r.stdout}\n{r.stderr}"
        return r

    return run


@pytest.fixture(scope="session")
def cli_json(cli):
    def run(*args, expect=0):
        return json.loads(cli(*args, expect=expect).stdout)

    return run


@pytest.fixture(scope="session")
def root():
    return ROOT


@pytest.fixture(scope="session")
def scene_path():
    return SCENES / "single_obstacle.toml"


@pytest.fixture(scope="session")
def demo_path():
    return DEMOS / "above.csv"
