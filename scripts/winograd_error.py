"""Rounding error of Winograd F(m×m, 3×3) tile sizes and interpolation points, in float32.

Why the native kernels stop at F(5×5) (crates/uoais/src/ops/conv/native/mod.rs, `best_tile`):
one 3×3 conv of C channels on a 14×14 map (the mask heads' shape), post-ReLU inputs and
He-scaled weights, computed by Winograd in float32 and compared with a float64 direct
convolution. Prints the largest and the RMS error relative to the output's largest magnitude
(the parity criterion of the golden fixtures is 1e-4 of the stage's maximum, per stage).

    python3 -m venv /tmp/np && /tmp/np/bin/pip install numpy sympy
    /tmp/np/bin/python scripts/winograd_error.py [channels, default 256]

The transforms are built by the Toom–Cook construction from the points (plus ∞), not copied
from the Rust tables, so other point sets can be tried by adding a line to CANDIDATES.
"""
import sys

import numpy as np
import sympy as sp

H = sp.Rational(1, 2)
Q = sp.Rational(1, 4)
CANDIDATES = [
    (2, [0, 1, -1]),
    (4, [0, 1, -1, 2, -2]),
    (4, [0, 1, -1, H, -2]),
    (5, [0, 1, -1, H, -H, -2]),
    (6, [0, 1, -1, H, -H, 2, -2]),
    (7, [0, 1, -1, H, -H, 2, -2, Q]),
    (7, [0, 1, -1, H, -H, 2, -2, -Q]),
    (7, [0, 1, -1, H, -H, 2, -2, 4]),
]


def toom_cook(m, points, r=3):
    """Aᵀ (m×α), G (α×r), Bᵀ (α×α) for F(m, r) with the finite `points` and ∞."""
    a = m + r - 1
    assert len(points) == a - 1
    at = sp.zeros(m, a)
    g = sp.zeros(a, r)
    for j, p in enumerate(sp.Rational(p) for p in points):
        for i in range(m):
            at[i, j] = p**i
        for k in range(r):
            g[j, k] = p**k
    at[m - 1, a - 1] = 1
    g[a - 1, r - 1] = 1
    # Bᵀ from the bilinear identity Σ_j Aᵀ[i,j] G[j,k] Bᵀ[j,l] = [l = i + k].
    b = sp.Matrix(a, a, lambda j, l: sp.Symbol(f"b{j}_{l}"))
    eqs = [
        sum(at[i, j] * g[j, k] * b[j, l] for j in range(a)) - (1 if l == i + k else 0)
        for i in range(m)
        for k in range(r)
        for l in range(a)
    ]
    bt = b.subs(sp.solve(eqs, list(b), dict=True)[0])
    # Scale each row of Bᵀ to a largest entry near 1 (a power of two), the factor moved into G.
    for j in range(a):
        s = sp.Integer(2) ** int(sp.floor(sp.log(max(abs(x) for x in bt.row(j)), 2)))
        bt[j, :] /= s
        g[j, :] *= s
    return [np.array(x, dtype=np.float64).astype(np.float32) for x in (at, g, bt)]


def winograd(x, w, m, mats):
    at, g, bt = mats
    a = m + 2
    c, h, wd = x.shape
    th, tw = -(-h // m), -(-wd // m)
    xp = np.zeros((c, th * m + 2, tw * m + 2), np.float32)
    xp[:, 1 : h + 1, 1 : wd + 1] = x
    u = np.einsum("ik,ockl,jl->ocij", g, w, g).astype(np.float32)
    y = np.zeros((w.shape[0], th * m, tw * m), np.float32)
    for ti in range(th):
        for tj in range(tw):
            d = xp[:, ti * m : ti * m + a, tj * m : tj * m + a]
            v = np.einsum("ik,ckl,jl->cij", bt, d, bt).astype(np.float32)
            prod = np.einsum("ocij,cij->oij", u, v).astype(np.float32)
            y[:, ti * m : (ti + 1) * m, tj * m : (tj + 1) * m] = np.einsum("ik,okl,jl->oij", at, prod, at)
    return y[:, :h, :wd]


def direct(x, w):
    c, h, wd = x.shape
    xp = np.zeros((c, h + 2, wd + 2), x.dtype)
    xp[:, 1:-1, 1:-1] = x
    cols = np.stack([xp[:, i : i + h, j : j + wd] for i in range(3) for j in range(3)], 1)
    return np.einsum("ock,ckhw->ohw", w.reshape(w.shape[0], c, 9), cols)


def main():
    c = int(sys.argv[1]) if len(sys.argv) > 1 else 256
    rng = np.random.default_rng(0)
    x = np.maximum(rng.standard_normal((c, 14, 14)), 0).astype(np.float32)
    w = (rng.standard_normal((64, c, 3, 3)) * np.sqrt(2 / (9 * c))).astype(np.float32)
    ref = direct(x.astype(np.float64), w.astype(np.float64))
    scale = np.abs(ref).max()

    def report(name, y):
        e = y.astype(np.float64) - ref
        print(f"{name:34s} max {np.abs(e).max() / scale:.2e}  rms {np.sqrt((e**2).mean()) / scale:.2e}")

    report("direct, float32", direct(x, w))
    for m, points in CANDIDATES:
        report(f"F({m}) points {', '.join(map(str, points))}, oo", winograd(x, w, m, toom_cook(m, points)))


if __name__ == "__main__":
    main()
