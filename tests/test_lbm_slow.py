"""Slow physics validation: 2D cylinder at Re = 100 against the REFERENCE.md bands.

Run with ``pytest -m slow`` (about two minutes on a 2-core CPU).
"""

import pytest

from taichinav.wake import generate as wakegen
from taichinav.wake.diagnostics import wake_diagnostics
from taichinav.wake.file import read_wake

ST_BAND = (0.164 * 0.97, 0.166 * 1.03)
CD_BAND = (1.33 * 0.95, 1.35 * 1.05)


@pytest.mark.slow
def test_cylinder_re100_strouhal_and_drag_in_band(tmp_path):
    cfg = wakegen.default_config(2, 100.0, resolution=16, spinup=60.0, record=30.0,
                                 out_spacing=0.25)
    out = tmp_path / "re100.h5"
    wakegen.generate(cfg, out, progress=False)
    d = wake_diagnostics(read_wake(out, load_velocity=False))
    assert d["periods"] > 4
    assert ST_BAND[0] <= d["st"] <= ST_BAND[1], d
    assert CD_BAND[0] <= d["cd_mean"] <= CD_BAND[1], d


@pytest.mark.slow
def test_tiny_3d_wake_file_has_span_and_diagnostics(tmp_path):
    cfg = wakegen.default_config(3, 300.0, resolution=5, spinup=1.0, record=1.0,
                                 out_spacing=0.2)
    out = tmp_path / "w3.h5"
    wakegen.generate(cfg, out, progress=False)
    w = read_wake(out)
    assert w.dim == 3 and w.span_periodic and w.span == pytest.approx(4.0)
    assert w.velocity.dtype.name == "float16"
    assert w.velocity.shape == (cfg.n_record, 71, 41, 20, 3)
    assert "measured_spanwise_wavelength" in w.attrs
    assert "spanwise_wavelength" in wake_diagnostics(w)
