"""Shared fixtures: the crate root, a way to run the Rust examples and binary."""
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
REALFILE = ROOT.parent / "shared" / "realdata" / "mms1_fgm_brst_l2_20151016130524_v4.18.1.cdf"


def run_example(name, *args):
    cargo = os.environ.get("FGMCAL_CARGO", "cargo")
    subprocess.run([cargo, "run", "--quiet", "--example", name, "--", *map(str, args)],
                   cwd=ROOT, check=True)


@pytest.fixture(scope="session")
def sample_products(tmp_path_factory):
    out = tmp_path_factory.mktemp("products")
    run_example("product_sample", out)
    return out
