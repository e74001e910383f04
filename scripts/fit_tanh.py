"""Fit the coefficients of ``uuv_gym``'s ``tanh`` kernel (``src/kernels.rs``).

Below ``|x| = 0.625`` the kernel computes ``tanh x = x + x^3 p(z) / q(z)`` with
``z = x^2``, ``p`` of degree 2 and ``q`` monic of degree 3. This script fits ``p`` and
``q`` with mpmath (60 digits): a weighted least-squares fit of the linearised problem
``R(z) q(z) - p(z)``, ``R(z) = (tanh x - x) / x^3``, on 400 Chebyshev points, iterated
with the previous ``q`` as a divisor (Sanathanan-Koerner) and Lawson's reweighting
towards the minimax of the error relative to ``tanh x``. It prints the coefficients as
the kernel writes them (hex bit patterns), the fit's error, and the largest error in
ulp against the exact ``tanh`` (mpmath) of the kernel's double-precision evaluation
(Python floats are IEEE doubles with correctly rounded ``+ - * /``, no fused
multiply-add) on a random sample of each branch; the large branch
``1 - 2 / (e^{2|x|} + 1)`` uses Python's ``math.exp`` in place of the kernel's ``exp``.

Usage: ``python scripts/fit_tanh.py`` (mpmath needed; about 3 s).
"""
from __future__ import annotations

import math
import random

import mpmath as mp

mp.mp.dps = 60
T = mp.mpf("0.625")  # the kernel's TANH_SMALL
NP, NQ = 2, 3  # degree of p, degree of the monic q
M = 400  # fitting points
ITERATIONS = 60


def remainder(z: mp.mpf) -> mp.mpf:
    """R(z) = (tanh x - x) / x^3 with x = sqrt(z) (R(0) = -1/3)."""
    x = mp.sqrt(z)
    return (mp.tanh(x) - x) / x**3 if z > 0 else mp.mpf(-1) / 3


def poly(c: list[mp.mpf], z: mp.mpf, monic: bool) -> mp.mpf:
    """sum c_j z^j, plus z^len(c) when ``monic``."""
    out = sum((cj * z**j for j, cj in enumerate(c)), mp.mpf(0))
    return out + (z ** len(c) if monic else 0)


def fit() -> tuple[list[float], list[float], mp.mpf]:
    """The fitted (p, q) rounded to doubles, lowest degree first (q without its
    leading 1), and the fit's largest error relative to tanh x."""
    zs = [T**2 * (1 - mp.cos(mp.pi * (i + mp.mpf(0.5)) / M)) / 2 for i in range(M)]
    fs = [remainder(z) for z in zs]
    # tanh's error from an error e in R is x^3 e: relative to tanh x, w e.
    ws = [z * mp.sqrt(z) / mp.tanh(mp.sqrt(z)) for z in zs]
    lawson = [mp.mpf(1)] * M
    q_prev = [mp.mpf(1)] * M
    worst = mp.mpf(0)
    for it in range(ITERATIONS):
        rows, rhs = [], []
        for z, f, w, lw, qp in zip(zs, fs, ws, lawson, q_prev):
            sc = w * mp.sqrt(lw) / abs(qp)
            rows.append([sc * f * z**j for j in range(NQ)] + [-sc * z**j for j in range(NP + 1)])
            rhs.append(-sc * f * z**NQ)
        a, b = mp.matrix(rows), mp.matrix(rhs)
        u = mp.lu_solve(a.T * a, a.T * b)
        q, p = [u[j] for j in range(NQ)], [u[NQ + j] for j in range(NP + 1)]
        q_prev = [poly(q, z, True) for z in zs]
        err = [abs(w * (f - poly(p, z, False) / qz)) for z, f, w, qz in zip(zs, fs, ws, q_prev)]
        worst = max(err)
        if it >= 8:
            total = sum(lw * e for lw, e in zip(lawson, err))
            lawson = [lw * e / total for lw, e in zip(lawson, err)]
    return [float(c) for c in p], [float(c) for c in q], worst


def ulps(a: float, x: float) -> float:
    """|a - tanh x| in ulp of tanh x (exact, mpmath)."""
    e = mp.tanh(mp.mpf(x))
    _, ex = mp.frexp(e)
    return float(abs(mp.mpf(a) - e) / mp.ldexp(1, ex - 53))


def main() -> None:
    p, q, worst = fit()
    print(f"fit: largest error relative to tanh x on [0, {T}]: {mp.nstr(worst, 3)}")
    print("TH_P (z^0, z^1, z^2):", ", ".join(c.hex() for c in p), "=", p)
    print("TH_Q (z^0, z^1, z^2; z^3 is 1):", ", ".join(c.hex() for c in q), "=", q)

    def small(x: float) -> float:
        z = x * x
        pp = (p[2] * z + p[1]) * z + p[0]
        qq = ((z + q[2]) * z + q[1]) * z + q[0]
        return x + x * z * (pp / qq)

    def large(x: float) -> float:
        return 1.0 - 2.0 / (math.exp(2.0 * x) + 1.0)

    rng = random.Random(1)
    t = float(T)
    xs_small = [rng.uniform(0.0, t) for _ in range(20000)]
    xs_small += [2.0 ** rng.uniform(-40.0, -1.0) for _ in range(5000)]
    xs_small += [t * (1.0 - 2.0**-k) for k in range(1, 50)]
    xs_large = [rng.uniform(t, 1.0) for _ in range(20000)] + [rng.uniform(t, 20.0) for _ in range(5000)]
    for name, f, xs in (("x + x^3 p/q", small, xs_small), ("1 - 2/(e+1)", large, xs_large)):
        d, x = max((ulps(f(x), x), x) for x in xs if x > 0.0)
        print(f"{name}: max {d:.3f} ulp vs exact over {len(xs)} points (at x = {x!r})")


if __name__ == "__main__":
    main()
