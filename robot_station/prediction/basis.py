"""Normalised Gaussian radial basis functions on the phase z in [0, 1] (METHOD.md, "Basis").

phi_i(z) = b_i(z) / sum_j b_j(z),  b_i(z) = exp(-(z - c_i)^2 / (2 h)),  c = linspace(-2h, 1 + 2h, m),  h = 1 / m^2.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rbf_width", "rbf_centres", "rbf_basis"]


def rbf_width(n_basis: int) -> float:
    """The variance h = 1 / m^2 of every basis function [phase^2]."""
    return 1.0 / float(n_basis) ** 2


def rbf_centres(n_basis: int) -> np.ndarray:
    """Centres c_i, shape (m,), spread slightly beyond [0, 1] so both ends are covered evenly."""
    h = rbf_width(n_basis)
    return np.linspace(-2.0 * h, 1.0 + 2.0 * h, n_basis)


def rbf_basis(z: np.ndarray | float, n_basis: int) -> np.ndarray:
    """Normalised basis Phi(z).

    Args:
        z: phase values, any shape (...), normally in [0, 1] (values outside are evaluated as given).
        n_basis: number m of basis functions.

    Returns:
        shape (..., m); every row sums to 1.
    """
    zz = np.asarray(z, dtype=np.float64)[..., None]
    d = zz - rbf_centres(n_basis)
    logb = -(d * d) / (2.0 * rbf_width(n_basis))
    # subtract the row max before exp: far outside [0, 1] every raw activation underflows to 0
    logb -= logb.max(axis=-1, keepdims=True)
    b = np.exp(logb)
    return b / b.sum(axis=-1, keepdims=True)
