"""Symmetric positive definite block-tridiagonal matrices, the one linear
algebra shared by the smoother (:mod:`seatforce.kinematics`) and the force
estimate (:mod:`seatforce.estimation`).

A matrix A of n x n blocks of size b is given by its diagonal blocks
``D`` (n, b, b) and its super-diagonal blocks ``O`` (n-1, b, b), O[k] = A[k, k+1].

- :func:`banded`: LAPACK upper banded storage, ab[u + i - j, j] = A[i, j] with
  u = 2b - 1 super-diagonals.
- :func:`cholesky`: the banded Cholesky factor A = U^T U (LAPACK pbtrf through
  scipy), O(n b^3); :meth:`Factor.solve` for one or several right-hand sides
  (pbtrs), with optional iterative refinement; :attr:`Factor.logdet`.
- :meth:`Factor.inverse_blocks`: the diagonal blocks of A^-1 (selected
  inversion, Takahashi's equations on the block-bidiagonal factor)
  Sigma_k = R_k^-1 R_k^-T + W_k Sigma_{k+1} W_k^T,  W_k = R_k^-1 U_{k,k+1},
  evaluated as a scan of the affine maps X -> A_k + W_k X W_k^T in chunks
  of about sqrt(n) blocks: O(sqrt(n)) batched numpy steps, no per-block loop.
- :func:`matvec`: A x for x (n, b) or (n, b, r).
- :meth:`Factor.whiten`: U^-T r, and :meth:`Factor.logdet_blocks`: log det R_k
  per block.  Both are causal (block k depends on blocks 0..k of A and r
  only), so r^T A^-1 r = sum_k |(U^-T r)_k|^2 and log det A = sum_k
  log det R_k^2 split into per-block contributions that a window's core can
  sum (a Gaussian log-evidence, :mod:`seatforce.estimation.persistence`).

The LAPACK calls run with one BLAS thread (threadpoolctl): the blocks are
small, and OpenBLAS's threads on a loaded machine made one banded factor of
210 x 12 x 12 blocks take 27 ms (median; up to 3.5 s) instead of 0.2 ms.

Checked against dense numpy in tests/test_linalg.py.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded


_CONTROLLER = None


def _one_thread():
    """A context in which BLAS runs single-threaded (nothing to do when it
    already does, e.g. in a live session, :func:`single_threaded_blas`:
    asking costs 2 us, setting the limit 50 us, a dozen times per live window)."""
    global _CONTROLLER
    if _CONTROLLER is None:
        from threadpoolctl import ThreadpoolController
        _CONTROLLER = ThreadpoolController()
    if all(lib.num_threads == 1 for lib in _CONTROLLER.lib_controllers if lib.user_api == "blas"):
        return contextlib.nullcontext()
    return _CONTROLLER.limit(limits=1, user_api="blas")


def single_threaded_blas():
    """BLAS limited to one thread until the returned limiter's
    ``restore_original_limits()`` (a live session's estimator: its blocks are
    small, so every call of this module would limit it anyway)."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=1, user_api="blas")


def matvec(D, O, x):
    """A x for the block-tridiagonal A; x (n, b) or (n, b, r)."""
    D, O, x = np.asarray(D), np.asarray(O), np.asarray(x, float)
    y = np.matmul(D, x if x.ndim == 3 else x[..., None])
    xx = x if x.ndim == 3 else x[..., None]
    if D.shape[0] > 1:
        y[:-1] += O @ xx[1:]
        y[1:] += np.transpose(O, (0, 2, 1)) @ xx[:-1]
    return y if x.ndim == 3 else y[..., 0]


@lru_cache(maxsize=32)
def _band_index(n: int, b: int):
    """Flat positions in the banded array of D's upper triangles and of O, and
    the (i, j) picks from the blocks (cached per shape)."""
    u = 2 * b - 1
    N = n * b
    i, j = np.triu_indices(b)
    cols = (np.arange(n)[:, None] * b + j[None, :]).ravel()
    rows = np.broadcast_to(u + i - j, (n, i.size)).ravel()
    flat_d = rows * N + cols
    i2, j2 = (a.ravel() for a in np.meshgrid(np.arange(b), np.arange(b), indexing="ij"))
    cols = (np.arange(1, n)[:, None] * b + j2[None, :]).ravel()
    rows = np.broadcast_to(u + i2 - j2 - b, (max(n - 1, 0), i2.size)).ravel()
    flat_o = rows * N + cols
    return flat_d, (i, j), flat_o, (i2, j2)


def banded(D, O) -> np.ndarray:
    """Upper banded storage (u + 1, n b) of the block-tridiagonal A, u = 2b - 1."""
    D, O = np.asarray(D, float), np.asarray(O, float)
    n, b, _ = D.shape
    u = 2 * b - 1
    ab = np.zeros((u + 1) * n * b)
    flat_d, (i, j), flat_o, (i2, j2) = _band_index(n, b)
    ab[flat_d] = D[:, i, j].ravel()
    if n > 1:
        ab[flat_o] = O[:, i2, j2].ravel()
    return ab.reshape(u + 1, n * b)


def _banded_matvec(ab, x):
    """A x in banded storage; x (N,) or (N, r)."""
    u = ab.shape[0] - 1
    N = x.shape[0]
    w = ab if x.ndim == 1 else ab[..., None]
    y = w[u] * x
    for k in range(1, min(u, N - 1) + 1):          # u = 2b - 1 bands: a short loop
        band = w[u - k, k:]
        y[:N - k] += band * x[k:]
        y[k:] += band * x[:N - k]
    return y


@dataclass(frozen=True)
class Factor:
    """Banded Cholesky factor of a block-tridiagonal SPD matrix (see :func:`cholesky`)."""

    c: np.ndarray       # (u + 1, n b) upper banded factor U, A = U^T U
    ab: np.ndarray      # the matrix itself, banded (for refinement)
    n: int
    b: int

    @property
    def logdet(self) -> float:
        """log det A."""
        return float(2.0 * np.log(self.c[-1]).sum())

    def solve(self, r, *, refine: int = 0):
        """A^-1 r for r (n, b) or (n, b, k) (several right-hand sides at once).

        refine : steps of iterative refinement (for stiff matrices)."""
        r = np.asarray(r, float)
        shape = r.shape
        rhs = r.reshape(self.n * self.b, -1) if r.ndim == 3 else r.reshape(-1)
        with _one_thread():
            x = cho_solve_banded((self.c, False), rhs)
            for _ in range(refine):
                x = x + cho_solve_banded((self.c, False), rhs - _banded_matvec(self.ab, x))
        return x.reshape(shape)

    def whiten(self, r) -> np.ndarray:
        """U^-T r for r (n, b): |U^-T r|^2 = r^T A^-1 r, block k from r's blocks 0..k
        (LAPACK tbtrs on the banded factor, O(n b^2))."""
        from scipy.linalg.lapack import dtbtrs
        with _one_thread():
            w, info = dtbtrs(self.c, np.asarray(r, float).reshape(-1, 1), uplo="U", trans="T")
        if info != 0:
            raise np.linalg.LinAlgError(f"tbtrs: info {info}")
        return w.reshape(self.n, self.b)

    def logdet_blocks(self) -> np.ndarray:
        """log det(R_k^T R_k) per block (n,): they sum to log det A."""
        return 2.0 * np.log(self.c[-1]).reshape(self.n, self.b).sum(1)

    def blocks(self):
        """Diagonal blocks R (n, b, b) (upper triangular) and super-diagonal
        blocks B (n-1, b, b) of the block-bidiagonal factor U."""
        n, b = self.n, self.b
        u = 2 * b - 1
        i, j = np.meshgrid(np.arange(b), np.arange(b), indexing="ij")
        k = np.arange(n)[:, None, None]
        cols = k * b + j
        R = np.where(j >= i, self.c[np.clip(u + i - j, 0, u), cols], 0.0)
        if n > 1:
            B = self.c[u + i - j - b, (k[:-1] + 1) * b + j]
        else:
            B = np.zeros((0, b, b))
        return R, B

    def inverse_blocks(self) -> np.ndarray:
        """Diagonal blocks (n, b, b) of A^-1 (selected inversion)."""
        R, B = self.blocks()
        n, b = self.n, self.b
        eye = np.broadcast_to(np.eye(b), R.shape)
        Ri = solve_triangular_batch(R, eye)
        Amap = Ri @ np.transpose(Ri, (0, 2, 1))          # R_k^-1 R_k^-T
        W = np.zeros_like(R)
        if n > 1:
            W[:-1] = Ri[:-1] @ B
        Amap = _affine_suffix_scan(Amap, W)
        return 0.5 * (Amap + np.transpose(Amap, (0, 2, 1)))


def _affine_suffix_scan(A, W):
    """X_k = A_k + W_k X_{k+1} W_k^T from X_{n-1} = A_{n-1} (W_{n-1} = 0), (n, b, b).

    In chunks of c ~ sqrt(n) blocks: the maps of every chunk composed from
    its end (c steps, each batched over the chunks), the values at the
    chunks' first blocks (one small step per chunk), then every X_k from its
    chunk's composite and the next chunk's first value: O(n b^3) work in
    O(sqrt(n)) numpy steps (a doubling scan takes log2(n) steps over all n)."""
    n, b, _ = A.shape
    c = max(1, int(np.ceil(np.sqrt(n))))
    m = -(-n // c)
    pad = np.zeros((m * c - n, b, b))                 # trailing maps X -> 0

    def by_position(Y):                               # (c, m, b, b): position j of every chunk contiguous
        return np.ascontiguousarray(np.concatenate([Y, pad]).reshape(m, c, b, b).transpose(1, 0, 2, 3))
    # in place, from each chunk's end: CA[j], CW[j] the composite X -> CA + CW X CW^T of its maps j..c-1
    CA, CW = by_position(A), by_position(W)
    for j in range(c - 2, -1, -1):
        CA[j] += CW[j] @ CA[j + 1] @ np.transpose(CW[j], (0, 2, 1))
        CW[j] = CW[j] @ CW[j + 1]
    first = np.zeros((m + 1, b, b))                   # X at each chunk's first block (after the last: 0)
    for i in range(m - 1, -1, -1):
        first[i] = CA[0, i] + CW[0, i] @ first[i + 1] @ CW[0, i].T
    tail = first[1:][None] @ np.transpose(CW, (0, 1, 3, 2))
    CA += CW @ tail
    del CW, tail
    return CA.transpose(1, 0, 2, 3).reshape(m * c, b, b)[:n]


def solve_triangular_batch(R, Y):
    """R^-1 Y for a stack of upper triangular R (n, b, b), Y (n, b, k)."""
    n, b, _ = R.shape
    if n * b <= 0:
        return np.zeros_like(Y)
    Ydense = np.asarray(Y, float)
    out = np.empty_like(Ydense)
    # back substitution vectorised over the stack (b is small: a loop over rows)
    for i in range(b - 1, -1, -1):
        acc = Ydense[:, i, :] - np.einsum("nj,njk->nk", R[:, i, i + 1:], out[:, i + 1:, :])
        out[:, i, :] = acc / R[:, i, i][:, None]
    return out


def cholesky(D, O) -> Factor:
    """Banded Cholesky factor of the SPD block-tridiagonal matrix (D, O).

    Raises numpy.linalg.LinAlgError when the matrix is not positive definite."""
    D = np.asarray(D, float)
    ab = banded(D, O)
    with _one_thread():
        c = cholesky_banded(ab, lower=False)
    return Factor(c, ab, D.shape[0], D.shape[1])


def solve(D, O, r, *, factor: Factor | None = None, refine: int = 0):
    """A^-1 r for r (n, b) or (n, b, k)."""
    return (factor or cholesky(D, O)).solve(r, refine=refine)


def inverse_blocks(D, O, *, factor: Factor | None = None) -> np.ndarray:
    """Diagonal blocks (n, b, b) of A^-1."""
    return (factor or cholesky(D, O)).inverse_blocks()


def logdet(D, O, *, factor: Factor | None = None) -> float:
    """log det A."""
    return (factor or cholesky(D, O)).logdet


__all__ = ["Factor", "banded", "cholesky", "inverse_blocks", "logdet", "matvec", "solve",
           "solve_triangular_batch"]
