"""filterpy's Kalman predict and update, batched over M filters that share F, Q, H, R.

One robot's belief runs one filter per obstacle (paper §3.3). With 50 robots and 50
obstacles that is 2,500 filterpy ``predict()`` + ``update()`` pairs per control cycle,
about 25 µs each, mostly Python and per-call numpy overhead on 4 × 4 arrays. These
functions do the same arithmetic, in filterpy's order, as one numpy expression over
the stacked states: x (M, n), P (M, n, n), z (M, k). filterpy stays the reference:
``tests/test_kalman.py`` checks them equal to ``filterpy.kalman.KalmanFilter`` to 1e-12.
"""

from __future__ import annotations

import numpy as np


def predict(
    x: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """x ← F x, P ← F P Fᵀ + Q for every filter: x (M, n), P (M, n, n) → new arrays
    (filterpy's ``KalmanFilter.predict()`` without control input, α = 1)."""
    return x @ F.T, F @ P @ F.T + Q


def update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, H: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The measurement update of every filter with its z (M, k): filterpy's
    ``KalmanFilter.update(z)``, the Joseph form P ← (I − KH) P (I − KH)ᵀ + K R Kᵀ."""
    y = z - x @ H.T  # innovation
    PHT = P @ H.T  # (M, n, k)
    S = H @ PHT + R  # (M, k, k)
    K = PHT @ np.linalg.inv(S)  # (M, n, k)
    x = x + (K @ y[..., None])[..., 0]
    I_KH = np.eye(x.shape[-1]) - K @ H
    P = I_KH @ P @ np.swapaxes(I_KH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)
    return x, P
