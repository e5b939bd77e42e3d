"""Controller II of the article ("arise"): the ARISE law of controller I without the ESO compensation term.

u = alpha_hat . Phi2 - k3 z3 + u_s2, i.e. eq 31 without -alpha1_hat x4_hat (section 6, "ARISE without ESO").
Everything else (error signals, RISE integral, adaptation, gains, saturation) is that of
`baselines.eso_arise.EsoArise`. The ESO still runs: with sensors="pressure" (or "position") its velocity and
acceleration estimates are the only source of z3, so controller II differs from I only in not feeding the
disturbance estimate forward; with sensors="full" the ESO's output does not reach controller II's command.
"""

from __future__ import annotations

from .eso_arise import EsoArise


class Arise(EsoArise):
    """Controller II: `EsoArise` without the -alpha1_hat x4_hat compensation (same arguments and defaults)."""

    name = "arise"
    compensate = False
