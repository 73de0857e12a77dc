"""Design studies on Dask: ``modelgen sweep`` (cases, table, resume, failures, keys), the heat
map and ``modelgen map``.

The cases are ADAM's experiment y shortened to 0.2 s (the ``duration`` key), so that a 64-case
sweep takes seconds on a 2-worker cluster. One cluster serves the module (reached through its
address, the ``--scheduler`` path); the map test starts its own local cluster (the default
path). Each case's row is checked against a run built by hand with the simulator (not through
the sweep's overrides), and the settled contact force against the wall's penalty law.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest
from helpers import ADAM, cli_error, copy_of_the_package

from modelgen.study.keys import SweepError, case_inputs, load_setup, parse_grid
from modelgen.study.store import MAX_CASE_BYTES, decode, encode
from modelgen.study.sweep import CASES_FOLDER, sweep
from modelgen.study.table import read_table

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

WALL_OFFSET = 0.375  # ADAM's task: y - 0.375
STATUSES = {"stable", "not settled", "diverged", "contact lost", "large deflection",
            "integrator failure", "failed"}
GRID_64 = ["duration=0.2", "K_fp=0.2,0.4,2,50", "mu=0,0.1,0.2,0.4",
           "stiffness=5000,10000,20000,40000"]


@pytest.fixture(scope="module")
def cluster():
    """A 2-worker local Dask cluster for the module (workers inherit the test cache)."""
    import logging

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR) as c, \
            Client(c) as client:
        yield c.scheduler_address, client


@pytest.fixture(scope="module")
def sweep64(cluster, tmp_path_factory):
    """The 64-case sweep (4 x 4 x 4 over K_fp, mu, wall stiffness), once for the module."""
    out = tmp_path_factory.mktemp("sweep64")
    result = sweep(ADAM, "y", grid=[parse_grid(g) for g in GRID_64], out=out,
                   scheduler=cluster[0], progress=lambda _: None)
    return out, result


def _direct_row(pipe, params):
    """The case run by hand: experiment y of the file with the wall and duration replaced on
    the dataclasses, the reference controller with K_fp overridden."""
    from modelgen.control import ReferenceController
    from modelgen.sim.experiment_file import load_experiments
    from modelgen.sim.experiments import run_experiment
    from modelgen.sim.merit import figures_of_merit

    exp = load_experiments(ADAM.with_name("adam-experiments.yaml"),
                           constraint=pipe.constraint)["y"]
    assert params["duration"] == 0.2
    exp = dataclasses.replace(
        exp, duration=params["duration"],
        wall=dataclasses.replace(exp.wall, friction=params["mu"],
                                 stiffness=params["stiffness"]),
        gains=(*exp.gains, ("K_fp", params["K_fp"])))
    result = run_experiment(pipe.model, ReferenceController(
        pipe.law.with_overrides(exp.gain_overrides)), exp)
    windows = ((0.0, 0.0333), (0.0333, 0.0667), (0.133, 0.2))  # the paper's, scaled to 0.2 s
    return figures_of_merit(result, windows=windows, settled_window=windows[-1]).as_dict()


@pytest.mark.slow
def test_sweep_of_64_cases_on_two_workers(sweep64, cluster, adam_pipeline):
    out, result = sweep64
    assert result.ran == 64 and result.reused == 0 and len(result.rows) == 64
    table = read_table(out)
    assert [r["case"] for r in table] == list(range(64))
    combos = {(r["K_fp"], r["mu"], r["stiffness"]) for r in table}
    assert len(combos) == 64 and {r["duration"] for r in table} == {0.2}
    assert {r["status"] for r in table} <= STATUSES
    assert all(r["stable"] == (r["status"] == "stable") for r in table)
    # K_fp = 50 drives the force loop unstable (it bounces off the wall); the paper's gain
    # does not.
    assert all(r["status"] in ("diverged", "contact lost") for r in table if r["K_fp"] == 50)
    assert all(r["stable"] for r in table if r["K_fp"] == 0.4 and r["mu"] == 0.2)
    # The CSV holds the same table.
    lines = (out / "results.csv").read_text().splitlines()
    assert len(lines) == 65 and lines[0].startswith("case,duration,K_fp,mu,stiffness,status")
    # The wall is a penalty spring: at rest in contact, f_n = k (y - offset).
    for r in table:
        if r["stable"]:
            penetration = r["y_settled"] - WALL_OFFSET
            assert r["f_n_settled"] == pytest.approx(r["stiffness"] * penetration, rel=1e-6)
    # Two cases against runs built by hand.
    for r in (table[5], table[37]):
        params = {k: r[k] for k in ("duration", "K_fp", "mu", "stiffness")}
        direct = _direct_row(adam_pipeline, params)
        assert len(direct) > 20
        for name, value in direct.items():
            assert r[name] == pytest.approx(value, rel=1e-9, abs=1e-15), name
    # One arm for every case: each worker derived it at most once.
    from modelgen.study.cases import worker_derivations

    counts = cluster[1].run(worker_derivations)
    assert len(counts) == 2 and all(c <= 1 for c in counts.values())


@pytest.mark.slow
def test_a_killed_sweep_resumes_with_the_missing_cases(cluster, tmp_path):
    grid = [parse_grid(g) for g in ("duration=0.1", "K_fp=0.2,0.3,0.4,0.5", "mu=0.1,0.2")]
    first = sweep(ADAM, "y", grid=grid, out=tmp_path, scheduler=cluster[0], limit=3,
                  progress=lambda _: None)
    assert first.ran == 3 and len(first.rows) == 3 and not first.complete
    assert len(list((tmp_path / CASES_FOLDER).glob("[0-9a-f]*.json"))) == 3
    second = sweep(ADAM, "y", grid=grid, out=tmp_path, scheduler=cluster[0],
                   progress=lambda _: None)
    assert (second.ran, second.reused, len(second.rows)) == (5, 3, 8)
    assert all(list(r)[:5] == ["case", "duration", "K_fp", "mu", "status"] for r in second.rows)
    assert second.rows == read_table(tmp_path)
    done = {r["hash"]: r for r in second.rows}
    # Deleting results runs exactly those cases again, with the same figures.
    files = sorted((tmp_path / CASES_FOLDER).glob("[0-9a-f]*.json"))
    for f in files[:2]:
        f.unlink()
    third = sweep(ADAM, "y", grid=grid, out=tmp_path, scheduler=cluster[0],
                  progress=lambda _: None)
    assert (third.ran, third.reused) == (2, 6)
    for r in third.rows:
        assert r["f_n_settled"] == pytest.approx(done[r["hash"]]["f_n_settled"], rel=1e-12)
    # A case file edited since it was written is not trusted, and not overwritten unless
    # --force.
    files[3].write_text(files[3].read_text().replace('"stable": true', '"stable": false'))
    with pytest.raises(Exception, match="did not generate"):
        sweep(ADAM, "y", grid=grid, out=tmp_path, scheduler=cluster[0],
              progress=lambda _: None)
    fourth = sweep(ADAM, "y", grid=grid, out=tmp_path, scheduler=cluster[0], force=True,
                   progress=lambda _: None)
    assert (fourth.ran, fourth.reused) == (1, 7)


def test_a_failing_case_is_a_row(cluster, tmp_path):
    grid = [parse_grid(g) for g in ("duration=0.1", "link5.tip_mass=0,0.5")]
    result = sweep(ADAM, "y", grid=grid, out=tmp_path, scheduler=cluster[0],
                   progress=lambda _: None)
    by_mass = {r["link5.tip_mass"]: r for r in read_table(tmp_path)}
    failed = by_mass[0.0]
    assert failed["status"] == "failed" and not failed["stable"]
    assert "SingularMassMatrixError" in failed["reason"] and "dy5" in failed["reason"]
    assert failed["f_n_settled"] is None
    assert by_mass[0.5]["status"] in STATUSES - {"failed"}
    assert result.ran == 2


def test_a_task_that_raises_is_reported(cluster):
    from modelgen.study.cluster import run_tasks

    results, errors = {}, {}
    n = run_tasks(cluster[1], math.sqrt, [4.0, -1.0], keys=["sqrt-a", "sqrt-b"],
                  on_result=results.__setitem__, on_error=errors.__setitem__)
    assert n == 2 and results == {0: 2.0} and isinstance(errors[1], ValueError)


@pytest.mark.slow
@pytest.mark.parametrize("argv, message", [
    (["--grid", "K_vv=1,2"], "unknown sweep key 'K_vv' (did you mean K_v?)"),
    (["--grid", "mu=0.1,x"], "--grid mu=0.1,x: 'x' is not a number"),
    (["--grid", "mu=nan"], "not a number"),
    (["--grid", "mu=-0.1"], "case mu=-0.1: the sweep's experiment: experiments.y.wall.friction"),
    (["--grid", "stiffness=1e12"], "experiments.y.wall.stiffness: 1e+12 is out of range"),
    (["--grid", "period=0.007"], "experiments.y.duration: must be a whole number of periods"),
    (["--grid", "Lambda.theta9=3"], "'theta9' is not a joint of adam"),
    (["--grid", "Lambda.theta1=-3"], "case Lambda.theta1=-3: "),
    (["--grid", "link3.tip_mass=-1"], "chain[3].tip_mass"),
    (["--grid", "link3.tipmass=1"], "did you mean 'tip_mass'"),
    (["--grid", "K_v=0:10:0"], "N must be from 1 to 1000"),
    (["--grid", "K_v=1,1"], "a value is given twice"),
    (["--grid", "K_v=1", "--grid", "K_v=2"], "the key K_v is swept twice"),
    (["--random", "K_v=0..10"], "--random needs --samples N"),
    (["--random", "K_v=5..1", "--samples", "3"], "HI must be above LO"),
    (["--grid", "K_v=0:1e6:1000", "--grid", "mu=0:1:1000"], "at most 100000"),
    (["--grid", "a b=1"], "is not a key"),
    (["--grid", "K_v=1", "--plot", "K_v,mu,f_n_settled"], "--plot: the y key 'mu' is not swept"),
    (["--grid", "K_v=1,2", "--grid", "mu=0,1", "--grid", "K_fp=1,2", "--plot",
      "K_v,mu,f_n_settled"], "--plot: the sweep varies K_fp too"),
    (["--grid", "K_v=1,2", "--grid", "mu=0,1", "--plot", "K_v,mu,dz5_rms"],
     "--plot: no figure of merit 'dz5_rms' (did you mean 'dz5_rms_"),
])
def test_bad_keys_and_values_are_one_line_errors(capsys, tmp_path, argv, message):
    line = cli_error(capsys, "sweep", ADAM, "--experiment", "y", "--out", tmp_path, *argv)
    assert message in line
    assert not (tmp_path / CASES_FOLDER).exists()


def test_other_one_line_errors(capsys, tmp_path):
    assert "no experiment 'w'" in cli_error(capsys, "sweep", ADAM, "--experiment", "w",
                                            "--grid", "K_v=1", "--out", tmp_path)
    assert "expected tcp://HOST:PORT" in cli_error(
        capsys, "sweep", ADAM, "--experiment", "y", "--grid", "duration=0.1", "--out",
        tmp_path, "--scheduler", "nowhere")
    assert "no sweep table" in cli_error(capsys, "sweep-plot", tmp_path, "--x", "a", "--y",
                                         "b", "--merit", "c")
    assert "expected two joints" in cli_error(capsys, "map", ADAM, "--posture-grid",
                                              "theta2=0:90:19", "--out", tmp_path)
    assert "theta3" in cli_error(capsys, "map", ADAM, "--posture-grid",
                                 "theta2=0:90:3,theta3=0:1:2", "--out", tmp_path)


@pytest.mark.slow
def test_heat_maps(sweep64, capsys, tmp_path):
    out, _ = sweep64
    folder = tmp_path / "plots"
    shutil.copytree(out, folder)
    line = cli_error(capsys, "sweep-plot", folder, "--x", "K_fp", "--y", "mu", "--merit",
                     "f_n_settled")
    assert "vary stiffness too: fix it with --where stiffness=VALUE" in line
    assert "no figure of merit 'f_n'" in cli_error(
        capsys, "sweep-plot", folder, "--x", "K_fp", "--y", "mu", "--merit", "f_n",
        "--where", "stiffness=10000")
    from modelgen.cli import main

    assert main(["sweep-plot", str(folder), "--x", "K_fp", "--y", "mu", "--merit",
                 "f_n_settled", "--where", "stiffness=10000"]) == 0
    png = folder / "f_n_settled-K_fp-mu.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["sweep-plot", str(folder), "--x", "K_fp", "--y", "stiffness", "--merit",
                 "dy5_peak", "--ratio", "mu=0", "--where", "mu=0.4", "-o",
                 str(folder / "ratio.png")]) == 0
    assert (folder / "ratio.png").is_file()
    # The ratio along an axis: each cell over the K_fp = 0.2 cell of its row.
    from modelgen.study.plot import _cells

    rows = [r for r in read_table(folder) if r["stiffness"] == 10000]
    cells = {(c[0], c[1]): c for c in _cells(rows, "K_fp", "mu", "f_n_settled", {},
                                             ("K_fp", 0.2))}
    value = {(r["K_fp"], r["mu"]): r["f_n_settled"] for r in rows}
    assert cells[(0.2, 0.1)][2] == pytest.approx(1.0)
    assert cells[(0.4, 0.1)][2] == pytest.approx(value[(0.2, 0.1)] / value[(0.4, 0.1)])
    assert cells[(50.0, 0.1)][3] in ("diverged", "contact lost")


def test_case_files_are_read_back_as_data_only():
    digest = "ab" * 32
    row = {"hash": digest, "status": "stable", "stable": True, "f_n_settled": 1.5,
           "dz3_t10": math.inf, "missing": math.nan}
    text = encode(digest, {"K_v": 32.0}, row)
    params, back = decode(text, digest)
    assert params == {"K_v": 32.0} and back["dz3_t10"] == math.inf
    assert math.isnan(back["missing"]) and back["stable"] is True
    assert decode(text, "cd" * 32) is None                                  # another case
    assert decode(text.replace("1.5", "NaN"), digest) is None               # a NaN literal
    assert decode(text.replace('"stable": true', '"stable": 1'), digest) is None
    document = json.loads(text)
    document["text"]["reason"] = "x" * 5000
    assert decode(json.dumps(document), digest) is None                     # too long
    document["text"] = {"reason": {"nested": 1}}
    assert decode(json.dumps(document), digest) is None
    assert decode("[" * 100_000, digest) is None
    assert len(text) < MAX_CASE_BYTES


def test_random_cases_are_seeded_and_in_range():
    from modelgen.study.keys import make_cases, parse_random

    grid, random = [parse_grid("K_v=0:32:3")], [parse_random("mu=0.1..0.3")]
    cases = make_cases(grid, random, samples=4, seed=7)
    assert len(cases) == 12 and cases == make_cases(grid, random, samples=4, seed=7)
    assert cases != make_cases(grid, random, samples=4, seed=8)
    assert [c["K_v"] for c in cases] == [0.0] * 4 + [16.0] * 4 + [32.0] * 4
    mu = np.array([c["mu"] for c in cases])
    assert np.all((mu >= 0.1) & (mu <= 0.3)) and len(set(mu)) == 12


def test_case_hash_follows_the_inputs():
    setup = load_setup(ADAM, "z")
    a = case_inputs(setup, {"K_v": 32.0})
    assert a["hash"] == case_inputs(setup, {"K_v": 32.0})["hash"]
    assert a["hash"] != case_inputs(setup, {"K_v": 16.0})["hash"]
    # The key sets what the file would: the experiment's gain, both periods, the servo.
    b = case_inputs(setup, {"period": 0.02, "servo.theta4": 80.0, "link3.EI": 100.0,
                            "theta2": 25.0})
    assert b["experiment"]["period"] == 0.02 and b["controller"] == {"period": 0.02}
    assert b["experiment"]["drive"]["gains"]["theta4"] == 80.0
    assert b["experiment"]["initial"]["joints_deg"]["theta2"] == 25.0
    assert [e for e in b["arm"]["chain"] if e.get("name") == "link3"][0]["EI"] == 100.0
    with pytest.raises(SweepError, match="not a joint"):
        case_inputs(setup, {"servo.theta3": 1.0})


@pytest.mark.slow
def test_map_on_a_small_grid(tmp_path):
    from modelgen.analysis.statics import static_deflection
    from modelgen.pipeline import build_pipeline
    from modelgen.study.posture_map import posture_map

    m = posture_map(ADAM, "theta2=10:70:3,theta4=-90:-30:4", out=tmp_path, workers=1,
                    progress=lambda _: None)
    assert m.frequencies.shape[:2] == (4, 3) and m.jphi.shape == (4, 3, 7)
    assert all((tmp_path / name).is_file() for name in
               ("posture-map.parquet", "posture-map.csv", "frequencies.png", "jphi.png"))
    model = build_pipeline(ADAM).model
    i, j = 2, 1                                   # theta4 = -50, theta2 = 40 [deg]
    theta = np.radians([0.0, m.x[j], m.y[i]])
    q = np.concatenate([theta, static_deflection(model, theta)])
    # Locked frequencies: the deflection block's generalised eigenvalues, solved here.
    M, K = model.mass_matrix(q)[3:, 3:], model.stiffness_matrix()[3:, 3:]
    expected = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real)) / (2 * np.pi)
    assert m.frequencies[i, j] == pytest.approx(expected, rel=1e-9)
    # |j_phi| by central differences of phi(p(q)) = y - 0.375, normalised by kind.
    h = 1e-6
    grad = np.array([(model.end_effector_position(q + h * e)[1]
                      - model.end_effector_position(q - h * e)[1]) / (2 * h)
                     for e in np.eye(7)])
    absj = np.abs(grad)
    norm = np.r_[absj[:3] / absj[:3].max(), absj[3:] / absj[3:].max()]
    assert m.jphi[i, j] == pytest.approx(norm, abs=1e-6)
    assert m.phi[i, j] == pytest.approx(model.end_effector_position(q)[1] - WALL_OFFSET)
    # theta1, dz3 and dz5 take no contact force anywhere on the plane (the free subsystem).
    for k in (0, 4, 6):
        assert np.nanmax(m.jphi[:, :, k]) < 1e-6


def test_dask_and_pyarrow_load_only_when_a_study_runs():
    import subprocess
    import sys

    code = ("import sys, modelgen, modelgen.cli, modelgen.study.sweep, modelgen.study.plot, "
            "modelgen.study.posture_map, modelgen.study.cases\n"
            "modelgen.cli.build_parser()\n"
            "print(sorted(m for m in ('dask', 'distributed', 'pyarrow') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.slow
def test_a_random_sweep_is_drawn_as_points(tmp_path):
    from modelgen.study.plot import heat_map

    rng = np.random.default_rng(3)
    rows = [{"case": i, "K_v": float(k), "mu": float(m), "status": "stable" if m > 0.05
             else "contact lost", "stable": bool(m > 0.05), "dz5_peak": float(1e-3 / (1 + k)),
             "hash": f"{i:064x}"}
            for i, (k, m) in enumerate(zip(rng.uniform(0, 64, 60), rng.uniform(0, 0.4, 60),
                                           strict=True))]
    png = heat_map(rows, "K_v", "mu", "dz5_peak", tmp_path / "points.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(SweepError, match="no figure of merit"):
        heat_map(rows, "K_v", "mu", "dz3_peak", tmp_path / "other.png")


def test_a_changed_simulator_never_reuses_a_stored_row(monkeypatch, tmp_path):
    """The case hash covers the code that computes a row, not only modelgen's version: a
    copy of the package with one byte of the plant, of its integrator's C template, of a
    field module in a subpackage or of the C controller's template changed gives another
    fingerprint each time, and another fingerprint gives every case another hash."""
    from modelgen import cache

    setup = load_setup(ADAM, "z")
    before = case_inputs(setup, {"K_v": 32.0})["hash"]
    copy = copy_of_the_package(tmp_path)
    (integrator,) = (copy / "native").glob("*.c")
    edits = [copy / "sim" / "plant.py", integrator, copy / "model" / "fields" / "strain.py",
             copy / "templates" / "c" / "source.c.jinja"]
    fingerprint = cache.package_fingerprint()
    monkeypatch.setattr(cache, "__file__", str(copy / "cache.py"))
    cache.package_fingerprint.cache_clear()
    try:
        seen = [cache.package_fingerprint()]
        assert seen == [fingerprint]      # the same code, the same print
        for path in edits:
            path.write_bytes(path.read_bytes() + b"\n")
            cache.package_fingerprint.cache_clear()
            seen.append(cache.package_fingerprint())
            assert seen[-1] not in seen[:-1], path.name
        assert case_inputs(setup, {"K_v": 32.0})["hash"] != before
    finally:
        monkeypatch.undo()
        cache.package_fingerprint.cache_clear()
    assert case_inputs(setup, {"K_v": 32.0})["hash"] == before


def test_strict_sweeps_exit_1_on_an_unstable_case(cluster, tmp_path, capsys):
    from modelgen.cli import main

    argv = ["sweep", str(ADAM), "--experiment", "y", "--grid", "duration=0.1", "--grid",
            "K_fp=0.4,50", "--out", str(tmp_path), "--scheduler", cluster[0]]
    assert main(argv + ["--strict"]) == 1
    assert "--strict: 1 of 2 cases are not stable" in capsys.readouterr().err
    assert main(argv) == 0                       # the same table, reused, without --strict


def test_a_case_file_without_its_record_is_run_again(cluster, tmp_path):
    """A sweep killed between writing a case file and recording it resumes without --force;
    a file of anything else there is still refused."""
    from modelgen.output import FILES_MANIFEST

    grid = [parse_grid(g) for g in ("duration=0.1", "K_fp=0.2,0.3")]
    first = sweep(ADAM, "y", grid=grid, out=tmp_path, scheduler=cluster[0],
                  progress=lambda _: None)
    manifest = tmp_path / CASES_FOLDER / FILES_MANIFEST
    document = json.loads(manifest.read_text())
    name = sorted(document["files"])[0]
    del document["files"][name]
    manifest.write_text(json.dumps(document))
    again = sweep(ADAM, "y", grid=grid, out=tmp_path, scheduler=cluster[0],
                  progress=lambda _: None)
    assert (again.ran, again.reused) == (1, 1)
    assert name in json.loads(manifest.read_text())["files"]
    assert again.rows == first.rows or all(
        a["f_n_settled"] == pytest.approx(b["f_n_settled"], rel=1e-12)
        for a, b in zip(again.rows, first.rows, strict=True))
    document = json.loads(manifest.read_text())
    del document["files"][name]
    manifest.write_text(json.dumps(document))
    (tmp_path / CASES_FOLDER / name).write_text("a user's notes\n")
    with pytest.raises(Exception, match="did not generate"):
        sweep(ADAM, "y", grid=grid, out=tmp_path, scheduler=cluster[0],
              progress=lambda _: None)


@pytest.mark.slow
def test_joint_names_are_checked_before_any_case_runs(tmp_path):
    import yaml

    data = yaml.safe_load(ADAM.with_name("adam-experiments.yaml").read_text())
    data["arm"] = str(ADAM)
    data["defaults"]["drive"]["gains"]["theta22"] = data["defaults"]["drive"]["gains"].pop(
        "theta2")
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SweepError, match=r"case K_v=1: .*experiments.y.drive.gains.theta22: "
                                         r"'theta22' is not a joint of the arm \(did you mean "
                                         r"'theta2'\?\)"):
        sweep(ADAM, "y", grid=[parse_grid("K_v=1")], out=tmp_path / "out", experiments=path,
              workers=1, progress=lambda _: None)
    assert not (tmp_path / "out").exists()


def _plant_row(pipe, params, tip_mass):
    """A case of experiment y run by hand on a plant whose hand weighs ``tip_mass`` [kg],
    the controller derived from ADAM as it is, sensing through the map by name."""
    from modelgen.control import ReferenceController
    from modelgen.model.arm import arm_from_dict, load_arm
    from modelgen.model.derive import derive
    from modelgen.model.yamlfile import load_yaml
    from modelgen.sim.experiment_file import load_experiments
    from modelgen.sim.experiments import run_experiment
    from modelgen.sim.merit import figures_of_merit
    from modelgen.sim.plant_model import MappedController, sensor_map

    data = load_yaml(ADAM)
    next(e for e in data["chain"] if e.get("name") == "link5")["tip_mass"] = tip_mass
    model = derive(arm_from_dict(data, source=str(ADAM)))
    exp = load_experiments(ADAM.with_name("adam-experiments.yaml"),
                           constraint=pipe.constraint)["y"]
    exp = dataclasses.replace(exp, duration=params["duration"])
    ctl = MappedController(ReferenceController(pipe.law.with_overrides(exp.gain_overrides)),
                           sensor_map(load_arm(ADAM), model.arm))
    result = run_experiment(model, ctl, exp)
    windows = ((0.0, 0.05), (0.05, 0.1), (0.2, 0.3))  # the paper's, scaled to 0.3 s
    return figures_of_merit(result, windows=windows, settled_window=windows[-1]).as_dict()


def test_plant_keys_change_the_plant_alone(cluster, tmp_path, adam_pipeline):
    """plant.link5.tip_mass: the plant's hand changes (each row as a run built by hand on that
    plant), the controller's model does not (one arm derived for the controller)."""
    grid = ["duration=0.3", "plant.link5.tip_mass=0.5,0.8"]
    said = []
    result = sweep(ADAM, "y", grid=[parse_grid(g) for g in grid], out=tmp_path / "plant",
                   scheduler=cluster[0], progress=said.append)
    assert "1 distinct arm; the plant another model than the controller's" in said[0]
    rows = {r["plant.link5.tip_mass"]: r for r in result.rows}
    for mass in (0.5, 0.8):
        direct = _plant_row(adam_pipeline, {"duration": 0.3}, mass)
        assert rows[mass]["f_n_settled"] == pytest.approx(direct["f_n_settled"], rel=1e-6)
        assert rows[mass]["dy5_rms_0_0.05"] == pytest.approx(direct["dy5_rms_0_0.05"],
                                                             rel=1e-5)
    assert rows[0.8]["f_n_settled"] < 0.95 * rows[0.5]["f_n_settled"]


def test_linear_predictions_in_the_rows(cluster, tmp_path):
    """sweep --linear: each row has the linear verdict and spectral radius of its loop; here
    they agree with the simulation (K_fp = 50 diverges, 0.4 holds); a plant other than the
    controller's model is refused with it."""
    from modelgen.study.plot import disagrees

    result = sweep(ADAM, "y", grid=[parse_grid(g) for g in ("duration=0.1", "K_fp=0.4,50")],
                   out=tmp_path / "lin", scheduler=cluster[0], progress=lambda _: None,
                   linear=True)
    rows = {r["K_fp"]: r for r in result.rows}
    assert rows[0.4]["linear_status"] == "stable" and rows[0.4]["spectral_radius"] < 1
    assert rows[50.0]["linear_status"] == "unstable" and rows[50.0]["spectral_radius"] > 1
    assert not any(disagrees(r) for r in result.rows)
    assert disagrees({"linear_status": "stable", "stable": False})
    assert not disagrees({"linear_status": "failed", "stable": False})
    with pytest.raises(SweepError, match="--linear: the linearized loop's plant"):
        sweep(ADAM, "y", grid=[parse_grid("plant.link5.tip_mass=0.8")],
              out=tmp_path / "no", scheduler=cluster[0], linear=True)


def test_the_heat_map_rings_where_the_prediction_disagrees(tmp_path):
    from modelgen.study.plot import heat_map

    rows = [{"case": i, "K_v": kv, "period": T, "status": "stable" if i != 3 else "diverged",
             "stable": i != 3, "dz5_rms_0.5_1": 1e-4 * (i + 1),
             "linear_status": "stable" if i != 2 else "unstable", "hash": str(i)}
            for i, (kv, T) in enumerate([(0, 0.01), (0, 0.02), (32, 0.01), (32, 0.02)])]
    import matplotlib

    matplotlib.use("Agg")
    path = heat_map(rows, "K_v", "period", "dz5_rms_0.5_1", tmp_path / "map.png")
    assert path.read_bytes()[:4] == b"\x89PNG"
    from modelgen.study.plot import _cells

    cells = _cells(rows, "K_v", "period", "dz5_rms_0.5_1", {}, None)
    assert [c[4] for c in cells] == [False, False, True, True]


def test_cases_run_the_emitted_c_controller(cluster, tmp_path):
    """A sweep runs the emitted C (what ships) and, by option, the reference; the two agree
    (the emitted C equals the reference to rounding) and are different cases."""
    grid = [parse_grid(g) for g in ("duration=0.2", "K_fp=0.4,2")]
    c = sweep(ADAM, "y", grid=grid, out=tmp_path / "c", scheduler=cluster[0],
              progress=lambda _: None)
    ref = sweep(ADAM, "y", grid=grid, out=tmp_path / "ref", scheduler=cluster[0],
                progress=lambda _: None, controller="reference")
    assert {r["controller"] for r in c.rows} == {"c"}
    assert {r["controller"] for r in ref.rows} == {"reference"}
    for a, b in zip(c.rows, ref.rows, strict=True):
        assert a["hash"] != b["hash"]
        assert a["f_n_settled"] == pytest.approx(b["f_n_settled"], rel=1e-9)
        assert a["dy5_rms_0_0.0333"] == pytest.approx(b["dy5_rms_0_0.0333"], rel=1e-7)
    with pytest.raises(SweepError, match="--controller: expected c or reference"):
        sweep(ADAM, "y", grid=grid, out=tmp_path / "x", controller="python")
