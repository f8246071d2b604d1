"""The identification front door: one registry, one result type, build/solve/diagnose as steps,
budget stops reported as not converged (library and command line)."""

import dataclasses
import json

import numpy as np
import pytest

from ofpcomp.cli._app import main
from ofpcomp.identify import (METHODS, AccuracyFloor, FitStatistics, NoiseEstimate, SolverResult,
    build, diagnose, identify, solve)
from ofpcomp.measurements import paper_truth, simulate

#: small budgets: every method runs a few iterations (the figures are in benchmarks/identify.py)
SMALL = {"lm": {"max_iter": 30}, "de": {"maxiter": 5, "popsize": 10},
         "lmde": {"maxiter": 5, "popsize": 10, "patience": None}, "sa": {"maxfun": 60}}


@pytest.fixture(scope="module")
def data(robot):
    rng = np.random.default_rng(5)
    g = paper_truth()
    return simulate(robot, g, 30, rng, noise_mm=0.01), simulate(robot, g, 20, rng)


@pytest.fixture(scope="module")
def formulation(robot, data):
    return build(data[0], robot, validation=data[1])


def test_registry_has_one_signature_and_one_result_type(formulation):
    assert set(METHODS) == {"lm", "de", "lmde", "sa"}
    fields = {f.name for f in dataclasses.fields(SolverResult)}
    for name, method in METHODS.items():
        assert method.budget in method.options
        res = solve(formulation, name, options=SMALL[name], seed=3)
        assert type(res) is SolverResult, name
        assert {f.name for f in dataclasses.fields(res)} == fields
        assert res.x.shape == (formulation.problem.n,) and res.free.dtype == bool
        assert res.status in ("converged", "stalled", "budget", "stopped")
        assert res.success == (res.status in ("converged", "stalled"))
        assert res.nfev > 0 and res.history.nfev >= res.nfev > 0 and res.message
        # the solver's own result is kept (SA's exact budget is an exception inside scipy's
        # dual_annealing, which then returns nothing)
        assert (res.raw is None) == (name == "sa"), name
        p = formulation.problem
        cost = p.cost_batch(res.x[None])[0][0]
        if name in ("lm", "lmde"):  # these start from the start (DE/SA: a random box population)
            assert cost < p.cost_batch(p.x0[None])[0][0], name
        assert np.isfinite(cost)


@pytest.mark.parametrize("method,options,budget", [
    ("lm", {"max_iter": 2}, "2 evaluations"),
    ("de", {"maxiter": 3, "popsize": 8}, "3 generations"),
    ("lmde", {"maxiter": 3, "popsize": 8, "patience": None}, "3 generations"),
    ("sa", {"maxfun": 40}, "40 evaluations"),
])
def test_budget_stop_is_not_a_success(formulation, method, options, budget):
    res = solve(formulation, method, options=options, seed=1)
    assert res.status == "budget" and res.success is False
    assert res.budget == budget


def test_callback_stop_is_not_a_success(formulation):
    res = solve(formulation, "lm", callback=lambda info: info.iteration >= 2)
    assert res.status == "stopped" and not res.success and res.budget == ""


def test_identify_is_build_solve_diagnose(robot, data, formulation):
    """The front door composes the three steps; the typed figures are the file's blocks."""
    res = identify(data[0], robot, method="lm", validation=data[1])
    sol = solve(formulation, "lm")
    diag = diagnose(formulation, sol, "lm")
    np.testing.assert_array_equal(res.x, sol.x)
    assert res.solution.status == sol.status == res.status == "converged" and res.success
    assert isinstance(diag.fit, FitStatistics) and isinstance(diag.noise, NoiseEstimate)
    assert isinstance(diag.floor, AccuracyFloor)
    assert res.noise == diag.noise.to_dict() and res.floor == diag.floor.to_dict()
    assert res.validation == diag.validation.to_dict()
    assert {k: v for k, v in res.fit.items() if k not in ("status", "message", "evaluations")} \
        == diag.fit.to_dict()
    np.testing.assert_array_equal(res.std, diag.std)
    # the calibration package wrote the file's provenance, not the solver
    doc = res.calibration.to_dict()
    assert doc["schema"] == "ofpcomp.calibration/1"
    assert doc["input"]["sha256"] == data[0].sha256 and "ofpcomp_version" in doc
    assert doc["fit"]["status"] == "converged" and doc["fit"]["evaluations"] == res.nfev
    assert list(doc)[:10] == ["schema", "robot", "deviations", "measurement_frame",
                              "measurement_target", "method", "fit", "validation",
                              "identifiability", "covariance"]


def test_calibrate_says_a_budget_stop_did_not_converge(tmp_path, capsys):
    d = tmp_path / "sim"
    with pytest.raises(SystemExit) as ei:
        main(["simulate", str(d), "--seed", "4", "--noise-mm", "0.02"])
    assert ei.value.code == 0
    capsys.readouterr()
    out = tmp_path / "cal.json"
    with pytest.raises(SystemExit) as ei:
        main(["calibrate", str(d / "measurements_cal.csv"), "-o", str(out), "--method", "lm",
              "--max-iter", "2", "--model", "geometric", "-q"])
    text = capsys.readouterr().out
    assert ei.value.code == 0  # not an input error: the best parameters found are written
    last = text.strip().splitlines()[-1]
    assert last.startswith("did not converge: budget of 2 evaluations used"), text
    assert json.loads(out.read_text())["fit"]["status"] == "budget"
    with pytest.raises(SystemExit) as ei:
        main(["calibrate", str(d / "measurements_cal.csv"), "-o", str(out), "--method", "lm",
              "--model", "geometric", "-q"])
    assert ei.value.code == 0 and "did not converge" not in capsys.readouterr().out
