"""Gauss–Newton uncertainties and identifiability at a least-squares optimum.

With r(θ) the weighted residual vector and J = ∂r/∂θ at the optimum, the covariance of θ is

    C = s² (Jᵀ J)⁻¹,

s² = 1 when every curve states its σ (and the loss is plain least squares), otherwise the
reduced χ² Σ r²/(N − P) (the σ were a default guess, or the Huber loss rescaled them).

θ holds the logarithms of the friction parameters (and the nuisance parameters in their
own units), so J's columns are the physical Jacobian's columns scaled by the parameter
values: the SVD of J is the scale-free identifiability analysis. A right-singular vector
whose singular value is below ``NULL_RATIO`` times the largest is a null (or degenerate)
direction; a parameter with more than ``NULL_WEIGHT`` of its unit vector's weight in those
directions is reported not identifiable (stderr None), and the covariance of the others is
computed with it held fixed. Standard errors of the physical parameters follow from the
log ones to first order: σ_p = p σ_{log p}.
"""

from __future__ import annotations

import numpy as np

#: Singular value ratio σ_i/σ_max below which a direction counts as null. The exact
#: solver's derivatives are accurate to ~1e-10 relative (tolerances 1e-10/1e-12), and an
#: exactly absent parameter (F0 in slip velocities) gives ratios ~1e-12 or below; a
#: genuinely determined direction of the synthetic sets has ratios above 1e-5.
NULL_RATIO = 1e-8
#: Fraction of a parameter's squared unit vector in the null space above which it is
#: reported not identifiable.
NULL_WEIGHT = 1e-2


def gauss_newton(J, r, names, values, n_params, *, sigma_known: bool):
    """Standard errors, correlations and identifiability from the Jacobian at the optimum.

    Args:
        J: (N, P) Jacobian of the weighted residuals w.r.t. θ (the first ``n_params``
            columns: log friction parameters; the rest: nuisance parameters).
        r: (N,) weighted residuals at the optimum.
        names: names of the first ``n_params`` columns.
        values: their physical values.
        n_params: number of friction parameters (columns reported).
        sigma_known: whether s² = 1 (σ stated for every curve, least-squares loss).

    Returns:
        dict with ``stderr`` (name -> float or None), ``identifiable`` (name -> bool),
        ``correlation`` (name -> name -> float or None), ``s2``, ``dof``,
        ``singular_values`` (relative, descending) and ``null_directions`` (list of dicts
        name -> component, friction-parameter components of each null vector).
    """
    J = np.asarray(J, float)
    r = np.asarray(r, float)
    keep = np.any(J != 0, axis=1) | (r != 0)
    J, r = J[keep], r[keep]
    N, P = J.shape
    dof = max(N - P, 1)
    s2 = 1.0 if sigma_known else float(r @ r) / dof
    _, S, Vt = np.linalg.svd(J, full_matrices=True)
    S_full = np.zeros(P)
    S_full[: S.size] = S
    smax = S_full[0] if S_full[0] > 0 else 1.0
    rel = S_full / smax
    null = rel < NULL_RATIO
    null_weight = np.sum(Vt[null] ** 2, axis=0) if np.any(null) else np.zeros(P)
    ident = null_weight <= NULL_WEIGHT
    cov = np.full((P, P), np.nan)
    idx = np.flatnonzero(ident)
    if idx.size:
        _, S2, Vt2 = np.linalg.svd(J[:, idx], full_matrices=False)
        ok = S2 > NULL_RATIO * S2[0]
        inv = (Vt2[ok].T / S2[ok] ** 2) @ Vt2[ok]
        cov[np.ix_(idx, idx)] = s2 * inv
    names = list(names)
    values = np.asarray(values, float)
    stderr, identifiable, corr = {}, {}, {}
    for j, name in enumerate(names):
        identifiable[name] = bool(ident[j])
        stderr[name] = float(values[j] * np.sqrt(cov[j, j])) if ident[j] else None
    for j, a in enumerate(names):
        corr[a] = {}
        for m, b in enumerate(names):
            if ident[j] and ident[m]:
                corr[a][b] = float(cov[j, m] / np.sqrt(cov[j, j] * cov[m, m]))
            else:
                corr[a][b] = None
    null_dirs = [
        {name: float(Vt[i, j]) for j, name in enumerate(names)} for i in np.flatnonzero(null)
    ]
    return dict(
        stderr=stderr,
        identifiable=identifiable,
        correlation=corr,
        s2=s2,
        dof=dof,
        singular_values=[float(x) for x in rel],
        null_directions=null_dirs,
    )
