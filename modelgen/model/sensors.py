"""The ``sensors:`` section of an arm description: what the arm measures, sampled at the
controller's period (the format is documented in ``docs/arm-format.md``).

* :class:`StrainGauge`: a strain-gauge bridge on an elastic link, ``at`` [m] from the root of
  the link's elastic part, reading the bending strain of direction ``y`` or ``z`` (the fibre
  ``fibre`` [m] from the neutral axis on the side away from the deflection, in tension when
  the tip deflects that way) or, for ``torsion``, the 45-degree strain of the twist
  (half the surface shear strain); the reading is ``bridge_factor * strain + offset`` plus a
  noise of standard deviation ``noise`` [strain], and is out of range beyond ``range``;
* :class:`Encoder`: a joint encoder, quantised to ``counts_per_turn`` or read with a noise
  ``noise`` [rad or m];
* :class:`ForceSensor`: the wrist force sensor: the ``axes`` of the end-effector frame it
  reads, a noise ``noise`` [N] and a first-order low-pass filter of cut-off ``cutoff`` [Hz].

``estimator`` names the estimator emitted beside the step (``static`` or ``kalman``) and
``rate_cutoff`` [Hz] the cut-off of the static estimator's filtered difference. The section
changes neither the equations of motion nor the step (:meth:`Arm.mechanics
<modelgen.model.arm.Arm.mechanics>` leaves it out). What a gauge reads follows from the
link's field: :mod:`modelgen.model.fields.strain`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from .elements import ElasticLink, Element, Joint
from .reader import FieldReader, join
from .reader import kind as _kind

#: What a strain gauge reads: the bending strain of a direction, or the twist's.
GAUGE_DIRECTIONS = ("y", "z", "torsion")
#: The estimators the emission offers.
ESTIMATORS = ("static", "kalman")
#: The end-effector frame's axes a force sensor may read.
FORCE_AXES = ("x", "y", "z")
#: The most sensors of each kind a description may list (a bound on every loop over them).
MAX_SENSORS = 64
#: The most counts per turn an encoder may give (a 32-bit counter).
MAX_COUNTS = 2**32
#: A gauge's range when the description gives none [strain]: 1 %, beyond any metal's yield.
DEFAULT_GAUGE_RANGE = 0.01
#: The static estimator's rate cut-off when the description gives none [Hz].
DEFAULT_RATE_CUTOFF = 10.0


@dataclass(frozen=True)
class StrainGauge:
    """A strain-gauge bridge (module docstring): ``link`` the elastic link's name, ``at`` [m]
    from the root of its elastic part (0 <= at < elastic_length), ``direction`` one of
    :data:`GAUGE_DIRECTIONS`, ``fibre`` [m] the gauge's distance from the neutral axis,
    ``bridge_factor`` [-], ``noise`` and ``offset`` and ``range`` [strain]."""

    name: str
    link: str
    at: float
    direction: str
    fibre: float
    bridge_factor: float = 1.0
    noise: float = 0.0
    offset: float = 0.0
    range: float = DEFAULT_GAUGE_RANGE


@dataclass(frozen=True)
class Encoder:
    """A joint encoder: ``counts_per_turn`` (a revolute joint, quantised to 2 pi / counts
    [rad]) or ``noise`` [rad or m] (exactly one of the two is set)."""

    joint: str
    counts_per_turn: int | None = None
    noise: float | None = None

    @property
    def resolution(self) -> float | None:
        """The quantisation step [rad], None for an encoder given by its noise."""
        return 2.0 * math.pi / self.counts_per_turn if self.counts_per_turn else None


@dataclass(frozen=True)
class ForceSensor:
    """The wrist force sensor: the ``axes`` of the end-effector frame it reads, ``noise`` [N]
    per axis and its first-order filter's ``cutoff`` [Hz]."""

    axes: tuple[str, ...]
    noise: float
    cutoff: float


@dataclass(frozen=True)
class Sensors:
    """The ``sensors:`` section (empty when the description gives none)."""

    strain_gauges: tuple[StrainGauge, ...] = ()
    encoders: tuple[Encoder, ...] = ()
    force: ForceSensor | None = None
    estimator: str = "static"
    rate_cutoff: float = DEFAULT_RATE_CUTOFF

    @property
    def empty(self) -> bool:
        return not (self.strain_gauges or self.encoders or self.force)

    def to_dict(self) -> dict[str, Any] | None:
        """Plain data (None for an empty section)."""
        if self.empty:
            return None
        return {"strain_gauges": [asdict(g) for g in self.strain_gauges],
                "encoders": [asdict(e) for e in self.encoders],
                "force": asdict(self.force) if self.force else None,
                "estimator": self.estimator, "rate_cutoff": self.rate_cutoff}


_TOP_KEYS = {"strain_gauges", "encoders", "force", "estimator", "rate_cutoff"}
_GAUGE_KEYS = {"name", "link", "at", "direction", "fibre", "bridge_factor", "noise", "offset",
               "range"}
_ENCODER_KEYS = {"joint", "counts_per_turn", "noise"}
_FORCE_KEYS = {"axes", "noise", "cutoff"}


def read_sensors(r: FieldReader, value: Any, chain: Sequence[Element],
                 period: float | None) -> Sensors:
    """The typed ``sensors:`` section of an arm whose chain is ``chain`` (validated), its
    controller sampling at ``period`` [s] (None without a controller). Raises ``r``'s error
    naming the field."""
    if value is None or (isinstance(value, Mapping) and not value):
        return Sensors()
    d = r.mapping(value, "sensors", _TOP_KEYS)
    links = {e.name: e for e in chain if isinstance(e, ElasticLink)}
    joints = {e.name: e for e in chain if isinstance(e, Joint) and e.is_coordinate}
    gauges = tuple(_gauge(r, item, f"sensors.strain_gauges[{i}]", links)
                   for i, item in enumerate(_items(r, d.get("strain_gauges", []),
                                                   "sensors.strain_gauges")))
    names = [g.name for g in gauges]
    for i, name in enumerate(names):
        if name in names[:i] or name in links or name in joints:
            raise r.fail(f"sensors.strain_gauges[{i}].name",
                         f"{name!r} is already a name in the arm; every gauge needs its own")
    encoders = tuple(_encoder(r, item, f"sensors.encoders[{i}]", joints)
                     for i, item in enumerate(_items(r, d.get("encoders", []),
                                                     "sensors.encoders")))
    seen = [e.joint for e in encoders]
    for i, joint in enumerate(seen):
        if joint in seen[:i]:
            raise r.fail(f"sensors.encoders[{i}].joint", f"joint {joint!r} has two encoders")
    nyquist = 0.5 / period if period else None
    force = _force(r, d["force"], "sensors.force", nyquist) if "force" in d else None
    rate_cutoff = r.number(d.get("rate_cutoff", DEFAULT_RATE_CUTOFF), "sensors.rate_cutoff",
                           positive=True)
    if nyquist is not None and rate_cutoff >= nyquist:
        raise r.fail("sensors.rate_cutoff", f"{rate_cutoff:g} Hz must be below the "
                                            f"controller's Nyquist frequency {nyquist:g} Hz")
    return Sensors(strain_gauges=gauges, encoders=encoders, force=force,
                   estimator=r.choice(d.get("estimator", "static"), "sensors.estimator",
                                      ESTIMATORS),
                   rate_cutoff=rate_cutoff)


def _items(r: FieldReader, value: Any, path: str) -> list:
    if not isinstance(value, list):
        raise r.fail(path, f"must be a list, got {_kind(value)}")
    if len(value) > MAX_SENSORS:
        raise r.fail(path, f"lists {len(value)} sensors; at most {MAX_SENSORS}")
    return value


def _gauge(r: FieldReader, item: Any, path: str,
           links: Mapping[str, ElasticLink]) -> StrainGauge:
    d = r.mapping(item, path, _GAUGE_KEYS, {"name", "link", "at", "direction", "fibre"})
    p = lambda key: join(path, key)  # noqa: E731 - a local path builder
    link_name = r.text(d["link"], p("link"))
    if link_name not in links:
        known = ", ".join(links) or "none"
        raise r.fail(p("link"), f"{link_name!r} is not an elastic link of the chain "
                                f"(elastic links: {known})")
    link = links[link_name]
    direction = r.choice(d["direction"], p("direction"), GAUGE_DIRECTIONS)
    if direction == "torsion" and not link.twist:
        raise r.fail(p("direction"), f"link {link_name!r} has no twist coordinate "
                                     "('twist: true'), so a torsion gauge reads nothing")
    if direction != "torsion" and direction not in link.bending:
        raise r.fail(p("direction"), f"link {link_name!r} does not bend along {direction} "
                                     f"(bending: {', '.join(link.bending)})")
    at = r.number(d["at"], p("at"), non_negative=True)
    if at >= link.elastic_length:
        raise r.fail(p("at"), f"{at:g} m must be below the link's elastic length "
                              f"{link.elastic_length:g} m (measured from the elastic part's "
                              "root; the bending strain vanishes at the free end)")
    gauge = StrainGauge(
        name=r.name(d["name"], p("name")), link=link_name, at=at, direction=direction,
        fibre=r.number(d["fibre"], p("fibre"), positive=True),
        bridge_factor=r.number(d.get("bridge_factor", 1.0), p("bridge_factor"), positive=True),
        noise=r.number(d.get("noise", 0.0), p("noise"), non_negative=True),
        offset=r.number(d.get("offset", 0.0), p("offset")),
        range=r.number(d.get("range", DEFAULT_GAUGE_RANGE), p("range"), positive=True))
    if abs(gauge.offset) >= gauge.range:
        raise r.fail(p("offset"), f"{gauge.offset:g} is outside the gauge's range "
                                  f"{gauge.range:g}")
    return gauge


def _encoder(r: FieldReader, item: Any, path: str, joints: Mapping[str, Joint]) -> Encoder:
    d = r.mapping(item, path, _ENCODER_KEYS, {"joint"})
    p = lambda key: join(path, key)  # noqa: E731
    joint = r.text(d["joint"], p("joint"))
    if joint not in joints:
        raise r.fail(p("joint"), f"{joint!r} is not a moving joint (moving joints: "
                                 f"{', '.join(joints)})")
    if ("counts_per_turn" in d) == ("noise" in d):
        raise r.fail(path, "give 'counts_per_turn' or 'noise' [rad or m], exactly one")
    if "counts_per_turn" in d:
        if joints[joint].is_prismatic:
            raise r.fail(p("counts_per_turn"), f"{joint!r} is prismatic: give its encoder's "
                                               "'noise' [m] instead")
        return Encoder(joint, counts_per_turn=r.integer(d["counts_per_turn"],
                                                        p("counts_per_turn"), 2, MAX_COUNTS))
    return Encoder(joint, noise=r.number(d["noise"], p("noise"), non_negative=True))


def _force(r: FieldReader, value: Any, path: str, nyquist: float | None) -> ForceSensor:
    d = r.mapping(value, path, _FORCE_KEYS, {"axes", "noise", "cutoff"})
    p = lambda key: join(path, key)  # noqa: E731
    axes = d["axes"]
    if not isinstance(axes, list) or not axes or \
            not all(isinstance(a, str) and a in FORCE_AXES for a in axes) or \
            len(set(axes)) != len(axes):
        raise r.fail(p("axes"), "must be a list of distinct axes from 'x', 'y', 'z', got "
                                f"{_kind(axes)}")
    cutoff = r.number(d["cutoff"], p("cutoff"), positive=True)
    if nyquist is not None and cutoff >= nyquist:
        raise r.fail(p("cutoff"), f"{cutoff:g} Hz must be below the controller's Nyquist "
                                  f"frequency {nyquist:g} Hz")
    return ForceSensor(axes=tuple(axes), noise=r.number(d["noise"], p("noise"),
                                                        non_negative=True), cutoff=cutoff)
