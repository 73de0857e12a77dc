"""An experiment's ``sensors:`` section (:class:`SensedOptions`, read by
:func:`read_sensed`): which estimator, how much noise, an unknown gauge offset and a
one-sample delay; the loop it asks for is :mod:`modelgen.sim.sensed`'s."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..model.reader import FieldReader, join
from ..model.sensors import ESTIMATORS

SENSED_KEYS = frozenset({"estimator", "noise", "gauge_offset", "delay", "seed"})


@dataclass(frozen=True)
class SensedOptions:
    """An experiment's ``sensors:`` section: the ``estimator`` (None: the arm's), the noise
    scale ``noise`` (0: off, 1: the description's), an unknown ``gauge_offset`` [strain]
    added to every gauge, a one-sample ``delay`` and the noise ``seed``."""

    estimator: str | None = None
    noise: float = 1.0
    gauge_offset: float = 0.0
    delay: bool = False
    seed: int = 0

    def text(self) -> str:
        """One line for reports."""
        return (f"estimator {self.estimator or 'of the arm'}, noise x{self.noise:g}, gauge "
                f"offset {self.gauge_offset:g}, delay {'1 sample' if self.delay else 'none'}, "
                f"seed {self.seed}")


def read_sensed(r: FieldReader, value: Any, path: str) -> SensedOptions:
    """The experiment's ``sensors:`` section at ``path`` (``r``'s error names the field)."""
    d = r.mapping(value, path, SENSED_KEYS)
    p = lambda key: join(path, key)  # noqa: E731 - a local path builder
    return SensedOptions(
        estimator=r.choice(d["estimator"], p("estimator"), ESTIMATORS) if "estimator" in d
        else None,
        noise=r.number(d.get("noise", 1.0), p("noise"), non_negative=True),
        gauge_offset=r.number(d.get("gauge_offset", 0.0), p("gauge_offset")),
        delay=r.boolean(d.get("delay", False), p("delay")),
        seed=r.integer(d.get("seed", 0), p("seed"), 0, 2**31 - 1))



__all__ = ["SENSED_KEYS", "SensedOptions", "read_sensed"]
