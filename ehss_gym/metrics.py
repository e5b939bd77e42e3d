"""The article's tracking indices: Me = max |e|, mu = mean |e|, sigma = std |e| over the last two periods.

Reading of sigma: the article calls it "standard deviation of the tracking error" but its tables only fit
the standard deviation of |e|: for a zero-mean error the standard deviation of e equals its RMS, which is
never below mean |e|, yet the article's PI rows have sigma < mu (0.197 < 0.300 mm in Table 2, 0.0201 < 0.0314
mm in Table 3). The standard deviation is the population one (ddof = 0) over the samples of the window.
"""

from __future__ import annotations

import numpy as np


def tracking_indices(error: np.ndarray) -> dict[str, float]:
    """Me = max |e|, mu = mean |e| and sigma = std |e| (population) of `error`, in the unit of `error`."""
    err = np.abs(np.asarray(error, dtype=np.float64).reshape(-1))
    if err.size == 0:
        raise ValueError("error must hold at least one sample")
    if not np.isfinite(err).all():
        raise ValueError("error must be finite")
    return {"Me": float(err.max()), "mu": float(err.mean()), "sigma": float(err.std())}


def last_periods_indices(t: np.ndarray, error: np.ndarray, period: float, n_periods: float = 2.0
                         ) -> dict[str, float]:
    """`tracking_indices` of the samples with t >= t_end - n_periods * period.

    Args:
        t: sample times [s], increasing.
        error: tracking error at those times (any unit; the indices come in that unit).
        period: reference period [s] (2 pi / omega of the trajectory).
        n_periods: number of periods at the end of the record (2 in the article).
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    error = np.asarray(error, dtype=np.float64).reshape(-1)
    if t.shape != error.shape:
        raise ValueError(f"t and error must have the same length, got {t.shape} and {error.shape}")
    if not (np.isfinite(period) and period > 0 and np.isfinite(n_periods) and n_periods > 0):
        raise ValueError(f"period and n_periods must be finite numbers > 0, got {period!r}, {n_periods!r}")
    if t.size == 0 or t[-1] - t[0] < n_periods * period * (1 - 1e-9):
        raise ValueError(f"the record ({t[-1] - t[0] if t.size else 0.0:.6g} s) is shorter than {n_periods} "
                         f"period(s) of {period!r} s")
    # a tolerance of 1e-9 s keeps the window's first sample despite rounding of t
    window = t >= t[-1] - n_periods * period - 1e-9
    return tracking_indices(error[window])
