"""numba kernels of the periodic Schur decomposition (used by :mod:`saddlectl.linalg.periodic_schur`).

Entry points (compiled lazily on first call, cached on disk): ``periodic_hessenberg_inplace``,
``periodic_qr_inplace``, ``block_product``, ``standardize_2x2``. They expect C-contiguous float64
arrays ``T, Q`` of shape ``(K, n, n)`` and Python/int64 integers. Integer constants are passed to
the helpers through int64 variables (``z = K - K``) so that numba does not compile extra
literal-typed specialisations.
"""

import math

import numba as nb
import numpy as np

_EPS = float(np.finfo(np.float64).eps)


@nb.njit(nogil=True)
def _larfg(x, m, v):
    """Householder reflector I - tau v v^T (v[0] = 1) mapping x[:m] to beta e_1.

    x is not modified. Works on x / max|x| so that tiny (subnormal) or huge vectors are safe.
    """
    amax = 0.0
    for i in range(m):
        a = abs(x[i])
        if a > amax:
            amax = a
    v[0] = 1.0
    for i in range(1, m):
        v[i] = 0.0
    if amax == 0.0:
        return 0.0, x[0]
    alpha = x[0] / amax
    ssq = 0.0
    for i in range(1, m):
        t = x[i] / amax
        ssq += t * t
    if ssq == 0.0:
        return 0.0, x[0]
    beta = -math.copysign(math.sqrt(alpha * alpha + ssq), alpha)
    tau = (beta - alpha) / beta
    f = 1.0 / (alpha - beta)
    for i in range(1, m):
        v[i] = (x[i] / amax) * f
    return tau, beta * amax


@nb.njit(nogil=True)
def _left(T, k, v, tau, r0, m, c0, c1):
    """T[k][r0:r0+m, c0:c1] <- (I - tau v v^T) T[k][r0:r0+m, c0:c1]."""
    if tau == 0.0:
        return
    for c in range(c0, c1):
        s = 0.0
        for i in range(m):
            s += v[i] * T[k, r0 + i, c]
        s *= tau
        for i in range(m):
            T[k, r0 + i, c] -= s * v[i]


@nb.njit(nogil=True)
def _right(T, k, v, tau, c0, m, r0, r1):
    """T[k][r0:r1, c0:c0+m] <- T[k][r0:r1, c0:c0+m] (I - tau v v^T)."""
    if tau == 0.0:
        return
    for r in range(r0, r1):
        s = 0.0
        for i in range(m):
            s += T[k, r, c0 + i] * v[i]
        s *= tau
        for i in range(m):
            T[k, r, c0 + i] -= s * v[i]


@nb.njit(cache=True, nogil=True)
def periodic_hessenberg_inplace(T, Q):
    """Reduce T (K, n, n) in place: T[k] upper triangular (k < K-1), T[K-1] Hessenberg.

    Q must hold identities on entry; on exit T[k] = Q[k+1]^T A[k] Q[k]. Column j is finished in
    every factor before column j+1 is touched (O(K n^3)): the reflector that clears column j of
    T[k] below the diagonal acts on rows j.. of T[k] and columns j.. of T[k+1]; the one that
    clears column j of T[K-1] below the subdiagonal acts on rows j+1.. and on columns j+1.. of
    T[0], leaving the finished columns alone.
    """
    K = T.shape[0]
    n = T.shape[1]
    h = K - 1
    x = np.empty(n)
    v = np.empty(n)
    z = K - K  # int64 zero (avoids literal-typed specialisations of the helpers)
    for j in range(n - 1):
        m = n - j
        for k in range(K - 1):
            for i in range(m):
                x[i] = T[k, j + i, j]
            tau, beta = _larfg(x, m, v)
            _left(T, k, v, tau, j, m, j + 1, n)
            T[k, j, j] = beta
            for i in range(1, m):
                T[k, j + i, j] = 0.0
            _right(T, k + 1, v, tau, j, m, z, n)
            _right(Q, k + 1, v, tau, j, m, z, n)
        if j < n - 2:
            mm = n - j - 1
            for i in range(mm):
                x[i] = T[h, j + 1 + i, j]
            tau, beta = _larfg(x, mm, v)
            _left(T, h, v, tau, j + 1, mm, j + 1, n)
            T[h, j + 1, j] = beta
            for i in range(1, mm):
                T[h, j + 1 + i, j] = 0.0
            _right(T, z, v, tau, j + 1, mm, z, n)
            _right(Q, z, v, tau, j + 1, mm, z, n)


@nb.njit(nogil=True)
def _chase(T, Q, j, nr, x, rmax, v, w):
    """Apply the reflector mapping x[:nr] to beta e_1 at rows/cols j..j+nr-1 of position 0
    (left on the quasi-triangular factor T[K-1], right on T[0]) and chase the fill through the
    triangular factors T[0..K-2] back to T[K-1] (right-multiplied, rows < rmax).

    Returns beta.
    """
    K = T.shape[0]
    n = T.shape[1]
    h = K - 1
    z = K - K
    tau, beta = _larfg(x, nr, v)
    _left(T, h, v, tau, j, nr, j, n)
    if K == 1:
        _right(T, z, v, tau, j, nr, z, rmax)
    else:
        _right(T, z, v, tau, j, nr, z, j + nr)
    _right(Q, z, v, tau, j, nr, z, n)
    for k in range(K - 1):
        for c in range(nr - 1):
            mm = nr - c
            for i in range(mm):
                w[i] = T[k, j + c + i, j + c]
            tau2, beta2 = _larfg(w, mm, v)
            _left(T, k, v, tau2, j + c, mm, j + c + 1, n)
            T[k, j + c, j + c] = beta2
            for i in range(1, mm):
                T[k, j + c + i, j + c] = 0.0
            if k + 1 == h:
                _right(T, k + 1, v, tau2, j + c, mm, z, rmax)
            else:
                _right(T, k + 1, v, tau2, j + c, mm, z, j + nr)
            _right(Q, k + 1, v, tau2, j + c, mm, z, n)
    return beta


@nb.njit(nogil=True)
def _tri_product(T, r0, P):
    """Scaled product of the m x m diagonal blocks at r0 of the triangular factors T[0..K-2].

    P (m x m) receives prod / exp(logscale) (max |entry| = 1 unless zero); returns logscale.
    """
    K = T.shape[0]
    m = P.shape[0]
    for a in range(m):
        for b in range(m):
            P[a, b] = 1.0 if a == b else 0.0
    ls = 0.0
    tmp = np.empty((m, m))
    for k in range(K - 1):
        for a in range(m):
            for b in range(m):
                s = 0.0
                for c in range(a, b + 1):  # both upper triangular
                    s += T[k, r0 + a, r0 + c] * P[c, b]
                tmp[a, b] = s if a <= b else 0.0
        mx = 0.0
        for a in range(m):
            for b in range(m):
                if abs(tmp[a, b]) > mx:
                    mx = abs(tmp[a, b])
        if mx == 0.0:
            for a in range(m):
                for b in range(m):
                    P[a, b] = 0.0
            return ls
        ls += math.log(mx)
        for a in range(m):
            for b in range(m):
                P[a, b] = tmp[a, b] / mx
    return ls


@nb.njit(cache=True, nogil=True)
def block_product(T, r0, m, B):
    """Scaled product T[K-1] ... T[0] restricted to the m x m diagonal block at r0 (m = 1, 2).

    B receives product / exp(logscale); returns logscale.
    """
    K = T.shape[0]
    h = K - 1
    P = np.empty((m, m))
    ls = _tri_product(T, r0, P)
    mx = 0.0
    for a in range(m):
        for b in range(m):
            if abs(T[h, r0 + a, r0 + b]) > mx:
                mx = abs(T[h, r0 + a, r0 + b])
    if mx == 0.0:
        mx = 1.0
    for a in range(m):
        for b in range(m):
            s = 0.0
            for c in range(m):
                s += T[h, r0 + a, r0 + c] / mx * P[c, b]
            B[a, b] = s
    return ls + math.log(mx)


@nb.njit(nogil=True)
def _small_sub(T, i):
    h = T.shape[0] - 1
    n = T.shape[1]
    tst = abs(T[h, i - 1, i - 1]) + abs(T[h, i, i])
    if tst == 0.0:
        for a in range(n):
            for b in range(n):
                tst += abs(T[h, a, b])
    return abs(T[h, i, i - 1]) <= _EPS * tst


@nb.njit(nogil=True)
def _split_2x2(T, Q, i, maxit, x, v, w):
    """Try to split the 2x2 block at rows i, i+1 if its eigenvalues are real.

    Returns 1 if the block was split (two 1x1 blocks), 2 if it stays a 2x2 block.
    """
    h = T.shape[0] - 1
    B = np.empty((2, 2))
    P = np.empty((2, 2))
    for _ in range(maxit):
        if _small_sub(T, i + 1):
            T[h, i + 1, i] = 0.0
            return 1
        block_product(T, i, 2, B)
        p = 0.5 * (B[0, 0] - B[1, 1])
        disc = p * p + B[0, 1] * B[1, 0]
        if disc < 0.0:
            return 2
        mean = 0.5 * (B[0, 0] + B[1, 1])
        big = mean + math.copysign(math.sqrt(disc), p) if p != 0.0 else mean + math.sqrt(disc)
        det = B[0, 0] * B[1, 1] - B[0, 1] * B[1, 0]
        shift = det / big if big != 0.0 else 0.0
        # first column of (M - shift I) with the same scaling as B
        _tri_product(T, i, P)
        mx = max(abs(T[h, i, i]), abs(T[h, i, i + 1]), abs(T[h, i + 1, i]), abs(T[h, i + 1, i + 1]))
        if mx == 0.0:
            mx = 1.0
        x[0] = P[0, 0] * T[h, i, i] / mx - shift
        x[1] = P[0, 0] * T[h, i + 1, i] / mx
        if x[0] == 0.0 and x[1] == 0.0:
            return 2
        _chase(T, Q, i, i - i + 2, x, i + 2, v, w)
    if _small_sub(T, i + 1):
        T[h, i + 1, i] = 0.0
        return 1
    return 2


@nb.njit(nogil=True)
def _double_shift_vector(T, l, hi, exceptional, x):
    """First column (rows l..l+2) of (M - s1)(M - s2) for the window product M, scaled.

    The shifts are the eigenvalues of the trailing 2x2 block of the window product (both equal
    to the one closer to the last diagonal entry if they are real, as in LAPACK's dlahqr). The
    polynomial is evaluated in the factored form with the shifts subtracted from the diagonal
    first, which avoids the cancellation of the trace/determinant form when the window is close
    to a multiple of the identity. Leading and trailing partial products carry separate log
    scales which are reconciled before subtraction, so nothing over/underflows.
    """
    h = T.shape[0] - 1
    P2 = np.empty((2, 2))
    P3 = np.empty((3, 3))
    sP = _tri_product(T, l, P2)
    sQ = _tri_product(T, hi - 2, P3)
    hs = 0.0
    for a in range(l, hi + 1):
        for b in range(max(l, a - 1), hi + 1):
            if abs(T[h, a, b]) > hs:
                hs = abs(T[h, a, b])
    if hs == 0.0:
        hs = 1.0
    # leading part of the window product (scale hs * exp(sP)); R = P2 upper triangular
    h00 = T[h, l, l] / hs
    h01 = T[h, l, l + 1] / hs
    h10 = T[h, l + 1, l] / hs
    h11 = T[h, l + 1, l + 1] / hs
    h21 = T[h, l + 2, l + 1] / hs
    m00 = h00 * P2[0, 0]
    m10 = h10 * P2[0, 0]
    m01 = h00 * P2[0, 1] + h01 * P2[1, 1]
    m11 = h10 * P2[0, 1] + h11 * P2[1, 1]
    m21 = h21 * P2[1, 1]
    # trailing 2x2 of the window product (scale hs * exp(sQ)): Hhat[hi-1:hi+1, hi-2:hi+1] P3[:, 1:]
    b00 = 0.0
    b01 = 0.0
    b10 = 0.0
    b11 = 0.0
    for c in range(3):
        b00 += T[h, hi - 1, hi - 2 + c] / hs * P3[c, 1]
        b01 += T[h, hi - 1, hi - 2 + c] / hs * P3[c, 2]
        b10 += T[h, hi, hi - 2 + c] / hs * P3[c, 1]
        b11 += T[h, hi, hi - 2 + c] / hs * P3[c, 2]
    # common scale
    Lm = max(sP, sQ)
    fl = math.exp(sP - Lm)
    ft = math.exp(sQ - Lm)
    m00 *= fl
    m10 *= fl
    m01 *= fl
    m11 *= fl
    m21 *= fl
    b00 *= ft
    b01 *= ft
    b10 *= ft
    b11 *= ft
    if exceptional:
        sc = abs(b10) + abs(b11) + abs(b00)
        if sc == 0.0:
            sc = 1.0
        sr = 0.75 * sc + b11
        si = math.sqrt(0.4375) * sc
        cplx = True
    else:
        p = 0.5 * (b00 - b11)
        bc = b01 * b10
        disc = p * p + bc
        if disc >= 0.0:
            z = p + math.copysign(math.sqrt(disc), p)
            s1 = b11 + z
            s2 = b11 - bc / z if z != 0.0 else b11
            sr = s1 if abs(s1 - b11) <= abs(s2 - b11) else s2
            si = 0.0
            cplx = False
        else:
            sr = b11 + p
            si = math.sqrt(-disc)
            cplx = True
    d0 = m00 - sr
    if cplx:
        x[0] = d0 * d0 + si * si + m01 * m10
    else:
        x[0] = d0 * d0 + m01 * m10
    x[1] = m10 * (d0 + (m11 - sr))
    x[2] = m10 * m21
    if x[0] == 0.0 and x[1] == 0.0 and x[2] == 0.0:
        x[0] = 1.0


@nb.njit(cache=True, nogil=True)
def periodic_qr_inplace(T, Q, maxit):
    """Periodic QR iterations on a periodic Hessenberg form (in place).

    Returns (status, sizes) with status 0 on success, -1 if the budget was exhausted, and sizes[i]
    the size (1 or 2) of the diagonal block starting at row i (0 for rows inside a block).
    """
    K = T.shape[0]
    n = T.shape[1]
    h = K - 1
    sizes = np.zeros(n, dtype=np.int64)
    x = np.empty(3)
    v = np.empty(3)
    w = np.empty(3)
    hi = n - 1
    its = 0
    total = 0
    while hi >= 0:
        l = hi
        while l > 0:
            if _small_sub(T, l):
                T[h, l, l - 1] = 0.0
                break
            l -= 1
        if l == hi:
            sizes[hi] = 1
            hi -= 1
            its = 0
            continue
        if l == hi - 1:
            r = _split_2x2(T, Q, l, maxit - maxit + 12, x, v, w)
            if r == 1:
                sizes[l] = 1
                sizes[hi] = 1
            else:
                sizes[l] = 2
            hi -= 2
            its = 0
            continue
        its += 1
        total += 1
        if total > maxit:
            return -1, sizes
        _double_shift_vector(T, l, hi, its % 11 == 10, x)
        for j in range(l, hi):
            nr = min(3, hi - j + 1)
            if j > l:
                for i in range(nr):
                    x[i] = T[h, j + i, j - 1]
            rmax = min(j + nr + 1, hi + 1)
            beta = _chase(T, Q, j, nr, x, rmax, v, w)
            if j > l:
                T[h, j, j - 1] = beta
                for i in range(1, nr):
                    T[h, j + i, j - 1] = 0.0
    return 0, sizes


@nb.njit(cache=True, nogil=True)
def standardize_2x2(T, Q, r):
    """Make the 2x2 diagonal block at rows r, r+1 upper triangular in T[0..K-2] (full in T[K-1]),
    then try to split it if its eigenvalues are real.

    Returns 1 if the block was split into two 1x1 blocks, 2 otherwise.
    """
    K = T.shape[0]
    n = T.shape[1]
    z = K - K
    two = z + 2
    x = np.empty(3)
    v = np.empty(3)
    w = np.empty(3)
    for k in range(K - 1):
        w[0] = T[k, r, r]
        w[1] = T[k, r + 1, r]
        tau, beta = _larfg(w, two, v)
        _left(T, k, v, tau, r, two, r + 1, n)
        T[k, r, r] = beta
        T[k, r + 1, r] = 0.0
        _right(T, k + 1, v, tau, r, two, z, r + 2)
        _right(Q, k + 1, v, tau, r, two, z, n)
    return _split_2x2(T, Q, r, z + 12, x, v, w)
