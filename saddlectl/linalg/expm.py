"""Matrix exponential of a stack of small matrices, batched (used by Floquet and Riccati solvers)."""

from __future__ import annotations

import numpy as np

_PADE13 = np.array([
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0,
])
_THETA13 = 5.371920351148152


def expm_batch(A: np.ndarray) -> np.ndarray:
    """Matrix exponential of a stack ``(K, d, d)``: scaling and squaring with the [13/13] Padé
    approximant (Higham, SIAM J. Matrix Anal. Appl. 26 (2005) 1179–1193), per-matrix scaling.

    Written with batched numpy products/solves instead of :func:`scipy.linalg.expm`, whose
    per-matrix LAPACK calls are slow under a contended multithreaded OpenBLAS.
    """
    K, d, _ = A.shape
    if K == 0:
        return A.copy()
    nrm = np.max(np.sum(np.abs(A), axis=1), axis=1)  # 1-norm of each matrix
    with np.errstate(divide="ignore"):
        s = np.where(nrm > _THETA13, np.ceil(np.log2(np.maximum(nrm, 1e-300) / _THETA13)), 0)
    s = s.astype(int)
    A = A / (2.0 ** s)[:, None, None]
    b = _PADE13
    eye = np.eye(d)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2)
             + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 \
        + b[0] * eye
    Rm = np.linalg.solve(V - U, V + U)
    smax = int(s.max())
    for i in range(smax):
        sel = s > i
        if np.all(sel):
            Rm = Rm @ Rm
        else:
            Rm[sel] = Rm[sel] @ Rm[sel]
    return Rm
