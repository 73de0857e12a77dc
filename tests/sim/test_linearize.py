"""The sampled loop linearized about an experiment's fixed point (modelgen.sim.linearize),
checked against finite differences of the nonlinear plant and of the reference controller,
against short and full nonlinear simulations, and through the command line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from modelgen.control import ReferenceController
from modelgen.model.catalogue import ARMS_DIR
from modelgen.sim.drive import Drive
from modelgen.sim.linear_controller import controller_jacobians
from modelgen.sim.linearization import LinearizationError
from modelgen.sim.linearize import experiment_named, linearize, linearize_experiment
from modelgen.sim.merit import envelope
from modelgen.sim.plant import Plant
from modelgen.sim.simulate import ConstantReference, State, simulate

ARM = ARMS_DIR / "adam.yaml"
EXPERIMENTS = ARMS_DIR / "adam-experiments.yaml"


@pytest.fixture(scope="module")
def experiments(adam_pipeline):
    return {name: experiment_named(adam_pipeline.arm, name, EXPERIMENTS)
            for name in ("z", "z-suppressed")}


@pytest.fixture(scope="module")
def zsup(adam_pipeline, experiments):
    """z-suppressed (K_v = 32, T = 10 ms) linearized."""
    return linearize_experiment(adam_pipeline, experiments["z-suppressed"])


def test_plant_jacobians_match_central_differences(adam_pipeline, experiments, zsup):
    """A and B of the continuous plant against central differences of the nonlinear
    right-hand side (the interpreted plant), relative 1e-5 column by column."""
    exp = experiments["z-suppressed"]
    model = adam_pipeline.model
    op = zsup.operating_point
    plant = Plant(model, exp.wall, exp.drive, period=exp.period, compiled=False)
    x0 = np.r_[op.q, np.zeros(model.n)]
    scale = np.r_[np.full(model.n_joints, 1e-6), np.full(model.n - model.n_joints, 1e-8),
                  np.full(model.n, 1e-6)]
    A_fd = np.empty_like(zsup.A)
    for j in range(x0.size):
        dx = np.zeros(x0.size)
        dx[j] = scale[j]
        A_fd[:, j] = (plant.rhs(x0 + dx, op.u) - plant.rhs(x0 - dx, op.u)) / (2 * scale[j])
    B_fd = np.empty_like(zsup.B)
    for j in range(model.n_joints):
        du = np.zeros(model.n_joints)
        du[j] = 1e-6
        B_fd[:, j] = (plant.rhs(x0, op.u + du) - plant.rhs(x0, op.u - du)) / 2e-6
    for M, M_fd in ((zsup.A, A_fd), (zsup.B, B_fd)):
        err = np.linalg.norm(M - M_fd, axis=0) / np.linalg.norm(M_fd, axis=0)
        assert err.max() < 1e-5, err
    # the wall's spring is in A: the contact force's rows respond to the normal coordinate
    assert np.linalg.norm(zsup.A[model.n:, :model.n]) > 0
    # the fixed point is at rest: the right-hand side vanishes there
    assert np.abs(plant.rhs(x0, op.u)).max() < 1e-7


def test_controller_jacobians_match_central_differences(adam_pipeline, zsup):
    """The law's Jacobians (CasADi) against central differences of the reference
    implementation (NumPy), by the measurement, the state and the references."""
    law = adam_pipeline.law.with_overrides({"K_v": 32.0, "K_ti": 0.5, "K_fi": 0.2,
                                            "K_p": 40.0})
    op = zsup.operating_point
    model = adam_pipeline.model
    nj, n = model.n_joints, model.n
    y = np.r_[op.q, op.f_n]
    z = np.array([1e-3, -2e-3, 5e-4, 0.01, 1e-4, -2e-4])
    r = np.r_[op.p_d, op.f_d]
    jac = controller_jacobians(law, y, z, r, op.t)
    ref = ReferenceController(law)

    def step(y, z, r):
        state = dataclasses.replace(ref.state, I_p=z[:3], I_f=float(z[3]), I_e=z[4:])
        res, nxt = ref.compute(state, op.t, y[:nj], y[nj:n], y[n], r[:3], r[3])
        return np.r_[res.theta_dot_com], np.r_[nxt.I_p, nxt.I_f, nxt.I_e]

    u0, z0 = step(y, z, r)
    assert np.allclose(jac.u, u0, rtol=1e-12, atol=1e-14)
    assert np.allclose(jac.z_next, z0, rtol=1e-12, atol=1e-14)
    for which, base, Du, Dz in (("y", y, jac.Du_y, jac.Dz_y), ("z", z, jac.Du_z, jac.Dz_z),
                                ("r", r, jac.Du_r, jac.Dz_r)):
        for j in range(base.size):
            h = 1e-7 if which != "y" or j < n else 1e-4
            d = np.zeros(base.size)
            d[j] = h
            args = {"y": y, "z": z, "r": r}
            plus = step(*[(args[k] + d) if k == which else args[k] for k in "yzr"])
            minus = step(*[(args[k] - d) if k == which else args[k] for k in "yzr"])
            du, dz = (plus[0] - minus[0]) / (2 * h), (plus[1] - minus[1]) / (2 * h)
            assert np.allclose(Du[:, j], du, rtol=1e-5, atol=1e-6 * max(1, np.abs(Du).max()))
            assert np.allclose(Dz[:, j], dz, rtol=1e-5, atol=1e-9)


def test_z_suppressed_stable_and_kv128_at_20ms_unstable(adam_pipeline, experiments, zsup):
    """The README's design study: stable at K_v = 32, T = 10 ms; K_v = 128 at T = 20 ms
    diverges (a real pole beyond -1: the sample-rate flip)."""
    assert zsup.stable and zsup.spectral_radius < 1
    bad = linearize_experiment(adam_pipeline, experiments["z-suppressed"],
                               overrides={"K_v": 128.0, "period": 0.02})
    assert not bad.stable and bad.spectral_radius > 1.05
    worst = max(bad.eigenvalues, key=abs)
    assert worst.real < -1 and abs(worst.imag) < 1e-9
    # inert integrators (zero gains, I_p's normal component) are left out, named
    assert set(zsup.inert_states) == {"I_p_x", "I_p_y", "I_p_z", "I_f", "I_e_dz3", "I_e_dz5"}
    assert zsup.closed_loop.shape == (2 * adam_pipeline.model.n,) * 2


def test_integral_gains_keep_their_states(adam_pipeline, experiments):
    """K_fi > 0: the force integrator acts, stays in the loop and the fixed point has
    f_n = f_d; K_ti > 0: the tangential position integrators act (the normal one is
    projected out) and the end-effector sits at p_d along the wall."""
    exp = experiments["z-suppressed"]
    lin = linearize_experiment(adam_pipeline, exp, overrides={"K_fi": 1.0})
    assert "I_f" in lin.controller_state_names and "I_f" not in lin.inert_states
    assert lin.operating_point.f_n == pytest.approx(lin.operating_point.f_d, rel=1e-8)
    assert lin.closed_loop.shape[0] == 2 * adam_pipeline.model.n + 1 and lin.stable
    lin = linearize_experiment(adam_pipeline, exp, overrides={"K_ti": 0.5})
    assert lin.controller_state_names == ("I_p_x", "I_p_z") and "I_p_y" in lin.inert_states
    op = lin.operating_point
    assert np.abs((op.p - op.p_d)[[0, 2]]).max() < 1e-9 and lin.stable


def test_an_integrator_against_a_proportional_loop_is_marginal(adam_pipeline, experiments):
    """K_p > 0 with K_ti = 0: the deflection integrator on the free joint balances the
    position loop's error, so the loop has an eigenvalue 1 (marginal, not asymptotically
    stable); the nonlinear loop started off the fixed point along that direction stays
    there (50 samples) instead of returning."""
    from modelgen.sim.linear_controller import controller_state_names, observable_basis
    from modelgen.sim.linearization import MARGINAL_TOLERANCE

    exp = experiments["z-suppressed"]
    lin = linearize_experiment(adam_pipeline, exp, overrides={"K_p": 40.0})
    assert lin.marginal and not lin.stable and "marginal" in lin.verdict()
    assert abs(lin.spectral_radius - 1) <= MARGINAL_TOLERANCE
    assert len(lin.controller_state_names) == 1 and "I_e_dz" in lin.controller_state_names[0]
    w, v = np.linalg.eig(lin.closed_loop)
    k = int(np.argmax(np.abs(w)))
    model, op = adam_pipeline.model, lin.operating_point
    n = model.n
    vec = np.real(v[:, k])
    vec *= 1e-4 / np.abs(vec[:n]).max()  # 0.1 mrad of joint motion at most
    law = adam_pipeline.law.with_overrides({**exp.gain_overrides, "K_p": 40.0})
    # the kept controller direction over the full controller state (observable_basis's row)
    jac = controller_jacobians(law, np.r_[op.q, op.f_n], op.z, np.r_[op.p_d, op.f_d], op.t)
    basis, _, _ = observable_basis(jac.Dz_z, jac.Du_z, controller_state_names(law))
    z0 = op.z + basis.T @ vec[2 * n:]

    class Started(ReferenceController):
        def reset(self, theta=None, e=None):
            super().reset(theta, e)
            self.state = dataclasses.replace(self.state, I_p=z0[:3], I_f=float(z0[3]),
                                             I_e=z0[4:])

    steps = 50
    result = simulate(model, Started(law), wall=exp.wall, drive=exp.drive,
                      duration=op.t + steps * exp.period, period=exp.period,
                      reference=ConstantReference(tuple(op.p_d), op.f_d),
                      initial_state=State(op.q + vec[:n], vec[n:2 * n]), start_time=op.t,
                      rtol=1e-10, atol=1e-14)
    start, end = vec[:n], result.q[-1] - op.q
    assert np.linalg.norm(end - start) < 0.05 * np.linalg.norm(start)


def test_closed_loop_predicts_a_short_nonlinear_run(adam_pipeline, experiments, zsup):
    """A small perturbation of the fixed point (well inside the friction's linear band),
    propagated by the discrete closed loop, against the nonlinear loop over 30 samples."""
    exp = experiments["z-suppressed"]
    model = adam_pipeline.model
    op = zsup.operating_point
    law = adam_pipeline.law.with_overrides(exp.gain_overrides)
    dq = np.zeros(model.n)
    dq[model.coordinates.index("dz5")] = 2e-7
    dq[model.coordinates.index("theta2")] = 2e-6
    steps = 30
    result = simulate(model, ReferenceController(law), wall=exp.wall, drive=exp.drive,
                      duration=op.t + steps * exp.period, period=exp.period,
                      reference=ConstantReference(tuple(op.p_d), op.f_d),
                      initial_state=State(op.q + dq, np.zeros(model.n)), start_time=op.t,
                      rtol=1e-10, atol=1e-14)
    x = np.r_[dq, np.zeros(model.n)]
    predicted = [x]
    for _ in range(steps):
        x = zsup.closed_loop @ x
        predicted.append(x)
    predicted = np.array(predicted)[:, :model.n]
    simulated = result.q - op.q
    scale = np.abs(predicted).max(axis=0)
    err = np.abs(predicted - simulated).max(axis=0) / scale
    assert err.max() < 0.02, dict(zip(model.coordinates, err, strict=True))


@pytest.mark.slow
def test_verdicts_agree_with_simulation_and_the_slow_decay(adam_pipeline, experiments):
    """Over K_v in {0, 32, 128} x T in {5, 10, 20 ms} (experiment z) the linear verdict is
    the simulated one in every cell (only K_v = 128 at 20 ms diverges); in z-suppressed the
    slowest pole's decay rate is that of the envelope of dz5 about its fixed point late in
    the run (asked: within 20 %; measured 0.01 %, checked to 2 %), and the oscillatory
    pole's frequency that of dz5's vibration."""
    from modelgen.study.stability import stability_grid

    cells = stability_grid(adam_pipeline, experiments["z"],
                           {"K_v": (0.0, 32.0, 128.0), "period": (0.005, 0.01, 0.02)})
    diverging = [(c.overrides["K_v"], c.overrides["period"]) for c in cells
                 if not c.simulated_stable]
    assert diverging == [(128.0, 0.02)], [(c.overrides, c.status, c.reason) for c in cells]
    assert all(c.agree for c in cells), [(c.overrides, c.linear.spectral_radius, c.status)
                                         for c in cells]
    zs = next(c for c in cells if c.overrides == {"K_v": 32.0, "period": 0.01})
    lin, result = zs.linear, zs.result
    i5 = result.index("dz5")
    ref = lin.operating_point.q[i5]
    t, q = result.fine.t, result.fine.q[:, i5]
    te, env = envelope(t, q, reference=ref, start=2.0)
    rate = -np.polyfit(te, np.log(env), 1)[0]
    slowest = min(p.decay_rate for p in lin.poles())
    assert rate == pytest.approx(slowest, rel=0.02), (rate, slowest)
    # the vibration: the oscillatory pole dz5 rings at, against the run's spectrum
    window = (t > 0.0) & (t < 0.6)
    seg = q[window] - q[window].mean()
    spectrum = np.abs(np.fft.rfft(seg * np.hanning(seg.size)))
    freqs = np.fft.rfftfreq(seg.size, t[1] - t[0])
    peak = freqs[np.argmax(spectrum[1:]) + 1]
    ringing = min((p for p in lin.poles() if p.damping < 0.1), key=lambda p: p.decay_rate)
    assert ringing.frequency == pytest.approx(peak, abs=2 * (freqs[1] - freqs[0]))


def test_to_control_and_files(zsup, tmp_path):
    """The files hold the matrices and eigenvalues; python-control sees the same poles."""
    from scipy import io as sio

    written = zsup.save(tmp_path)
    assert sorted(p.name for p in written) == ["linear.mat", "linear.npz"]
    data = np.load(tmp_path / "linear.npz")
    assert np.allclose(np.sort_complex(data["eigenvalues"]), np.sort_complex(zsup.eigenvalues))
    assert list(data["closed_loop_names"]) == list(zsup.closed_loop_names)
    mat = sio.loadmat(tmp_path / "linear.mat")
    assert np.allclose(mat["Phi"], zsup.Phi) and np.allclose(mat["closed_loop"],
                                                             zsup.closed_loop)
    control = pytest.importorskip("control")
    sys = zsup.to_control()
    assert isinstance(sys, control.StateSpace) and sys.dt == zsup.period
    assert np.allclose(np.sort_complex(sys.poles()), np.sort_complex(zsup.eigenvalues))


def test_by_name_is_the_same(adam_pipeline, zsup):
    """linearize() with the experiment's name gives the loop of the Experiment itself."""
    again = linearize(adam_pipeline, "z-suppressed")  # the file beside the arm's
    assert np.allclose(again.closed_loop, zsup.closed_loop, rtol=1e-9, atol=1e-12)


def test_ideal_drive_is_refused(adam_pipeline, experiments):
    exp = dataclasses.replace(experiments["z-suppressed"], drive=Drive.ideal())
    with pytest.raises(LinearizationError, match="drive.type: ideal"):
        linearize_experiment(adam_pipeline, exp)


@pytest.mark.slow
def test_cli_linearize(tmp_path, capsys):
    from modelgen.cli import main

    out = tmp_path / "lin"
    assert main(["linearize", str(ARM), "--experiment", "z-suppressed", "--out",
                 str(out)]) == 0
    text = capsys.readouterr().out
    assert "stable: spectral radius" in text and "damping" in text.lower()
    assert (out / "linear.npz").is_file() and (out / "linear.mat").is_file()
    (out / "linear.npz").write_bytes(b"a user's file")
    assert main(["linearize", str(ARM), "--experiment", "z-suppressed", "--out",
                 str(out)]) == 2
    assert "linear.npz" in capsys.readouterr().err
    assert main(["linearize", str(ARM), "--experiment", "nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no experiment named nope" in err and len(err.strip().splitlines()) == 1
    assert main(["linearize", str(ARM), "--experiment", "z", "--set", "K_v=128", "--set",
                 "period=0.02", "--out", str(tmp_path / "bad")]) == 0
    assert "unstable: spectral radius 1.1" in capsys.readouterr().out
    data = np.load(tmp_path / "bad" / "linear.npz")
    assert float(data["gain_period"]) == 0.02 and np.all(data["gain_K_v"] == 128)
    for item, message in (("K_w=1", "--set: unknown key 'K_w'"),
                          ("period=0", "--set period: expected a positive period")):
        assert main(["linearize", str(ARM), "--experiment", "z", "--set", item, "--out",
                     str(tmp_path / "bad")]) == 2
        assert message in capsys.readouterr().err


def test_the_loop_on_another_plant_predicts_its_run(adam_pipeline, experiments):
    """linearize with a plant other than the controller's model (ADAM in the beam field,
    sensed by name): the same model as plant gives the same poles as none; the beam plant's
    closed loop predicts a short nonlinear run of the mapped controller on that plant."""
    from modelgen.model.derive import derive
    from modelgen.model.fields.registry import arm_with_field
    from modelgen.sim.plant_model import MappedController, sensor_map

    exp = experiments["z-suppressed"]
    same = linearize_experiment(adam_pipeline, exp, plant=(adam_pipeline.model, sensor_map(
        adam_pipeline.arm, adam_pipeline.arm)))
    plain = linearize_experiment(adam_pipeline, exp)
    np.testing.assert_allclose(np.sort_complex(same.eigenvalues),
                               np.sort_complex(plain.eigenvalues), atol=1e-9)
    beam = derive(arm_with_field(adam_pipeline.arm, "beam"))
    sensors = sensor_map(adam_pipeline.arm, beam.arm)
    lin = linearize_experiment(adam_pipeline, exp, plant=(beam, sensors))
    assert lin.stable and lin.state_names[:beam.n] == tuple(beam.coordinates)
    op = lin.operating_point
    law = adam_pipeline.law.with_overrides(exp.gain_overrides)
    dq = np.zeros(beam.n)
    dq[beam.coordinates.index("dz5")] = 2e-7
    dq[beam.coordinates.index("theta2")] = 2e-6
    steps = 30
    result = simulate(beam, MappedController(ReferenceController(law), sensors),
                      wall=exp.wall, drive=exp.drive, duration=op.t + steps * exp.period,
                      period=exp.period, reference=ConstantReference(tuple(op.p_d), op.f_d),
                      initial_state=State(op.q + dq, np.zeros(beam.n)), start_time=op.t,
                      rtol=1e-10, atol=1e-14)
    x = np.r_[dq, np.zeros(beam.n)]
    predicted = [x]
    for _ in range(steps):
        x = lin.closed_loop @ x
        predicted.append(x)
    predicted = np.array(predicted)[:, :beam.n]
    simulated = result.q - op.q
    err = np.abs(predicted - simulated).max(axis=0) / np.abs(predicted).max(axis=0)
    assert err.max() < 0.02, dict(zip(beam.coordinates, err, strict=True))
