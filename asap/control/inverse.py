"""The pseudo-inverse of laws (11) and (13), made robust to singular Jacobians.

Near a singularity of ``J`` (e.g. two pose grippers at equal angles with three
servoed nodes, where ``J_sp = J_sg J_gp(beta)`` loses rank), the plain
pseudo-inverse ``J^+ e`` grows like ``1/sigma_min``: a 1 mm error asks for
metres per second. :func:`damped_pinv` is the damped least-squares inverse
with variable damping (Nakamura and Hanafusa 1986; Maciejewski and Klein
1988): with the singular values ``sigma_i`` of J and a threshold
``eps = damping * sigma_max``,

* ``sigma_min >= eps``: no damping, exactly ``J^+`` (as :func:`numpy.linalg.pinv`);
* otherwise ``lambda^2 = eps^2 - sigma_min^2`` and ``J^# = sum_i sigma_i /
  (sigma_i^2 + lambda^2) v_i u_i^T``,

which is continuous in J (at the threshold ``lambda = 0``) and bounded:
``|J^# e| <= |e| / (2 eps)``. The threshold is relative to ``sigma_max``, so
it does not change when the whole problem is scaled (a change of length units
for position grippers). For pose grippers the rotation columns of J carry a
length (m/rad), and so does the paper's law (13) itself: ``J^+`` is the
minimum-norm command in the robot's units (m/s and rad/s).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["DAMPING", "damped_pinv"]

#: Default relative threshold: singular values below ``DAMPING * sigma_max`` are damped
#: (a Jacobian whose condition number exceeds 1000).
DAMPING = 1e-3


def damped_pinv(
    J: NDArray[np.float64], damping: float = DAMPING
) -> tuple[NDArray[np.float64], float]:
    """The singularity-robust pseudo-inverse of ``J`` and its condition ``sigma_min / sigma_max``.

    Used by laws (11) and (13), ``v = -K J^# e``.

    Parameters
    ----------
    J : numpy.ndarray
        ``(m, k)`` Jacobian, finite.
    damping : float, optional
        Relative threshold ``eps / sigma_max`` below which singular values are
        damped (0: the plain pseudo-inverse).

    Returns
    -------
    pinv : numpy.ndarray
        ``(k, m)`` inverse: ``numpy.linalg.pinv(J)`` when ``sigma_min >= damping *
        sigma_max``, the variably damped inverse otherwise (see the module).
    condition : float
        ``sigma_min / sigma_max`` over the ``min(m, k)`` singular values (0 for a zero J).
    """
    u, s, vt = np.linalg.svd(J, full_matrices=False)
    if s.size == 0 or s[0] == 0.0:
        return np.zeros((J.shape[1], J.shape[0])), 0.0
    smax, smin = float(s[0]), float(s[-1])
    eps = damping * smax
    if smin >= eps:
        # numpy.linalg.pinv's own arithmetic (its cut-off 1e-15 sigma_max cannot bite here)
        cutoff = 1e-15 * smax
        inv = np.divide(1.0, s, where=s > cutoff, out=np.zeros_like(s))
    else:
        lam2 = eps * eps - smin * smin
        inv = s / (s * s + lam2)
    return np.matmul(vt.T, np.multiply(inv[:, None], u.T)), smin / smax
