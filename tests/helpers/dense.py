"""Dense matrices for independent checks of the banded ones."""
import numpy as np


def block_tridiagonal(D, B) -> np.ndarray:
    """The dense symmetric matrix of diagonal blocks D (n, b, b) and upper blocks B (n-1, b, b)."""
    n, b = D.shape[0], D.shape[1]
    H = np.zeros((b * n, b * n))
    for k in range(n):
        H[b * k:b * k + b, b * k:b * k + b] = D[k]
        if k < n - 1:
            H[b * k:b * k + b, b * k + b:b * k + 2 * b] = B[k]
            H[b * k + b:b * k + 2 * b, b * k:b * k + b] = B[k].T
    return H
