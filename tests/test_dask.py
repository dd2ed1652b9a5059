"""The Dask executor of the GA: settings, bit-identical results, lost workers, the fleet.

The tests that need ``distributed`` (the ``[dask]`` extra) skip without it.
They share one LocalCluster of 2 single-threaded worker processes and keep
every GA tiny; together they take well under a minute on 2 cores.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from apm_cli.errors import ApmError, ConfigError, InputError
from apm_cli.ga import GASettings, executors, fit_linear, minimize, quadratic_form
from apm_cli.ga.problems import thrust_like

ROOT = Path(__file__).resolve().parents[1]
TINY = GASettings(variant="paper", population=40, generations=30, runs=3, seed=11, workers=1)


def same(a, b):
    """Bit-identical GA results."""
    assert a.coef.tobytes() == b.coef.tobytes()
    assert a.history.tobytes() == b.history.tobytes()
    assert a.mse == b.mse and a.run_mse == b.run_mse and a.best_run == b.best_run
    assert a.generations_run == b.generations_run


class ExitingObjective:
    """Kills the worker process that evaluates it (only ever called on a worker)."""

    def __call__(self, C):
        os._exit(1)


# --- settings (no dask needed) ---------------------------------------------------------


def test_settings_executor_and_scheduler_keys():
    assert GASettings().executor == "local" and GASettings().scheduler is None
    s = GASettings.from_mapping({"executor": "dask", "scheduler": "tcp://10.0.0.5:8786"}, "p")
    assert (s.executor, s.scheduler) == ("dask", "tcp://10.0.0.5:8786")
    assert GASettings.from_mapping(s.to_dict(), "p") == s


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({"executor": "ray"}, "p.yaml: executor: must be one of local, dask, got 'ray'"),
        ({"executor": 1}, "p.yaml: executor: must be a string, got 1"),
        ({"executor": "dask", "scheduler": 8786},
         "p.yaml: scheduler: must be a Dask scheduler address such as 'tcp://host:8786', "
         "or null, got 8786"),
        ({"executor": "dask", "scheduler": "tcp://a b"},
         "p.yaml: scheduler: must be a Dask scheduler address (no spaces)"),
        ({"scheduler": "tcp://h:8786"},
         "p.yaml: scheduler: needs executor dask (executor is 'local'), got 'tcp://h:8786'"),
    ],
)
def test_settings_errors(mapping, message):
    with pytest.raises(ConfigError) as info:
        GASettings.from_mapping(mapping, where="p.yaml")
    assert len(info.value.problems) == 1
    assert info.value.problems[0].startswith(message)


def test_missing_extra_is_a_clear_input_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    X, y = thrust_like(50)
    with pytest.raises(InputError, match=r"executor dask needs the dask extra: pip install"):
        fit_linear(X, y, -1.0, 1.0, TINY.replace(executor="dask"))


# --- on a LocalCluster ---------------------------------------------------------------


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        with distributed.Client(cluster) as client:
            client.wait_for_workers(2, timeout=60)
            yield cluster, client


@pytest.mark.dask
def test_dask_results_bit_identical_to_local(cluster):
    c, _ = cluster
    X, y = thrust_like(200)
    on_dask = TINY.replace(executor="dask", scheduler=c.scheduler_address)
    calls = []
    for variant in ("paper", "improved"):
        local = fit_linear(X, y, -1.0, 1.0, TINY.replace(variant=variant))
        pool = fit_linear(X, y, -1.0, 1.0, TINY.replace(variant=variant, workers=2))
        dask = fit_linear(X, y, -1.0, 1.0, on_dask.replace(variant=variant),
                          progress=lambda *a: calls.append(a))
        same(local, dask)
        same(local, pool)
        assert dask.settings["executor"] == "dask"
    assert sorted(a[0] for a in calls if a[3]) == [0, 0, 1, 1, 2, 2]
    # minimize sends the (picklable) objective itself.
    objective = quadratic_form(X, y)
    same(minimize(objective, -np.ones(6), np.ones(6), TINY),
         minimize(objective, -np.ones(6), np.ones(6), on_dask))


@pytest.mark.dask
def test_lost_worker_mid_fit_same_result(cluster):
    c, client = cluster
    X, y = thrust_like(200)
    s = GASettings(variant="paper", population=4000, generations=3000, runs=3, seed=5, workers=1)
    reference = fit_linear(X, y, -1.0, 1.0, s)
    before = set(client.scheduler_info()["workers"])
    box = {}

    def fit():
        try:
            box["result"] = fit_linear(
                X, y, -1.0, 1.0, s.replace(executor="dask", scheduler=c.scheduler_address))
        except BaseException as exc:  # handed to the test thread
            box["error"] = exc

    thread = threading.Thread(target=fit)
    thread.start()

    def busy():
        return {w: [k for k in keys if str(k).startswith("apm-ga-run")]
                for w, keys in client.processing().items()}

    victim = None
    deadline = time.monotonic() + 30
    while victim is None and time.monotonic() < deadline:
        victim = next((w for w, keys in busy().items() if keys), None)
        time.sleep(0.05)
    assert victim is not None, "no GA task started within 30 s"
    time.sleep(0.3)  # well inside a run of ~1-3 s (1,000 generations raced it with numba)
    assert busy().get(victim), "the run finished before the kill; make the runs longer"
    with contextlib.suppress(Exception):  # the worker dies before it can answer
        client.run(os._exit, 1, workers=[victim])
    thread.join(120)
    assert not thread.is_alive()
    assert "error" not in box, box.get("error")
    same(reference, box["result"])
    client.wait_for_workers(2, timeout=60)  # the nanny restarted the worker
    assert victim in before and victim not in set(client.scheduler_info()["workers"])


@pytest.mark.dask
def test_runs_lost_for_good_fail_loudly(cluster, monkeypatch):
    c, client = cluster
    monkeypatch.setattr(c.scheduler, "allowed_failures", 0)  # first death -> KilledWorker
    s = TINY.replace(runs=2, executor="dask", scheduler=c.scheduler_address)
    with pytest.raises(ApmError, match=r"executor dask: 2 of 2 GA runs lost \(run 0: "
                                       r"KilledWorker.*no best-of is taken over the rest"):
        minimize(ExitingObjective(), -np.ones(2), np.ones(2), s)
    client.wait_for_workers(2, timeout=60)


@pytest.mark.dask
def test_unreachable_scheduler(monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1)
    X, y = thrust_like(50)
    s = TINY.replace(executor="dask", scheduler="tcp://127.0.0.1:9")
    with pytest.raises(ApmError, match=r"cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'"):
        fit_linear(X, y, -1.0, 1.0, s)


# --- fleet ---------------------------------------------------------------------------


@pytest.mark.dask
def test_fleet_shares_one_local_cluster(tmp_path, monkeypatch, capsys):
    pytest.importorskip("distributed")
    from apm_cli import fleet, stages

    connects = []
    real_connect = executors._connect

    def counting_connect(scheduler, workers):
        connects.append((scheduler, workers))
        return real_connect(scheduler, workers)

    monkeypatch.setattr(executors, "_connect", counting_connect)
    X, y = thrust_like(100)
    calls = []

    def ga_stage(name):
        def stage(case, out, settings, progress=None):
            tiny = settings.replace(population=30, generations=20, runs=2)
            r = fit_linear(X, y, -1.0, 1.0, tiny, progress)
            calls.append((name, case.method, out, settings.executor, r.coef.tobytes()))
            return {"stage": name}
        return stage

    def plain_stage(name):
        def stage(case, out, allow_dropped=False):
            calls.append((name, case.method, out, None, None))
            return {"stage": name}
        return stage

    for name in ("fit_thrust", "fit_altitude", "fit_velocity", "fit_drag", "fit_fuel",
                 "predict_descent"):
        monkeypatch.setattr(stages, name, ga_stage(name))
    for name in ("derive_drag", "predict_climb"):
        monkeypatch.setattr(stages, name, plain_stage(name))

    config = ROOT / "configs" / "b737-400.yaml"
    out = fleet.run_fleet([config], tmp_path, executor="dask", workers=2)
    assert connects == [(None, 2)]  # one cluster for every fit of the fleet
    assert [(r["case"], r["method"]) for r in out] == [("b737-400", "improved"),
                                                       ("b737-400", "paper")]
    names = [c[0] for c in calls]
    order = ["fit_thrust", "fit_altitude", "fit_velocity", "derive_drag", "fit_drag",
             "fit_fuel", "predict_climb", "predict_descent"]
    assert names == order * 2
    assert {c[2] for c in calls[:8]} == {tmp_path / "b737-400"}
    assert {c[2] for c in calls[8:]} == {tmp_path / "b737-400" / "paper"}
    assert [c[1] for c in calls] == ["improved"] * 8 + ["paper"] * 8
    assert {c[3] for c in calls if c[3]} == {"dask"}

    # The same fleet on the local executor gives the same coefficients.
    dask_coefs = [c[4] for c in calls]
    calls.clear()
    assert fleet.main([str(config), "--out", str(tmp_path / "local"), "--quiet"]) == 0
    assert [c[4] for c in calls] == dask_coefs
    assert "b737-400 (paper): 8 stages" in capsys.readouterr().out

    # --scheduler implies dask, as in apm; contradicting it with --executor local is bad input.
    assert fleet.main([str(config), "--executor", "local", "--scheduler", "tcp://h:8786",
                       "--quiet"]) == 2
    assert "scheduler: needs executor dask" in capsys.readouterr().err
