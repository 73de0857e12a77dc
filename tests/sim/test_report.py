"""Figures of merit on signals with known answers; CSV, plots and the report."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from scipy import optimize

from modelgen.sim.merit import (
    decay_time,
    envelope,
    figures_of_merit,
    figures_table,
    settled_value,
    window_rms,
)
from modelgen.sim.report import (
    csv_columns,
    csv_header,
    plot_comparison,
    plot_experiment,
    suppression_statement,
    write_csv,
    write_outputs,
    write_report,
)
from modelgen.sim.simulate import SimulationResult

JOINTS = ("theta1", "theta2", "theta4")
DEFLECTIONS = ("dy3", "dz3", "dy5", "dz5")

# x(t) = C + A exp(-S t) sin(W t)
A, S, W, C = 2e-3, 3.0, 2 * math.pi * 15.0, -5e-4


def _s(t):
    return A * np.exp(-S * t) * np.sin(W * t)


def _int_s(a, b):
    """int_a^b A e^{-S t} sin(W t) dt."""
    def f(t):
        return A * math.exp(-S * t) * (-S * math.sin(W * t) - W * math.cos(W * t)) / (S * S + W * W)
    return f(b) - f(a)


def _int_s2(a, b):
    """int_a^b A^2 e^{-2 S t} sin^2(W t) dt = A^2/2 int e^{-2St} (1 - cos 2Wt) dt."""
    al, be = -2 * S, 2 * W

    def fc(t):
        return (math.exp(al * t) * (al * math.cos(be * t) + be * math.sin(be * t))
                / (al ** 2 + be ** 2))

    i0 = (math.exp(al * a) - math.exp(al * b)) / (2 * S)
    return 0.5 * A * A * (i0 - (fc(b) - fc(a)))


def _rms_about(a, b, m):
    """RMS of s - m over [a, b], closed form."""
    return math.sqrt((_int_s2(a, b) - 2 * m * _int_s(a, b) + m * m * (b - a)) / (b - a))


def _exact_decay_time(fraction=0.1):
    """Last time A e^{-St} |sin Wt| reaches fraction * peak, by root finding on the signal."""
    phase = math.atan(W / S)
    peak = A * math.exp(-S * phase / W) * math.sin(phase)   # first (largest) extremum
    level = fraction * peak
    k = 0
    while A * math.exp(-S * (phase + (k + 1) * math.pi) / W) >= level:  # next extremum above?
        k += 1
    tk = (phase + k * math.pi) / W

    def g(t):
        return A * math.exp(-S * t) * abs(math.sin(W * t)) - level

    return optimize.brentq(g, tk, (k + 1) * math.pi / W, xtol=1e-14), peak


def _result(t, deflections=None, f_n=None, p=None, commands=None):
    n = len(t)
    q = np.zeros((n, 7))
    q[:, :3] = np.outer(np.ones(n), [0.0, 0.52, -0.52]) + np.outer(t, [0.01, 0.0, -0.02])
    for name, x in (deflections or {}).items():
        q[:, 3 + DEFLECTIONS.index(name)] = x
    return SimulationResult(
        t=t, q=q, qd=np.zeros((n, 7)), f_n=np.zeros(n) if f_n is None else f_n,
        p=np.zeros((n, 3)) if p is None else p,
        theta_dot_com=(np.outer(np.ones(n), [0.01, 0.0, -0.02]) if commands is None
                       else commands),
        p_d=np.zeros((n, 3)), f_d=np.full(n, 10.0), coordinates=JOINTS + DEFLECTIONS,
        joint_names=JOINTS, deflection_names=DEFLECTIONS, period=float(t[1] - t[0]))


# ---- signal measures ---------------------------------------------------------------------------


def test_window_rms_of_a_decaying_sinusoid():
    t = np.linspace(0.0, 3.0, 30001)
    x = C + _s(t)
    for a, b in ((0.0, 0.5), (0.5, 1.0), (2.0, 3.0), (0.123, 0.877)):
        assert window_rms(t, x, (a, b), C) == pytest.approx(_rms_about(a, b, 0.0), rel=1e-4)
    assert settled_value(t, x, (2.0, 3.0)) == pytest.approx(C + _int_s(2.0, 3.0), rel=1e-6)
    with pytest.raises(ValueError):
        window_rms(t, x, (2.5, 3.5))


def test_decay_time_of_a_decaying_sinusoid():
    t = np.linspace(0.0, 3.0, 30001)
    x = C + _s(t)
    exact, peak = _exact_decay_time()
    assert exact == pytest.approx(math.log(10) / S, abs=math.pi / W)   # about ln 10 / sigma
    assert decay_time(t, x, reference=C) == pytest.approx(exact, abs=2e-5)
    tk, env = envelope(t, x, C)
    assert env[0] == pytest.approx(peak, rel=1e-5)              # sampled peak, dt = 0.1 ms
    assert np.all(np.diff(env) <= 0) and np.all(env >= np.abs(x - C) - 1e-18)
    assert decay_time(t, x, reference=C, fraction=0.5) < exact
    # start other than 0: times count from it
    assert decay_time(t + 1.0, x, reference=C, start=1.0) == pytest.approx(exact, abs=2e-5)


def test_decay_time_edge_cases():
    t = np.linspace(0.0, 1.0, 1001)
    assert decay_time(t, np.sin(40 * t)) == math.inf            # never decays in the record
    assert decay_time(t, np.zeros_like(t)) == 0.0
    assert decay_time(t, np.where(t < 0.3, 1.0, 0.0)) == pytest.approx(0.3, abs=1e-3)


# ---- figures of merit of a result --------------------------------------------------------------


def test_figures_of_merit_of_a_result_with_known_signals():
    t = np.linspace(0.0, 3.0, 30001)
    x = C + _s(t)
    f_n = 10.0 - 5.0 * np.exp(-t)
    p = np.column_stack([np.full_like(t, -0.93), 0.375 + f_n / 1e4, 0.1 * (1 - np.exp(-5 * t))])
    res = _result(t, {"dz3": x, "dy3": np.full_like(t, -6e-4)}, f_n=f_n, p=p)
    fom = figures_of_merit(res, name="synthetic")
    m = _int_s(2.0, 3.0)                                        # settled mean of s over 2-3 s
    dz3 = fom.deflection("dz3")
    assert dz3.settled == pytest.approx(C + m, rel=1e-6)
    for (a, b), value in zip(fom.windows, dz3.rms, strict=True):
        assert value == pytest.approx(_rms_about(a, b, m), rel=1e-4)
    exact, peak = _exact_decay_time()
    assert dz3.peak == pytest.approx(peak, rel=1e-3)
    assert dz3.decay_time == pytest.approx(exact, abs=5e-3)
    dy3 = fom.deflection("dy3")                                 # constant: not excited
    assert dy3.settled == pytest.approx(-6e-4)
    np.testing.assert_allclose(dy3.rms, 0.0, atol=1e-15)
    assert dy3.decay_time == 0.0
    assert fom.settled_force == pytest.approx(10.0 - 5.0 * (math.exp(-2) - math.exp(-3)),
                                              rel=1e-7)
    assert fom.peak_force == pytest.approx(10.0 - 5.0 * math.exp(-3), rel=1e-9)
    assert fom.settled_position[2] == pytest.approx(
        0.1 * (1 - (math.exp(-10) - math.exp(-15)) / 5), rel=1e-7)
    flat = fom.as_dict()
    assert flat["dz3_rms_0.5_1"] == dz3.rms[1] and flat["dz3_t10"] == dz3.decay_time
    table = figures_table({"synthetic": fom})
    assert "| synthetic | dz3 |" in table and "settled f_n [N]" in table


def test_figures_of_merit_ignore_the_settle_phase():
    t = np.round(np.arange(-1.0, 3.0 + 1e-9, 1e-3), 12)
    x = np.where(t < 0, 5e-3 * np.sin(30 * t), C + _s(np.maximum(t, 0.0)))
    fom = figures_of_merit(_result(t, {"dz5": x}))
    exact, peak = _exact_decay_time()
    assert fom.deflection("dz5").peak == pytest.approx(peak, rel=2e-3)   # not the 5 mm before 0
    assert fom.deflection("dz5").rms[0] == pytest.approx(_rms_about(0.0, 0.5, _int_s(2, 3)),
                                                         rel=1e-3)


# ---- CSV, plots, report ------------------------------------------------------------------------


def test_csv_header_and_columns(tmp_path):
    t = np.round(np.arange(-0.05, 0.1 + 1e-9, 0.01), 12)
    f_n = np.linspace(0, 1, len(t))
    p = np.column_stack([t, 2 * t, 3 * t])
    res = _result(t, {"dy3": 1e-4 * t, "dz5": -t}, f_n=f_n, p=p)
    path = write_csv(res, tmp_path / "y.csv")
    with path.open(encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header = ["t", "f_n", "x", "y", "z", "dy3", "dz3", "dy5", "dz5", "theta1", "theta2",
              "theta4", "theta1_com", "theta2_com", "theta4_com"]
    assert csv_columns(res) == header
    assert rows[0] == ["t [s]", "f_n [N]", "x [m]", "y [m]", "z [m]", "dy3 [m]", "dz3 [m]",
                       "dy5 [m]", "dz5 [m]", "theta1 [rad]", "theta2 [rad]", "theta4 [rad]",
                       "theta1_com [rad/s]", "theta2_com [rad/s]", "theta4_com [rad/s]"]
    twisted = csv_header(res, {"dz5": "rad", "theta4": "m"})
    assert twisted[8] == "dz5 [rad]" and twisted[11] == "theta4 [m]"
    assert twisted[14] == "theta4_com [m/s]"
    data = np.array(rows[1:], dtype=float)
    keep = t >= 0
    assert data.shape == (keep.sum(), len(header))
    assert data[0, 0] == 0.0
    np.testing.assert_allclose(data[:, 0], t[keep])
    np.testing.assert_allclose(data[:, 1], f_n[keep], rtol=1e-9)
    np.testing.assert_allclose(data[:, 3], 2 * t[keep], rtol=1e-9)
    np.testing.assert_allclose(data[:, 5], 1e-4 * t[keep], rtol=1e-9)
    np.testing.assert_allclose(data[:, 8], -t[keep], rtol=1e-9)
    np.testing.assert_allclose(data[:, 9], 0.01 * t[keep], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(data[:, 14], -0.02, rtol=1e-9)
    everything = write_csv(res, tmp_path / "all.csv", start=-1.0)
    assert len(everything.read_text(encoding="utf-8").splitlines()) == len(t) + 1


def _is_png(path):
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_plots_report_and_outputs(tmp_path):
    t = np.round(np.arange(-0.5, 3.0 + 1e-9, 0.01), 12)
    s = np.where(t >= 0, _s(np.maximum(t, 0.0)), 0.0)
    runs = {name: _result(t, {"dy3": -6e-4 + 0.1 * k * s, "dz3": k * s, "dy5": s, "dz5": 0 * s},
                          f_n=10 - 5 * np.exp(-np.maximum(t, 0)))
            for k, name in ((1.0, "y"), (1.0, "z"), (0.2, "z-suppressed"))}
    one = plot_experiment(runs["y"], tmp_path / "single" / "y.png", title="y")
    both = plot_comparison({"z": runs["z"], "z-suppressed": runs["z-suppressed"]},
                           tmp_path / "cmp.png")
    assert _is_png(one) and _is_png(both)
    out = tmp_path / "out"
    figures, plots, csvs = write_outputs(runs, out, comparisons=[("z", "z-suppressed"),
                                                                 ("y", "absent")])
    assert sorted(p.name for p in csvs) == ["y.csv", "z-suppressed.csv", "z.csv"]
    assert [p.name for p in plots] == ["y.png", "z.png", "z-suppressed.png",
                                       "z-vs-z-suppressed.png"]
    assert all(_is_png(p) for p in plots)
    assert figures["z-suppressed"].deflection("dz3").rms[0] == pytest.approx(
        0.2 * figures["z"].deflection("dz3").rms[0], rel=1e-9)
    report = write_report(out, decomposition="| subsystem | coordinates |\n|---|---|\n"
                                             "| free | theta1, dz3, dz5 |",
                          figures=figures, plots=plots, csv_files=csvs, notes="A note.")
    text = report.read_text(encoding="utf-8")
    assert report.name == "report.md"
    assert "| free | theta1, dz3, dz5 |" in text and "A note." in text
    assert "| z-suppressed | dz3 |" in text
    assert "![z-vs-z-suppressed](z-vs-z-suppressed.png)" in text
    assert "[y.csv](y.csv)" in text
    # dz3 falls 5x (1 -> 0.2), dy5 stays, dz5 is never excited
    said = suppression_statement(figures, ("z", "z-suppressed"))
    assert said.startswith("From z to z-suppressed the RMS of the deflections over 0.5-1 s ")
    assert "falls 5x (dy3, dz3)" in said and "is unchanged (dy5)" in said  # grouped
    assert "stays below" in said and "(dz5)" in said
    assert write_outputs(runs, tmp_path / "none", force=True)[1][-1].name == "z-suppressed.png"
    table_only = write_report(tmp_path / "t", decomposition="D", figures="| my | table |",
                              plots=[])
    assert "| my | table |" in table_only.read_text(encoding="utf-8")


@pytest.mark.slow
def test_plots_must_be_png_and_respect_a_users_file(tmp_path):
    from modelgen.output import OutputError

    t = np.round(np.arange(-0.5, 3.0 + 1e-9, 0.05), 12)
    run = _result(t, {"dz3": np.where(t >= 0, _s(np.maximum(t, 0.0)), 0.0)})
    with pytest.raises(OutputError, match=r"must end in \.png"):
        plot_experiment(run, tmp_path / "y.jpg")
    with pytest.raises(OutputError, match=r"must end in \.png"):
        plot_comparison({"a": run, "b": run}, tmp_path / "ab.svg")
    mine = tmp_path / "y.png"
    mine.write_bytes(b"my figure")
    with pytest.raises(OutputError, match="did not generate"):
        plot_experiment(run, mine)
    assert mine.read_bytes() == b"my figure"
    assert _is_png(plot_experiment(run, mine, force=True))
    assert _is_png(plot_experiment(run, mine))  # modelgen's own now
    assert not list(tmp_path.glob("*.jpg")) and not list(tmp_path.glob("*.svg"))


# ---- windows that fit the run -------------------------------------------------------------------


def _mean_over(t, x, a, b):
    """Time average of x over [a, b] by numpy's trapezoid on the samples inside."""
    keep = (t >= a - 1e-12) & (t <= b + 1e-12)
    return float(np.trapezoid(x[keep], t[keep]) / (t[keep][-1] - t[keep][0]))


def test_a_long_push_is_settled_over_its_last_second():
    """A force still rising through 2-3 s and flat over 5-6 s: the settled value is the last
    second's mean, and the windows end at the end."""
    t = np.round(np.arange(0.0, 6.0 + 1e-9, 1e-3), 12)
    f_n = 0.997 * (1.0 - np.exp(-2.0 * t)) ** 4
    fom = figures_of_merit(_result(t, {"dz3": 1e-3 * np.exp(-t)}, f_n=f_n), name="push")
    assert fom.settled_window == (5.0, 6.0)
    assert fom.windows == ((0.0, 0.5), (0.5, 1.0), (5.0, 6.0))
    assert fom.settled_force == pytest.approx(_mean_over(t, f_n, 5.0, 6.0), rel=1e-9)
    assert fom.settled_force == pytest.approx(0.997, rel=1e-3)
    assert _mean_over(t, f_n, 2.0, 3.0) < 0.97 * fom.settled_force  # the old window's answer
    table = figures_table({"push": fom})
    assert "| push | 5-6 |" in table and "RMS 5-6 s" in table


def test_a_short_run_has_windows_inside_it():
    t = np.round(np.arange(0.0, 2.0 + 1e-9, 1e-3), 12)
    f_n = 2.0 - np.exp(-3 * t)
    fom = figures_of_merit(_result(t, {"dz5": 1e-3 * np.sin(40 * t) * np.exp(-2 * t)},
                                   f_n=f_n))
    assert fom.settled_window == (1.33, 2.0) and fom.windows[-1] == (1.33, 2.0)
    assert fom.settled_force == pytest.approx(_mean_over(t, f_n, 1.33, 2.0), rel=1e-6)


# ---- large arms: the named coordinates, rotations in mrad, notes grouped -------------------


def _beam_arm():
    """ADAM with its rods in the beam field with mass: 3 joints, 40 node coordinates."""
    import yaml

    from modelgen import arm_from_dict
    from modelgen.model import catalogue

    data = yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())
    data["field"] = "beam"
    for element in data["chain"]:
        if element.get("type") == "elastic_link":
            element.update(density=7850.0, diameter=0.01, elements=4)
    return arm_from_dict(data, source="adam-rods.yaml")


def _beam_result(arm, t):
    from modelgen.sim.report import coordinate_units

    names = tuple(n for link in arm.elastic_links for n in link.deflections)
    joints = tuple(j.name for j in arm.joints if j.fixed_angle is None)
    q = np.zeros((len(t), len(joints) + len(names)))
    for k in range(len(names)):
        q[:, len(joints) + k] = 1e-3 * (k + 1) * np.exp(-3 * t) * np.sin(30 * t)
    return SimulationResult(
        t=t, q=q, qd=np.zeros_like(q), f_n=np.full(len(t), 1.0), p=np.zeros((len(t), 3)),
        theta_dot_com=np.zeros((len(t), len(joints))), p_d=np.zeros((len(t), 3)),
        f_d=np.full(len(t), 1.0), coordinates=joints + names, joint_names=joints,
        deflection_names=names, period=float(t[1] - t[0])), coordinate_units(arm)


@pytest.mark.slow
def test_a_large_arm_shows_its_named_coordinates_with_units():
    from modelgen.sim.report import _experiment_figure, named_deflections
    from modelgen.sim.reproduce_report import summary_table
    from modelgen.sim.settled_force import SettledForce

    arm = _beam_arm()
    t = np.round(np.arange(0.0, 3.0 + 1e-9, 0.01), 12)
    result, units = _beam_result(arm, t)
    assert len(result.coordinates) == 43
    named = named_deflections(arm)
    assert named == ("dy3", "dz3", "dy5", "dz5")
    fom = figures_of_merit(result, name="y", units=units)
    rotation = next(n for n, u in units.items() if u == "rad" and n in result.deflection_names)
    assert fom.deflection(rotation).unit == "rad"
    settled = {"y": SettledForce(1.0, 1.0, "statics")}
    short = summary_table({"y": fom}, settled, shown=named)
    assert max(len(line) for line in short.splitlines()) < 200
    assert "36 further coordinates left out: --all-coordinates" in short   # 40 - 4 named
    every = summary_table({"y": fom}, settled)
    assert "mrad" in every and rotation in every
    table = figures_table({"y": fom}, shown=named)
    assert f"| {rotation} |" not in table and "| y | dz5 | mm |" in table
    assert f"| y | {rotation} | mrad |" in figures_table({"y": fom})
    fig, axes = _experiment_figure(result, 0.0, None, named, units)
    assert sum(a.get_visible() for a in axes.flat) == 2 + 4
    fig, axes = _experiment_figure(result, 0.0, None, None, units)
    visible = [a for a in axes.flat if a.get_visible()]
    assert len(visible) == 2 + 40 and axes.shape[1] == 4
    labels = {a.get_ylabel() for a in visible}
    assert f"{rotation} [mrad]" in labels and "δz5 [mm]" in labels
    # identical notes once, with the coordinates counted
    quiet = {n: figures_of_merit(_beam_result(arm, t)[0], name=n, units=units) for n in "ab"}
    said = suppression_statement(quiet, ("a", "b"))
    assert said.count("is unchanged") == 1 and "40 coordinates: " in said


def test_runs_of_different_lengths_state_their_own_windows():
    from modelgen.sim.reproduce_report import summary_table
    from modelgen.sim.settled_force import SettledForce

    runs = {}
    for name, end in (("short", 1.5), ("long", 4.0)):
        t = np.round(np.arange(0.0, end + 1e-9, 1e-3), 12)
        runs[name] = figures_of_merit(_result(t, {"dz3": 1e-3 * np.exp(-5 * t)},
                                              f_n=np.full(len(t), 2.0)), name=name)
    table = figures_table(runs)
    assert "RMS window 1 | RMS window 2 | RMS window 3" in table
    assert "RMS windows: short 0-0.25, 0.25-0.5, 1-1.5 s; long 0-0.5, 0.5-1, 3-4 s." in table
    assert "| short | 1-1.5 |" in table and "| long | 3-4 |" in table
    settled = {n: SettledForce(2.0, 2.0, "statics") for n in runs}
    text = summary_table(runs, settled)
    assert "(rms over short 0.25-0.5 s, long 0.5-1 s; settled over short 1-1.5 s, long " \
           "3-4 s)" in text


def test_the_field_comparison_labels_rotations_in_mrad():
    from modelgen.sim.fields import merit_table

    t = np.round(np.arange(0.0, 3.0 + 1e-9, 1e-3), 12)
    run = _result(t, {"dz3": 1e-3 * np.exp(-5 * t)})
    units = {"dz3": "rad"}
    fom = {"y": figures_of_merit(run, name="y", units=units)}
    table = merit_table(("cantilever", "beam"), fom, fom)
    assert "| y | dz3 RMS 0.5-1 s [mrad] |" in table and "| y | dy3 RMS 0.5-1 s [mm] |" in table
