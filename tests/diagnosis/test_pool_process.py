"""Tests of a diagnosis's processes: light worker imports, one BLAS thread beside the pool, a figure drawn beside."""

import os
import subprocess
import sys

import pytest

from stewartsim.diagnosis import engine as engine_module
from stewartsim.diagnosis import report as report_module
from stewartsim.diagnosis.report import write_report

from tests.diagnosis.test_engine import LIB, T, U, Counting
from tests.diagnosis.test_report import diag  # noqa: F401  (the module's fixture)


def test_a_worker_imports_no_residual_statistics():
    # a spawned worker imports the engine (its pool functions); scipy.signal and scipy.stats cost it seconds
    code = ("import sys, stewartsim.diagnosis.engine, stewartsim.diagnosis.simulator; "
            "print(sorted(m for m in ('stewartsim.data.residuals', 'stewartsim.diagnosis.acceptance', 'scipy.signal', "
            "'scipy.stats', 'statsmodels') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _blas_threads():
    from threadpoolctl import threadpool_info

    return sorted({(i["filepath"], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"})


def test_blas_is_one_thread_while_an_engine_has_a_pool():
    pytest.importorskip("threadpoolctl")
    import numpy as np  # noqa: F401  (its BLAS loaded)

    before = _blas_threads()
    assert before
    engine_module._one_blas_thread(True)
    engine_module._one_blas_thread(True)            # a second engine
    assert {n for _, n in _blas_threads()} == {1}
    engine_module._one_blas_thread(False)           # the first one closes: the other still has its pool
    assert {n for _, n in _blas_threads()} == {1}
    engine_module._one_blas_thread(False)
    assert _blas_threads() == before and engine_module._BLAS_LIMIT == {"engines": 0, "limiter": None}


def test_an_engine_with_workers_limits_blas_until_closed(monkeypatch):
    pytest.importorskip("threadpoolctl")
    from stewartsim.diagnosis.config import DiagnosisConfig
    from stewartsim.paths import ROOT

    monkeypatch.syspath_prepend(str(ROOT))         # the workers unpickle this module's simulator
    before = _blas_threads()
    eng = engine_module.Engine(Counting(), {"m.y": 1.5 * U}, LIB, DiagnosisConfig(), T, {}, False, workers=2)
    try:
        assert {n for _, n in _blas_threads()} == {1}
        assert eng.run_many([engine_module.Model([0.1], {}), engine_module.Model([0.2], {})])[1]["m.y"][3] == \
            pytest.approx(1.6 * U[3])
    finally:
        eng.close()
    assert _blas_threads() == before
    eng.close()                                     # twice: nothing more is restored
    assert _blas_threads() == before and engine_module._BLAS_LIMIT["engines"] == 0


@pytest.mark.skipif(not hasattr(os, "fork"), reason="POSIX fork")
def test_the_binned_figure_drawn_in_a_child_is_the_one_drawn_here(diag, tmp_path, monkeypatch):  # noqa: F811
    forks = []
    real_fork = os.fork

    def counting_fork():
        pid = real_fork()
        if pid:
            forks.append(pid)
        return pid

    monkeypatch.setattr(os, "fork", counting_fork)
    files = write_report(diag, tmp_path / "forked", units={"m.y": "m"})
    assert len(forks) == 1 and files["bins.png"] == tmp_path / "forked" / "bins.png"
    monkeypatch.setattr(report_module, "_plot_beside", lambda *a: None)
    write_report(diag, tmp_path / "here", units={"m.y": "m"})
    assert len(forks) == 1
    for name in ("bins.png", "residuals.png", "diagnosis.json", "diagnosis.md"):
        assert (tmp_path / "forked" / name).read_bytes() == (tmp_path / "here" / name).read_bytes(), name


@pytest.mark.skipif(not hasattr(os, "fork"), reason="POSIX fork")
def test_a_failed_child_figure_raises_its_error_here(diag, tmp_path, monkeypatch):  # noqa: F811
    def broken(d, path, units):
        raise ValueError(f"no bins in {os.getpid()}")

    monkeypatch.setattr(report_module, "plot_bins", broken)
    with pytest.raises(ValueError, match=f"no bins in {os.getpid()}$"):
        write_report(diag, tmp_path, units={"m.y": "m"})
    assert (tmp_path / "diagnosis.md").exists() and not (tmp_path / "bins.png").exists()
