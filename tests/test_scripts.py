"""Smoke tests of the example scripts in fits/, at small settings, in this process
(so they share the compiled kernels of the other tests)."""

import runpy
from pathlib import Path

import pytest

import jaxpen

# each script runs a whole analysis as a user runs it (10-15 s): the slow tier
pytestmark = pytest.mark.slow

FITS = Path(__file__).resolve().parent.parent / "fits"


def _main(name):
    return runpy.run_path(str(FITS / name), run_name="fits_" + name.removesuffix(".py"))["main"]


def test_make_data_rebuilds_the_shipped_data_set(tmp_path):
    _main("make_data.py")(["--out", str(tmp_path / "rebuilt.csv")])
    assert (tmp_path / "rebuilt.csv").read_bytes() == jaxpen.model.example_path().read_bytes()


def test_paper_analysis_runs_on_a_csv(noisy_csv, tmp_path, capsys):
    _main("paper_analysis.py")([str(noisy_csv), "--out", str(tmp_path), "--bootstrap", "3", "--no-compare",
                                "--no-figures"])
    text = capsys.readouterr().out
    assert "Joint fit" in text and "Stepwise fit" in text and "Bootstrap: 3 resampled" in text
    assert "paper's framing" in text and "stderr ratio" in text
    back = jaxpen.FitResult.from_json(tmp_path / "fit.json")
    assert back.objective == "depths" and back.converged
    assert (tmp_path / "report.txt").read_text().startswith("jaxpen fit of")
