"""Sensors in the loop: the controller fed what the arm's sensors would read, through the
estimator, instead of the plant's state (:class:`SensedController`), as an experiment's
``sensors:`` section asks (:mod:`modelgen.sim.sensed_options`).

Every sample the plant's joint angles, deflections and contact force become readings: the
gauges' ``h(q)`` (:mod:`modelgen.model.measurement`) plus an offset the estimator does not know
(``gauge_offset``) and seeded Gaussian noise of the description's standard deviations times
``noise``; the encoders quantised to their counts (or with their noise); the force sensor's
``f_n (R_ee^T n)`` with noise, through its first-order filter (discretised at the period,
``y <- b y + (1 - b) raw``, ``b = exp(-2 pi f_c T)``); with ``delay`` every reading a sample
late. The estimator (the emitted Python one when the emitted Python controller is in the loop
and the arm's estimator is asked for, else :class:`~modelgen.control.estimator.
ReferenceEstimator`, equal to it to 1e-12) turns them into the angles, deflections and force
the controller steps on.
Without the section an experiment runs today's full-state loop.
"""

from __future__ import annotations

import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..control.estimator import (
    Estimate,
    ReferenceEstimator,
    design_estimator,
    force_coefficients,
)
from ..control.law import ControlLaw
from .sensed_options import SensedOptions


class EmittedPythonEstimator:
    """The emitted Python estimator (``<arm>_estimator.py``) behind the reference's
    interface (``reset()``, ``step(gauges, encoders, force) -> Estimate``)."""

    def __init__(self, path: Path) -> None:
        from .controllers import load_emitted_python

        self.estimator = load_emitted_python(path).Estimator()

    def reset(self) -> None:
        self.estimator.reset()

    def step(self, gauges: Any, encoders: Any, force: Any) -> Estimate:
        status = int(self.estimator.step(gauges, encoders, force))
        o = self.estimator.outputs
        return Estimate(np.array(o.theta, dtype=float), np.array(o.theta_dot, dtype=float),
                        np.array(o.e, dtype=float), np.array(o.e_dot, dtype=float),
                        float(o.f_n), status)


class SensedController:
    """``controller`` stepping on the estimator's output (module docstring). ``name`` seeds
    the noise with ``options.seed``. With ``emitted`` (the folder of the emitted Python) the
    emitted estimator runs when it is the one asked for (the arm's, at the arm's period),
    else the reference."""

    def __init__(self, controller: Any, law: ControlLaw, options: SensedOptions,
                 name: str = "", emitted: Path | None = None) -> None:
        from ..model.measurement import measurement_model

        self.controller = controller
        self.options = options
        self.design = design_estimator(law, options.estimator)
        self.coefficients = force_coefficients(law, self.design)
        path = None if emitted is None else emitted / f"{law.model.arm.name}_estimator.py"
        same_period = law.settings is None or float(law.gains.period) == law.settings.period
        if path is not None and path.is_file() and same_period and \
                self.design.kind == law.model.arm.sensors.estimator:
            self.estimator: Any = EmittedPythonEstimator(path)
        else:
            self.estimator = ReferenceEstimator(self.design, self.coefficients)
        self.mm = measurement_model(law.model.arm)
        self.nj = law.model.n_joints
        force = law.model.arm.sensors.force
        self.force_b = math.exp(-2.0 * math.pi * force.cutoff * self.design.period) \
            if force else 0.0
        self.seed = (zlib.crc32(name.encode()) + options.seed) % 2**32
        self.last: Any = None
        self._restart()

    def _restart(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.estimator.reset()
        self.filtered: np.ndarray | None = None
        self.pending: tuple | None = None

    def reset(self, theta: Any = None, e: Any = None) -> None:
        """Restart the sensors (the noise from its seed) and the estimator, and reset the
        controller."""
        self._restart()
        self.controller.reset(theta, e)

    def readings(self, theta: np.ndarray, e: np.ndarray, f_n: float) -> tuple:
        """The sensors' readings at the plant's state: (gauges, encoders, force)."""
        mm, opt = self.mm, self.options
        q = np.concatenate([theta, e])
        G, nenc = mm.n_gauges, len(mm.encoder_index)
        noise = opt.noise * mm.noise * self.rng.standard_normal(mm.n_readings)
        gauges = mm.gauge_readings(q) + opt.gauge_offset + noise[:G]
        enc = q[list(mm.encoder_index)]
        res = mm.encoder_resolution
        quantised = np.where(res > 0, np.round(enc / np.where(res > 0, res, 1.0)) * res,
                             enc + noise[G:G + nenc])
        raw = f_n * self.coefficients(q) + noise[G + nenc:]
        self.filtered = raw if self.filtered is None else \
            self.force_b * self.filtered + (1.0 - self.force_b) * raw
        return gauges, quantised, self.filtered.copy()

    def step(self, t: float, theta: np.ndarray, e: np.ndarray, f_n: float, p_d: np.ndarray,
             f_d: float) -> np.ndarray:
        now = self.readings(np.asarray(theta, float), np.asarray(e, float), float(f_n))
        used = now
        if self.options.delay:
            used, self.pending = (self.pending or now), now
        est = self.estimator.step(*used)
        self.last = est
        if est.status < 0:     # a reading that is not finite: hold still
            return np.zeros(self.nj)
        return self.controller.step(t, est.theta, est.e, est.f_n, p_d, f_d)


__all__ = ["EmittedPythonEstimator", "SensedController"]
