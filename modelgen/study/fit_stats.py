"""What every fit shares: the identifiability check and the correlations of a covariance."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .fit_keys import FitError

#: A scaled Jacobian's singular value below this fraction of the largest is a null direction.
SINGULAR_TOLERANCE = 1e-6
#: Two keys correlated beyond this in magnitude cannot be told apart by the data.
MAX_CORRELATION = 0.999
#: The most model evaluations (residuals and Jacobians) one least-squares run may take.
MAX_EVALUATIONS = 60


def check_identifiable(jac: np.ndarray, names: Sequence[str], where: str) -> None:
    """Refuse (:class:`FitError` naming two keys) when the columns of ``jac`` (N, p) are
    dependent or correlated beyond :data:`MAX_CORRELATION`; a key that moves nothing is
    named alone."""
    norms = np.linalg.norm(jac, axis=0)
    for name, norm in zip(names, norms, strict=True):
        if not norm > 0:
            raise FitError(f"{where}: {name} does not change any fitted frequency or damping "
                           "ratio: the data cannot identify it")
    scaled = jac / norms
    _, sv, vt = np.linalg.svd(scaled, full_matrices=True)
    sv = np.concatenate([sv, np.zeros(len(names) - len(sv))])
    if sv[-1] < SINGULAR_TOLERANCE * sv[0]:
        null = np.abs(vt[-1])
        a, b = sorted(np.argsort(null)[-2:])
        raise FitError(f"{where}: the data cannot separate {names[a]} and {names[b]} (they "
                       "change the measured modes only together: singular value "
                       f"{sv[-1] / sv[0]:.1e} of the largest); fit one of them, or add "
                       "modes or postures that tell them apart")
    corr = correlation(np.linalg.inv(scaled.T @ scaled))
    np.fill_diagonal(corr, 0.0)
    a, b = np.unravel_index(int(np.argmax(np.abs(corr))), corr.shape)
    if abs(corr[a, b]) > MAX_CORRELATION:
        a, b = sorted((int(a), int(b)))
        raise FitError(f"{where}: the data cannot separate {names[a]} and {names[b]} "
                       f"(correlation {corr[a, b]:+.5f}); fit one of them, or add modes or "
                       "postures that tell them apart")


def correlation(cov: np.ndarray) -> np.ndarray:
    """The correlation matrix of the covariance ``cov`` (p, p)."""
    d = np.sqrt(np.diag(cov))
    return cov / np.outer(d, d)


__all__ = ["MAX_CORRELATION", "MAX_EVALUATIONS", "SINGULAR_TOLERANCE", "check_identifiable",
           "correlation"]
