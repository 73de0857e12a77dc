"""One verdict for every run: the classifier on signals with known answers, on the paper's
three experiments, and in ``simulate`` (summary line, report, plot title, ``--strict``)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import yaml
from helpers import ADAM, ROOT, cli_error

from modelgen.cli import main
from modelgen.errors import SimulationError
from modelgen.model.catalogue import adam
from modelgen.sim.merit import figures_of_merit
from modelgen.sim.simulate import SimulationResult
from modelgen.sim.verdict import (
    CONTACT_LOST,
    DIVERGED,
    LARGE_DEFLECTION,
    NOT_SETTLED,
    STABLE,
    classify,
    deflection_bounds,
)

JOINTS = ("theta1", "theta2", "theta4")
DEFLECTIONS = ("dy3", "dz3", "dy5", "dz5")
T = np.round(np.arange(0.0, 3.0 + 1e-9, 1e-3), 12)


def _run(defl=None, f_n=None, f_d=10.0):
    n = len(T)
    q = np.zeros((n, 7))
    for name, x in (defl or {}).items():
        q[:, 3 + DEFLECTIONS.index(name)] = x
    return SimulationResult(
        t=T, q=q, qd=np.zeros((n, 7)), f_n=np.full(n, 5.0) if f_n is None else f_n,
        p=np.zeros((n, 3)), theta_dot_com=np.zeros((n, 3)), p_d=np.zeros((n, 3)),
        f_d=np.full(n, f_d), coordinates=JOINTS + DEFLECTIONS, joint_names=JOINTS,
        deflection_names=DEFLECTIONS, period=1e-3)


def _verdict(result, bounds=None):
    return classify(result, figures_of_merit(result), bounds=bounds)


def test_a_decaying_run_is_stable_and_a_ringing_one_not_settled():
    decaying = 1e-3 * np.exp(-4 * T) * np.sin(60 * T)
    assert _verdict(_run({"dz5": decaying})).status == STABLE
    ringing = 1e-3 * (0.3 + 0.7 * np.exp(-T)) * np.sin(60 * T)
    verdict = _verdict(_run({"dz5": ringing}))
    assert verdict.status == NOT_SETTLED and "dz5 still moves at the end" in verdict.reason


def test_a_growing_or_non_finite_run_diverges():
    growing = 1e-4 * np.exp(T) * np.sin(60 * T)
    verdict = _verdict(_run({"dz3": growing}))
    assert verdict.status == DIVERGED and verdict.reason.startswith("dz3 grows")
    broken = np.where(T < 1.2, 0.0, np.nan)
    verdict = _verdict(_run({"dy5": broken}))
    assert verdict.status == DIVERGED and verdict.reason == "dy5 not finite from t = 1.200 s"


def test_contact_lost_says_when_and_for_how_long():
    f_n = np.where((T > 0.5 - 1e-9) & (T < 0.7 - 1e-9), 0.0, 5.0)
    verdict = _verdict(_run(f_n=f_n))
    assert verdict.status == CONTACT_LOST
    assert verdict.contact_lost_at == pytest.approx(0.5)
    assert verdict.contact_lost_seconds == pytest.approx(0.2, abs=2e-3)
    assert "off the wall from t = 0.500 s, 0.2 s in all" in verdict.reason
    # a run that never pushes although a force is asked for has lost contact; one that asks
    # for none is judged on its motion alone
    assert _verdict(_run(f_n=np.zeros(len(T)))).status == CONTACT_LOST
    assert _verdict(_run(f_n=np.zeros(len(T)), f_d=0.0)).status == STABLE


def test_a_deflection_beyond_the_small_deflection_range_is_named():
    """The first tuning: a 0.5 m link bent by 680 mm, contact lost too."""
    bounds = deflection_bounds(adam())
    assert bounds["dz5"].limit == pytest.approx(0.1 * 0.394)
    bent = 0.68 * (1 - np.exp(-5 * T))
    verdict = _verdict(_run({"dz5": bent}), bounds)
    assert verdict.status == LARGE_DEFLECTION
    assert "dz5 reaches 680 mm" in verdict.reason and "link5's elastic length 0.394 m" \
        in verdict.reason
    lost = _verdict(_run({"dz5": bent}, f_n=np.where(T < 1.0, 5.0, 0.0)), bounds)
    assert lost.status == CONTACT_LOST and "dz5 reaches 680 mm" in lost.reason


def test_the_papers_three_experiments_are_stable(adam_pipeline):
    """--strict passes on them: the classifier over the paper's full runs."""
    from modelgen.sim.controllers import load_emitted_python, set_parameters
    from modelgen.sim.experiment_file import load_experiments
    from modelgen.sim.experiments import run_experiment

    experiments = load_experiments(ROOT / "arms" / "adam-experiments.yaml")
    bounds = deflection_bounds(adam_pipeline.arm)
    for name, exp in experiments.items():
        ctl = load_emitted_python(ROOT / "generated" / "adam" / "python"
                                  / "adam_controller.py").Controller()
        set_parameters(ctl.state.params, exp.gain_overrides)
        result = run_experiment(adam_pipeline.model, ctl, exp)
        verdict = classify(result, figures_of_merit(result, **exp.merit_arguments()),
                           bounds=bounds)
        assert verdict.status == STABLE, (name, verdict.reason)


def _experiments_file(tmp_path):
    data = yaml.safe_load((ROOT / "arms" / "adam-experiments.yaml").read_text())
    data["arm"] = str(ADAM)
    data.pop("compare")
    y = data["experiments"]["y"]
    data["experiments"] = {
        "ramp": {**y, "duration": 4.0, "output_substeps": 1,
                 "reference": {"force": {"initial": 0.0, "changes": [
                     {"time": 0.0, "value": 5.0}, {"time": 0.5, "value": 10.0, "ramp": 3.5}]}}},
        "bad": {**y, "duration": 0.3, "controller": {"K_v": 0.0, "K_fp": 50.0}}}
    path = tmp_path / "mine-experiments.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


@pytest.mark.slow
def test_simulate_leads_with_the_verdict_and_strict_exits_1(capsys, tmp_path, monkeypatch):
    import modelgen.sim.report as report

    titles = {}
    title = report.plot_title

    def recorded(name, *args, **kwargs):
        titles[name] = title(name, *args, **kwargs)
        return titles[name]

    monkeypatch.setattr(report, "plot_title", recorded)
    path, out = _experiments_file(tmp_path), tmp_path / "out"
    code = main(["simulate", str(ADAM), "--experiment", "ramp", "--experiment", "bad",
                 "--experiments", str(path), "--out", str(out), "--controller", "reference",
                 "--strict"])
    captured = capsys.readouterr()
    assert code == 1 and "--strict: bad is not stable" in captured.err
    line = next(x for x in captured.out.splitlines() if x.startswith("bad: "))
    status = line.split(":")[1].strip()
    assert status in (CONTACT_LOST, DIVERGED), line
    rows = [x for x in captured.out.splitlines() if " bad " in x and "%" in x]
    assert len(rows) == 1 and rows[0].startswith(status + " ")   # the verdict leads the row
    text = (out / "report.md").read_text()
    assert f"| bad | **{status}** |" in text and f"- bad: {status}: " in text
    assert titles["bad"].startswith(f"NOT STABLE: {status}: ")
    # The settled force of the 4 s ramp: the mean of its CSV's last second (3-4 s).
    with (out / "ramp.csv").open() as fh:
        rows = np.array(list(csv.reader(fh))[1:], dtype=float)
    t, f_n = rows[:, 0], rows[:, 1]
    last = t >= 3.0 - 1e-9
    expected = np.trapezoid(f_n[last], t[last]) / 1.0
    row = next(x for x in text.splitlines() if x.startswith("| ramp | **"))
    assert row.split("|")[3].strip() == "3-4"
    assert float(row.split("|")[4]) == pytest.approx(expected, rel=2e-3)
    early = (t >= 2.0 - 1e-9) & (t <= 3.0 + 1e-9)
    assert np.trapezoid(f_n[early], t[early]) < 0.97 * expected   # not the 2-3 s mean
    # without --strict the same run exits 0
    assert main(["simulate", str(ADAM), "--experiment", "bad", "--experiments", str(path),
                 "--out", str(out), "--controller", "reference"]) == 0


def test_an_integrator_failure_is_one_line(capsys, tmp_path, monkeypatch):
    from modelgen.sim import plant

    def fail(self, q, qd, u):
        raise RuntimeError("the integrator failed: a state or its derivative is not finite")

    monkeypatch.setattr(plant.Plant, "advance", fail)
    path = _experiments_file(tmp_path)
    line = cli_error(capsys, "simulate", ADAM, "--experiment", "bad", "--experiments", path,
                     "--out", tmp_path / "out", "--controller", "reference")
    assert "simulation of adam failed in the sample at t = 0.0000 s: the integrator failed" \
        in line and "verdict: integrator failure" in line
    assert issubclass(SimulationError, RuntimeError)


def test_the_k_fi_paragraph_only_for_runs_without_a_force_integral(adam_pipeline):
    from modelgen.sim.reproduce_report import report_notes
    from modelgen.sim.settled_force import SettledForce

    settled = {"y": SettledForce(10.0, 10.0, "f_d (the force integral K_fi removes the error)"),
               "z": SettledForce(1.8, 1.8, "static equilibrium with tau = Lambda ...")}
    both = report_notes(adam_pipeline, ("y", "z"), {}, settled, None, "python", {}, [])
    assert "In z the law runs with a velocity servo" in both and "In y" not in both
    only_y = report_notes(adam_pipeline, ("y",), {}, settled, None, "python", {}, [])
    assert "K_fi = 0" not in only_y and "Set `K_fi`" not in only_y


def test_sweep_plot_scales_colours_by_the_stable_cells(tmp_path, monkeypatch):
    import modelgen.figures as figures
    from modelgen.study.plot import heat_map

    drawn = {}

    def keep(path, fig, **kwargs):
        drawn["fig"] = fig
        return path

    monkeypatch.setattr(figures, "write_plot", keep)
    rows = [{"case": i, "K_v": float(k), "mu": float(m), "status": status,
             "stable": status == "stable", "f_n_settled": value, "hash": f"{i:064x}"}
            for i, (k, m, status, value) in enumerate([
                (0, 0, "stable", 1.0), (1, 0, "stable", 2.0), (0, 1, "stable", 3.0),
                (1, 1, "diverged", 1e9)])]
    heat_map(rows, "K_v", "mu", "f_n_settled", tmp_path / "map.png")
    fig = drawn["fig"]
    image = fig.axes[0].images[0]
    assert image.norm.vmax == pytest.approx(3.0) and image.norm.vmin == pytest.approx(1.0)
    assert fig.axes[1].get_ylabel() == "f_n_settled [N]"
    title = fig.axes[0].get_title()
    assert all(len(line) <= 80 for line in title.splitlines()) and "D diverged" in title
