"""``modelgen fit`` on modal data: the eigenvector sensitivities against finite differences of
the eigenvalues, the identification of known parameters from data made by another model
(a finer beam discretisation with other values, noise added), the refusal of keys the data
cannot separate, the data file's validation and the fitted arm file's text."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from modelgen.model.catalogue import ARMS_DIR
from modelgen.model.yamlfile import load_yaml
from modelgen.study.fit import fit
from modelgen.study.fit_data import FitDataError, read_modal_csv
from modelgen.study.fit_keys import FitError, resolve_keys
from modelgen.study.fit_modal import Group, arm_of, group_states, sensitivities
from modelgen.study.fit_yaml import rewrite

PLANAR2 = Path(ARMS_DIR) / "planar2.yaml"


def _planar2(**links: dict) -> dict:
    data = load_yaml(PLANAR2)
    for element in data["chain"]:
        element.update(links.get(element.get("name"), {}))
    return data


def _beam_planar2(elements: int) -> dict:
    """planar2 in the beam field, steel rods with mass, damped (structure as ADAM's links)."""
    data = load_yaml(PLANAR2)
    data["field"] = "beam"
    for element in data["chain"]:
        if element.get("type") == "elastic_link":
            for key in ("bending", "deflections"):
                element.pop(key)
            element.update(GJ=0.78 * element["EI"], density=7850.0, diameter=0.011,
                           elements=elements, damping_ratio=0.01)
    return data


def _modes_csv(path: Path, data: dict, postures: list[tuple[float, float]], n_modes: int,
               *, noise_f: float = 0.0, noise_zeta: float = 0.0, seed: int = 0,
               servo: bool = False) -> Path:
    """A modal data file of the arm ``data`` (theta1, theta2 [deg]) with relative noise."""
    arm = arm_of(data, (), (), "truth", None)
    groups = [Group((math.radians(a), math.radians(b)), servo) for a, b in postures]
    rng = np.random.default_rng(seed)
    rows = ["theta1 [deg],theta2 [deg],mode,f [Hz],zeta,condition"]
    for (a, b), state in zip(postures, group_states(arm, groups), strict=True):
        for r in range(n_modes):
            f = state.modes.frequencies_hz[r] * (1 + noise_f * rng.standard_normal())
            zeta = state.modes.damping_ratios[r] * (1 + noise_zeta * rng.standard_normal())
            shown = f"{zeta:.6g}" if zeta > 0 else ""   # undamped: not measured
            rows.append(f"{a},{b},{r + 1},{f:.6f},{shown},{'servo' if servo else 'locked'}")
    path.write_text("\n".join(rows) + "\n")
    return path


# ---- sensitivities -------------------------------------------------------------------------


@pytest.mark.parametrize("servo", [False, True])
def test_eigenvector_sensitivities_match_finite_differences_of_the_modes(servo):
    """ds = -x^T (s^2 dM + s dD + dK) x / x^T (2 s M + D) x against central differences of the
    frequencies and damping ratios re-solved at p +- h (planar2, damped cantilever links,
    joints locked and with the servo)."""
    data = _planar2(link1={"damping_ratio": 0.02}, link2={"damping_ratio": 0.01})
    keys = resolve_keys(data, "link1.EI,link2.tip_mass,link1.damping_ratio,theta1."
                              "drive_inertia" if servo else
                        "link1.EI,link2.tip_mass,link1.damping_ratio")
    groups = [Group((math.radians(30), math.radians(-60)), servo),
              Group((math.radians(10), math.radians(40)), servo)]
    p0 = np.array([k.initial for k in keys])

    def states(p):
        return group_states(arm_of(data, keys, p, "x", None), groups)

    base = states(p0)
    n = [min(st.modes.n_modes, 4) for st in base]
    index = [g for g, k in enumerate(n) for _ in range(k)]
    ranks = [r for k in n for r in range(k)]
    steps = [1e-7 * k.scale for k in keys]
    stepped = [states(p0 + h * e) for h, e in zip(steps, np.eye(len(keys)), strict=True)]
    df, dz = sensitivities(base, stepped, steps, index, ranks)
    for j, k in enumerate(keys):
        h = 1e-4 * k.scale
        plus, minus = states(p0 + h * np.eye(len(keys))[j]), states(p0 - h * np.eye(len(keys))[j])
        for i, (g, r) in enumerate(zip(index, ranks, strict=True)):
            fd_f = (plus[g].modes.frequencies_hz[r] - minus[g].modes.frequencies_hz[r]) / (2 * h)
            fd_z = (plus[g].modes.damping_ratios[r] - minus[g].modes.damping_ratios[r]) / (2 * h)
            scale_f = base[g].modes.frequencies_hz[r] / k.scale
            assert abs(df[i, j] - fd_f) <= 1e-5 * scale_f + 1e-6 * abs(fd_f), (k.key, i)
            assert abs(dz[i, j] - fd_z) <= 1e-5 * abs(fd_z) + 1e-7 / k.scale, (k.key, i)
    assert np.all(df[:, 0] > 0)   # stiffer link, higher frequencies


# ---- identification ------------------------------------------------------------------------


@pytest.mark.slow
def test_fit_identifies_ei_tip_mass_and_damping_from_another_models_modes(tmp_path):
    """Data: planar2 in the beam field with steel rods of 4 elements each, link1's EI +10 %,
    link2's tip mass +20 %, link1's damping ratio doubled, the four lowest locked modes at six
    elbow postures, 0.5 % noise on the frequencies and 2 % on the damping ratios (seeded). The
    fit (rods of 2 elements, from the file's values) finds each within the tolerance and
    within 3 sigma of the truth."""
    truth = _beam_planar2(elements=4)
    for element in truth["chain"]:
        if element.get("name") == "link1":
            element.update(EI=165.0, damping_ratio=0.02)
        if element.get("name") == "link2":
            element.update(tip_mass=0.6)
    postures = [(30.0, a) for a in (-90.0, -60.0, -30.0, 0.0, 30.0, 60.0)]
    csv = _modes_csv(tmp_path / "modes.csv", truth, postures, 4, noise_f=0.005,
                     noise_zeta=0.02, seed=24)
    result = fit(_beam_planar2(elements=2), csv,
                 ["link1.EI", "link2.tip_mass", "link1.damping_ratio"])
    for key, true, tol in (("link1.EI", 165.0, 0.02), ("link2.tip_mass", 0.6, 0.03),
                           ("link1.damping_ratio", 0.02, 0.10)):
        est, se = result.estimates[key], result.standard_errors[key]
        assert abs(est - true) <= tol * true, (key, est)
        assert abs(est - true) <= 3 * se, (key, est, se)
        assert 0 < se < 0.05 * true
    assert 0.002 < result.residual_rms < 0.008  # the noise's 0.5 %
    np.testing.assert_allclose(np.diag(result.correlation), 1.0)
    assert dict(result.arm.chain[1].EI) == dict.fromkeys("yz", result.estimates["link1.EI"])


def test_one_frequency_cannot_separate_ei_and_elastic_length(tmp_path):
    csv = tmp_path / "one.csv"
    csv.write_text("theta2 [deg],f [Hz]\n-60,6.5\n")
    with pytest.raises(FitError, match=r"cannot separate link1\.EI and link1\.elastic_length"):
        fit(_planar2(), csv, "link1.EI,link1.elastic_length")


# ---- the data file -------------------------------------------------------------------------


@pytest.mark.parametrize("text, match", [
    ("theta2 [deg],f [Hz]\n30,abc\n", r"bad\.csv: row 2, column 'f \[Hz\]': 'abc' is not a"),
    ("theta2 [deg],f [Hz]\n30,-2\n", r"row 2, column 'f \[Hz\]': must be above 0"),
    ("theta9 [deg],f [Hz]\n30,2\n", r"row 1, column 'theta9 \[deg\]': 'theta9' is not a joint"),
    ("theta2 [deg],f [Hz],zeta\n30,2,1.5\n", r"row 2, column 'zeta': a damping ratio"),
    ("theta2 [deg],f [Hz],mode\n30,2,1\n30,3,1\n", r"row 3, column 'mode': mode 1 .* row 2"),
    ("theta2 [deg],f [Hz],condition\n30,2,free\n", r"row 2, column 'condition': expected"),
    ("theta2 [deg],f [Hz]\n1e9,2\n", r"row 2, column 'theta2 \[deg\]': \|angle\|"),
    ("theta2 [deg],f [Hz]\n30,2,4\n", r"row 2: 3 cells; the header has 2"),
    ("theta2 [deg],zeta\n30,0.1\n", r"no column 'f \[Hz\]'"),
    ("time [s],theta2 [rad]\n0,0.1\n", r"a time series"),
    ("theta2 [deg],f [Hz],f [Hz]\n30,2,3\n", r"given twice"),
])
def test_bad_data_files_are_refused_naming_file_row_and_column(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(FitDataError, match=match) as err:
        read_modal_csv(path, ("theta1", "theta2"))
    assert "\n" not in str(err.value)


def test_data_rows_pair_by_rank_or_frequency_order(tmp_path):
    path = tmp_path / "ok.csv"
    path.write_text("# tap test\ntheta2 [rad],f [Hz],mode\n0.5,40,\n0.5,6,\n\n0.5,7,2\n")
    data = read_modal_csv(path, ("theta1", "theta2"))
    assert [p.line for p in data.points] == [3, 4, 6]
    assert data.points[0].posture == {"theta2": 0.5}
    from modelgen.study.fit_modal import groups_of

    groups, index, ranks = groups_of(data.points, ("theta1", "theta2"), {"theta1": 0.1})
    assert groups == (Group((0.1, 0.5), False),) and index == (0, 0, 0)
    assert ranks == (2, 0, 1)   # 6 Hz the lowest free rank, 40 Hz the next after mode 2


def test_keys_that_are_not_arm_numbers_are_refused():
    data = _planar2()
    for keys, match in (("stiffness", "not a parameter of the arm's modes"),
                        ("link9.EI", "no chain element 'link9'"),
                        ("link1.damping_ratio", "does not give chain.1..damping_ratio"),
                        ("link1.name", "is not a number"),
                        ("link1.EI,link1.EI", "set the same number"),
                        ("Lambda.theta7", "controller.Lambda.theta7")):
        with pytest.raises(FitError, match=match):
            resolve_keys(data, keys)


@pytest.mark.parametrize("text, match", [
    ("t [s],theta1_com [rad/s],f_n [N]\n0,0,0\n0.01,0,1\n",
     r"run\.csv: row 1: no column 'theta2_com'"),
    ("t [s],theta1_com [rad/s],theta2_com [rad/s]\n0,0,0\n0.01,0,1\n", r"none of the outputs"),
    ("t [s],theta1_com,theta2_com,f_n\n0,0,0,0\n0.01,0,nan,1\n",
     r"row 3, column 'theta2_com': 'nan' is not a finite number"),
    ("t [s],theta1_com,theta2_com,f_n\n0,0,0,0\n", r"expected a header and 2 to"),
])
def test_bad_records_are_refused_naming_file_row_and_column(tmp_path, text, match):
    from modelgen.study.fit_series import read_series_csv

    (tmp_path / "run.csv").write_text(text)
    with pytest.raises(FitDataError, match=match):
        read_series_csv(tmp_path / "run.csv", ("theta1", "theta2"), ("f_n", "dy1"))


# ---- the fitted file -----------------------------------------------------------------------


def test_the_fitted_file_changes_only_the_numbers_and_keeps_comments():
    text = PLANAR2.read_text()
    data = load_yaml(PLANAR2)
    keys = resolve_keys(data, "link1.EI,Lambda.theta2")
    out = rewrite(text, keys, [163.25437, 123.4], ["fitted to m.csv"])
    assert out.startswith("# fitted to m.csv\n")
    body = out.split("\n", 1)[1]
    changed = [(a, b) for a, b in zip(text.splitlines(), body.splitlines(), strict=True)
               if a != b]
    assert changed == [
        ("    EI: 150.0                      # N m^2",
         "    EI: 163.254                    # N m^2"),
        ("  Lambda: {theta1: 200.0, theta2: 100.0}", "  Lambda: {theta1: 200.0, theta2: 123.4}")]
    fitted = copy.deepcopy(data)
    fitted["chain"][1]["EI"] = 163.254
    fitted["controller"]["Lambda"]["theta2"] = 123.4
    import yaml

    assert yaml.safe_load(out) == fitted


def test_a_header_line_cannot_break_out_of_its_comment():
    text = PLANAR2.read_text()
    keys = resolve_keys(load_yaml(PLANAR2), "link1.EI")
    out = rewrite(text, keys, [160.0], ["data evil\nname: injected.csv"])
    assert out.splitlines()[0] == "# data evil?name: injected.csv"
    assert load_yaml_text(out)["name"] == "planar2"


def load_yaml_text(text: str) -> dict:
    import yaml

    return yaml.safe_load(text)


def test_a_quoted_number_is_refused_rather_than_rewritten():
    text = PLANAR2.read_text().replace("EI: 150.0  ", "EI: '150'  ")
    keys = resolve_keys(load_yaml(PLANAR2), "link1.EI")
    with pytest.raises(FitError, match=r"chain\[1\]\.EI is not a plain number"):
        rewrite(text, keys, [160.0], [])


@pytest.mark.slow
def test_the_command_writes_the_fitted_file_report_and_plot(tmp_path, capsys):
    """planar2 (cantilever) with link1's EI 10 % higher: its two locked modes at three
    postures give the EI back; the command refuses then to overwrite its outputs' user
    edits."""
    from modelgen import cli

    truth = _planar2(link1={"EI": 165.0})
    csv = _modes_csv(tmp_path / "tap.csv", truth, [(30.0, -60.0), (30.0, 0.0), (0.0, 45.0)], 2,
                     noise_f=0.001, seed=3)
    arm = tmp_path / "planar2.yaml"
    arm.write_text(PLANAR2.read_text())
    out = tmp_path / "out" / "fitted.yaml"
    assert cli.main(["fit", str(arm), "--data", str(csv), "--fit", "link1.EI",
                     "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "link1.EI" in printed and f"wrote {out}" in printed
    fitted = load_yaml(out)
    assert fitted["chain"][1]["EI"] == pytest.approx(165.0, rel=0.005)
    text = out.read_text()
    assert "tap.csv sha256 " in text and "frequency residual rms" in text
    report = (tmp_path / "out" / "fit.md").read_text()
    assert "| `link1.EI` | 150 |" in report and "![measured and fitted" in report
    assert (tmp_path / "out" / "fit.png").read_bytes().startswith(b"\x89PNG")
    out.write_text(text + "# mine\n")
    assert cli.main(["fit", str(arm), "--data", str(csv), "--fit", "link1.EI",
                     "-o", str(out)]) == 2
    assert "fitted.yaml" in capsys.readouterr().err


@pytest.mark.slow
def test_fit_finds_a_rods_ei_from_its_closed_form_cantilever_frequencies(tmp_path):
    """A uniform clamped-free rod (aluminium, 10 mm, 0.8 m, EI = 50 N m^2): its first three
    bending frequencies from the Euler-Bernoulli closed form, (beta_n L)^2 sqrt(EI / (mu
    L^4)) / 2 pi with beta_n L = 1.8751, 4.6941, 7.8548, fit the beam field's EI (6 elements)
    from a start 20 % low to 0.2 % (the elements' discretisation)."""
    length, mu = 0.8, 2700.0 * math.pi * 0.01**2 / 4
    rows = ["mode,f [Hz]"]
    for rank, beta_l in ((1, 1.8751041), (3, 4.6940911), (5, 7.8547574)):  # in-plane ranks
        rows.append(f"{rank},{beta_l**2 * math.sqrt(50.0 / (mu * length**4)) / (2 * math.pi)}")
    (tmp_path / "rod.csv").write_text("\n".join(rows) + "\n")
    arm = {"name": "rod", "gravity": [0, 0, 0], "end_effector": {"point": [0, 0, 0]},
           "chain": [{"type": "joint", "name": "theta1", "axis": [0, 0, 1]},
                     {"type": "elastic_link", "name": "link1", "length": length,
                      "elastic_length": length, "EI": 40.0, "GJ": 40.0, "tip_mass": 0.0,
                      "density": 2700.0, "diameter": 0.01, "elements": 6, "field": "beam"}]}
    result = fit(arm, tmp_path / "rod.csv", "link1.EI")
    assert result.estimates["link1.EI"] == pytest.approx(50.0, rel=2e-3)
    assert result.residual_rms < 2e-3


# ---- time series ---------------------------------------------------------------------------


@pytest.mark.slow
def test_a_replayed_push_into_the_wall_gives_the_servo_gain_and_wall_stiffness(tmp_path):
    """ADAM touching the wall: joint rates that push the hand into it at 5 cm/s for 0.1 s,
    then zero, replayed through the plant of a servo gain theta4 of 90 (file: 75) and a wall
    of 12000 N/m (file: 10000); the force and deflections with noise of 0.5 % of each
    channel's spread (seeded). The fit from the file's values finds both within 3 % and
    3 sigma."""
    import csv
    import io
    import shutil

    import yaml

    from modelgen.model.derive import numeric_model
    from modelgen.sim.experiments import initial_state
    from modelgen.sim.report import csv_text
    from modelgen.sim.simulate import simulate
    from modelgen.study.fit_series import _Replay
    from modelgen.study.keys import case_inputs, load_setup, validate_case

    shutil.copy(Path(ARMS_DIR) / "adam.yaml", tmp_path / "adam.yaml")
    defaults = load_yaml(Path(ARMS_DIR) / "adam-experiments.yaml")["defaults"]
    (tmp_path / "adam-experiments.yaml").write_text(yaml.safe_dump(
        {"arm": "adam.yaml", "defaults": defaults,
         "experiments": {"push": {"duration": 0.8, "output_substeps": 1}}}))
    setup = load_setup(tmp_path / "adam.yaml", "push")
    truth = {"servo.theta4": 90.0, "stiffness": 12000.0}
    arm, exp, _ = validate_case(case_inputs(setup, truth))
    model = numeric_model(arm)
    start = initial_state(model, exp)
    jac = model.end_effector_jacobian(start.q)[1:2, :model.n_joints]   # the wall normal, y
    push = np.linalg.pinv(jac) @ np.array([0.05])
    t = np.arange(0.0, 0.8 + 1e-9, exp.period)
    commands = np.array([push if tk < 0.1 else np.zeros(model.n_joints) for tk in t])
    run = simulate(model, _Replay(t, commands, exp.period), wall=exp.wall, drive=exp.drive,
                   duration=0.8, period=exp.period, initial_state=start, start_time=0.0)
    assert run.f_n.max() > 2.0    # it pushed
    rows = list(csv.reader(io.StringIO(csv_text(run))))
    values = np.array(rows[1:], dtype=float)
    rng = np.random.default_rng(7)
    for j, head in enumerate(rows[0]):
        if head.split(" [")[0] in ("f_n", *model.deflection_names):
            values[:, j] += 0.005 * np.std(values[:, j]) * rng.standard_normal(len(values))
    buf = io.StringIO()
    csv.writer(buf).writerows([rows[0], *[[f"{v:.10g}" for v in row] for row in values]])
    (tmp_path / "push.csv").write_text(buf.getvalue())
    result = fit(tmp_path / "adam.yaml", tmp_path / "push.csv", "servo.theta4,stiffness",
                 experiment="push")
    for key, true in truth.items():
        est, se = result.estimates[key], result.standard_errors[key]
        assert abs(est - true) <= 0.03 * true, (key, est)
        assert abs(est - true) <= 3 * se, (key, est, se)
    assert result.initial == {"servo.theta4": 75.0, "stiffness": 10000.0}
    from modelgen import cli

    out = tmp_path / "out" / "fitted-experiments.yaml"
    assert cli.main(["fit", str(tmp_path / "adam.yaml"), "--experiment", "push", "--data",
                     str(tmp_path / "push.csv"), "--fit", "servo.theta4,stiffness",
                     "-o", str(out)]) == 0
    fitted = load_yaml(out)
    assert fitted["defaults"]["wall"]["stiffness"] == pytest.approx(
        result.estimates["stiffness"], rel=1e-5)
    assert fitted["defaults"]["drive"]["gains"] == {
        "theta1": 300.0, "theta2": 300.0,
        "theta4": pytest.approx(result.estimates["servo.theta4"], rel=1e-5)}
    assert "push.csv sha256" in out.read_text()
    assert "| `stiffness` | 10000 |" in (tmp_path / "out" / "fit.md").read_text()


def test_a_row_with_a_measured_shape_is_paired_by_mac(tmp_path):
    """Only planar2's second mode measured, with its shape (dy1, dy2), at three postures and
    no rank: frequency order would pair it with the first mode; the MAC pairs it with the
    second, and the fit finds link1's EI."""
    from modelgen.study.fit_modal import mac

    assert mac(np.array([1.0, 2.0]), np.array([-2.0, -4.0])) == pytest.approx(1.0)
    assert mac(np.array([1.0, 0.0]), np.array([0.0, 3.0])) == 0.0
    truth = _planar2(link1={"EI": 165.0})
    arm = arm_of(truth, (), (), "truth", None)
    postures = [(30.0, -60.0), (30.0, 0.0), (0.0, 45.0)]
    groups = [Group((math.radians(a), math.radians(b)), False) for a, b in postures]
    rows = ["theta1 [deg],theta2 [deg],f [Hz],shape dy1,shape dy2"]
    for (a, b), st in zip(postures, group_states(arm, groups), strict=True):
        shape = st.modes.shapes
        rows.append(f"{a},{b},{st.modes.frequencies_hz[1]:.6f},{shape['dy1'][1].real:.5f},"
                    f"{shape['dy2'][1].real:.5f}")
    (tmp_path / "second.csv").write_text("\n".join(rows) + "\n")
    result = fit(_planar2(), tmp_path / "second.csv", "link1.EI")
    assert result.ranks == (2, 2, 2)
    assert all(m > 0.9 for m in result.macs)
    assert result.estimates["link1.EI"] == pytest.approx(165.0, rel=1e-4)
    with pytest.raises(FitDataError, match=r"column 'shape dq': 'dq' is not a coordinate"):
        read_modal_csv(_write(tmp_path / "q.csv", "f [Hz],shape dq\n2,1\n"),
                       ("theta1", "theta2"), ("theta1", "theta2", "dy1", "dy2"))


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_a_poor_fit_says_so(tmp_path):
    """Frequencies the model cannot reach with link1's EI alone (both modes 30 % above the
    file's, the second 3 times): the table and fit.md carry the note."""
    from modelgen.study.fit_report import report_text

    (tmp_path / "far.csv").write_text("theta2 [deg],mode,f [Hz]\n-60,1,8.0\n-60,2,120\n"
                                      "0,1,8.2\n0,2,125\n")
    result = fit(_planar2(), tmp_path / "far.csv", "link1.EI")
    assert result.residual_rms > 0.05
    assert "does not fit the data well" in result.table()
    assert "does not fit the data well" in report_text(result)
