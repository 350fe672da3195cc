"""Wake generation end to end on a tiny lattice: file, resume, instability, CLI flags."""

import argparse
import dataclasses

import numpy as np
import pytest

from taichinav.wake import generate as wakegen
from taichinav.wake.file import read_wake


def _tiny(**kw):
    base = {"reynolds": 60.0, "resolution": 6, "x_min": -3.0, "x_max": 14.0, "y_half": 5.0,
            "sponge": 1.5, "spinup": 1.0, "record": 1.0, "out_spacing": 0.25}
    base.update(kw)
    return wakegen.default_config(2, **base)


def test_generate_writes_a_valid_wake(tmp_path):
    cfg = _tiny()
    out = tmp_path / "w.h5"
    stats = wakegen.generate(cfg, out, progress=False)
    w = read_wake(out)
    assert w.dim == 2 and w.reynolds == 60.0 and not w.time_periodic
    assert w.velocity.shape == (cfg.n_record, 57, 33, 2)
    assert np.allclose(w.t, 1.0 + 0.05 * np.arange(21))
    assert w.solid is not None and w.solid.sum() > 0
    assert np.all(w.velocity[:, w.solid.astype(bool)] == 0)
    far = w.velocity[-1, 0, -1]
    assert far[0] == pytest.approx(1.0, abs=0.1)
    d = w.diagnostics
    assert len(d["time"]) == len(d["cd"]) == len(d["cl"]) == cfg.n_spinup + cfg.n_record - 1
    assert np.all(d["cd"][-5:] > 0.5)
    assert "D2Q9" in w.source and "measured_cd_mean" in w.attrs
    assert stats["path"] == str(out)
    assert not wakegen.work_dir(out).exists()


def test_resume_continues_bit_for_bit(tmp_path):
    cfg = _tiny()
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    wakegen.generate(cfg, a, progress=False)
    part = wakegen.generate(cfg, b, progress=False, stop_at=25)
    assert part["path"] is None and not b.exists()
    assert (wakegen.work_dir(b) / "checkpoint.npz").exists()
    wakegen.generate(cfg, b, resume=True, progress=False)
    wa, wb = read_wake(a), read_wake(b)
    assert np.array_equal(wa.velocity, wb.velocity)
    assert np.allclose(wa.diagnostics["cd"], wb.diagnostics["cd"], atol=1e-5)


def test_instability_stops_with_a_clear_message_and_keeps_the_checkpoint(tmp_path):
    cfg = _tiny()
    out = tmp_path / "c.h5"
    wakegen.generate(cfg, out, progress=False, stop_at=3)
    ck = wakegen.work_dir(out) / "checkpoint.npz"
    with np.load(ck) as z:
        data = dict(z)
    data["f"][20:30, 25:35] = np.nan
    np.savez(ck, **data)
    before = ck.read_bytes()
    with pytest.raises(wakegen.InstabilityError, match="unstable|non-finite") as e:
        wakegen.generate(cfg, out, resume=True, progress=False)
    assert str(ck) in str(e.value)
    assert ck.read_bytes() == before and not out.exists()


def test_cli_arguments_and_bad_input():
    p = argparse.ArgumentParser()
    wakegen.add_generate_arguments(p)
    args = p.parse_args(["--dim", "3", "--resolution", "10"])
    cfg = wakegen.config_from_args(args)
    assert cfg.dim == 3 and cfg.resolution == 10 and cfg.reynolds == 300.0
    assert cfg.dtype == "float16" and cfg.out_spacing == 0.1
    with pytest.raises(ValueError, match="resolution"):
        wakegen.config_from_args(p.parse_args(["--dim", "2", "--resolution", "2"]))
    with pytest.raises(ValueError, match="region"):
        wakegen.config_from_args(p.parse_args(["--dim", "2", "--region", "-2", "40", "-4", "4"]))
    for flag in ("--out-spacing", "--out-interval", "--span"):
        with pytest.raises(ValueError, match=f"{flag} must be positive, got 0"):
            wakegen.config_from_args(p.parse_args(["--dim", "3", flag, "0"]))


def test_default_paths(monkeypatch, tmp_path):
    monkeypatch.setenv("TAICHINAV_DATA", str(tmp_path))
    assert wakegen.default_wake_path(2, 300.0) == tmp_path / "wakes" / "cylinder2d_re300.h5"
    # without --out: only the default settings write the default wake's cache file
    wakes = tmp_path / "wakes"
    assert wakegen.output_path(wakegen.default_config(3, 300.0)) == wakes / "cylinder3d_re300.h5"
    assert (wakegen.output_path(wakegen.default_config(3, 300.0, resolution=16))
            == wakes / "cylinder3d_re300_n16.h5")
    with pytest.raises(ValueError, match=r"\(mach\) need --out"):
        wakegen.output_path(wakegen.default_config(2, 300.0, mach=0.1))
    cfg = wakegen.default_config(2, 300.0)
    assert cfg.u_lattice / wakegen.CS <= 0.15 + 1e-12
    assert 0.5 < cfg.tau < 0.53
    assert 0.05 * cfg.resolution / cfg.u_lattice == cfg.steps_per_output


def test_ensure_default_wake_returns_the_cached_file_at_once(monkeypatch, tmp_path):
    monkeypatch.setenv("TAICHINAV_DATA", str(tmp_path))
    path = wakegen.default_wake_path(2, 300.0)
    path.parent.mkdir(parents=True)
    path.write_bytes(b"cached")
    assert wakegen.ensure_default_wake(2, 300.0) == path
    assert path.read_bytes() == b"cached"


def test_run_generate_on_a_complete_file_with_resume_is_a_no_op(tmp_path, capsys):
    out = tmp_path / "done.h5"
    out.write_bytes(b"x")
    p = argparse.ArgumentParser()
    wakegen.add_generate_arguments(p)
    assert wakegen.run_generate(p.parse_args(["--dim", "2", "--out", str(out), "--resume"])) == 0
    assert "already complete" in capsys.readouterr().out
    # without --resume neither a finished wake nor an unfinished run's checkpoint is replaced
    with pytest.raises(ValueError, match="already exists"):
        wakegen.run_generate(p.parse_args(["--dim", "2", "--out", str(out)]))
    assert out.read_bytes() == b"x"
    work = wakegen.work_dir(tmp_path / "half.h5")
    work.mkdir()
    (work / "checkpoint.npz").write_bytes(b"ckpt")
    with pytest.raises(ValueError, match="pass --resume"):
        wakegen.run_generate(p.parse_args(["--dim", "2", "--out", str(tmp_path / "half.h5")]))
    assert (work / "checkpoint.npz").read_bytes() == b"ckpt"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["done.h5", "half.h5.work"]


def test_running_strouhal_from_zero_crossings():
    t = np.arange(0, 50, 0.05)
    assert wakegen.running_strouhal(t, 0.5 * np.sin(2 * np.pi * 0.2 * t)) == pytest.approx(
        0.2, rel=1e-3)
    assert np.isnan(wakegen.running_strouhal(t, np.zeros_like(t)))


def test_cost_of_the_default_3d_run_follows_from_its_configuration():
    cfg = wakegen.default_config(3, 300.0)
    c = wakegen.cost(cfg)
    n = cfg.resolution
    assert c["lattice"] == [27 * n + 1, 20 * n + 1, 4 * n]
    # simulated time / lattice time step, and every cell updated every step
    assert c["steps"] == pytest.approx((cfg.spinup + cfg.record) / cfg.dt, rel=1e-3)
    assert c["updates"] == c["steps"] * c["cells"]
    # one float32 buffer of the 19 populations (the in-place step), two with the pull step
    assert c["population_bytes"] == 19 * 4 * c["cells"]
    pull = wakegen.cost(dataclasses.replace(cfg, streaming="pull"))
    assert pull["population_bytes"] == 2 * 19 * 4 * c["cells"]
    # float16 record over the 141 x 81 x 40 navigation grid, 3 components
    assert c["output_bytes"] == cfg.n_record * 141 * 81 * 40 * 3 * 2


def test_a_fine_3d_wake_spins_up_until_it_is_three_dimensional():
    # at 20 cells/D the wake turns three-dimensional only at t = 70 D/U: a default record
    # from 50 D/U would mix two states (wake.diagnostics.unsettled)
    assert wakegen.default_config(3, 300.0).spinup == 50.0
    assert wakegen.default_config(3, 300.0, resolution=16).spinup == 50.0
    fine = wakegen.default_config(3, 300.0, resolution=20)
    assert fine.spinup >= 110.0
    assert wakegen.cost(fine)["simulated_time"] == fine.spinup + fine.record
    # an explicit spin-up is kept, and 2D is unchanged
    assert wakegen.default_config(3, 300.0, resolution=20, spinup=5.0).spinup == 5.0
    assert wakegen.default_config(2, 300.0, resolution=28).spinup == 40.0


def test_estimate_times_the_solver_and_writes_nothing(tmp_path, capsys):
    cfg = _tiny()
    est = wakegen.estimate(cfg, seconds=0.2)
    assert est["measured_steps"] >= 2 * cfg.steps_per_output and est["mlups"] > 0
    assert est["estimated_seconds"] == pytest.approx(est["updates"] / (est["mlups"] * 1e6))
    assert "MLUPS" in wakegen.format_estimate(cfg, est)
    p = argparse.ArgumentParser()
    wakegen.add_generate_arguments(p)
    out = tmp_path / "w.h5"
    args = p.parse_args(["--dim", "2", "--re", "60", "--resolution", "6", "--domain", "-3",
                         "14", "5", "--region", "-2", "8", "-4", "4", "--spinup", "1",
                         "--record", "1", "--out-spacing", "0.25", "--out", str(out), "--estimate"])
    assert wakegen.run_generate(args) == 0
    assert "cell updates" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []


def test_a_stale_cached_default_wake_is_used_with_a_warning(monkeypatch, tmp_path, capsys):

    import h5py

    monkeypatch.setenv("TAICHINAV_DATA", str(tmp_path))
    path = wakegen.default_wake_path(3, 300.0)
    path.parent.mkdir(parents=True)
    old = dataclasses.replace(wakegen.default_config(3, 300.0), x_min=-6.0, spinup=70.0)
    with h5py.File(path, "w") as f:
        f.attrs["generate_config"] = old.to_json()
    assert wakegen.ensure_default_wake(3, 300.0) == path
    err = capsys.readouterr().err
    assert "older default settings (x_min, spinup differ)" in err
    with h5py.File(path, "w") as f:
        f.attrs["generate_config"] = wakegen.default_config(3, 300.0).to_json()
    wakegen.ensure_default_wake(3, 300.0)
    assert capsys.readouterr().err == ""


def test_a_kill_stops_generation_as_ctrl_c_does():
    """SIGTERM inside the run loop raises KeyboardInterrupt (which saves a checkpoint: a
    background job ignores SIGINT, so a kill is how it is stopped), and the previous handler
    is back afterwards."""
    import os
    import signal
    import time

    from taichinav.wake.lbm_work import sigterm_as_interrupt

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt):
        with sigterm_as_interrupt():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler interrupts this at once
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_run_from_another_runs_last_state_records_that_wake_anew(tmp_path):
    """--initial-state: the developed flow of one run (its kept last checkpoint) recorded
    again on a coarser grid starts exactly where the first run ended; a state of another
    flow is refused."""
    first = tmp_path / "a.h5"
    wakegen.generate(_tiny(), first, progress=False, keep_work=True)
    state = wakegen.checkpoint_path(first)
    assert state.exists()
    cfg = _tiny(spinup=0.0, record=0.5, out_spacing=0.5)
    again = tmp_path / "b.h5"
    wakegen.generate(cfg, again, progress=False, initial_state=state)
    a, b = read_wake(first), read_wake(again)
    assert b.t[0] == 0.0 and len(b.t) == cfg.n_record
    # b's nodes are every other one of a's: its first snapshot is a's last
    assert np.allclose(b.x, a.x[::2]) and np.allclose(b.y, a.y[::2])
    np.testing.assert_allclose(b.velocity[0], a.velocity[-1, ::2, ::2], atol=1e-6)
    assert b.attrs["initial_state"] == str(state)
    assert b.attrs["initial_state_time"] == pytest.approx(a.t[-1])
    with pytest.raises(ValueError, match=r"another flow \(reynolds differ\)"):
        wakegen.generate(_tiny(reynolds=80.0), tmp_path / "c.h5", progress=False,
                         initial_state=state)
    assert not (tmp_path / "c.h5").exists() and not wakegen.work_dir(tmp_path / "c.h5").exists()
