"""The examples of docs/examples/ run as they are (a notebook is a jupytext percent script)."""

import runpy
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parent.parent / "docs" / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(script, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TAICHINAV_DATA", str(tmp_path / "data"))
    runpy.run_path(str(script), run_name="__main__")
    if script.stem == "own_flow":
        import taichinav as tn

        res = tn.Results.open(tmp_path / "own_flow.h5")
        assert res.n == 10_000 and (res.status == 1).mean() > 0.9
        assert (tmp_path / "own_flow.png").stat().st_size > 10_000
