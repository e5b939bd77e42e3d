"""ESO-ARISE with one gain set tuned per training distribution: the honest classical rival of learned agents.

The gains live in `tuned_gains.json` next to this file, written by `ehss-gym tune --env ID` (`agents.tune`:
a grid over the observer bandwidth omega0 and the feedback gains k3, kr on the training env's scenarios only,
never on a benchmark suite). Each name uses the gains of one distribution; `baselines.make_policy` takes the
names, the evaluator (`ehss-gym evaluate --policy ...`) the entry points:

| name                       | entry point                                 | tuned on                      |
|----------------------------|---------------------------------------------|-------------------------------|
| eso-arise-tuned            | baselines.tuned:eso_arise_tuned             | ehss_gym/EHSS-Robust-v0       |
| eso-arise-tuned-realistic  | baselines.tuned:eso_arise_tuned_realistic   | ehss_gym/EHSS-Realistic-v0    |
| eso-arise-tuned-wide       | baselines.tuned:eso_arise_tuned_wide        | ehss_gym/EHSS-v0              |
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

from .eso_arise import EsoArise

GAINS_FILE = Path(__file__).with_name("tuned_gains.json")
#: the gains of the TPE rivals (`ehss-gym tune --method tpe`, `agents.rival`)
TPE_GAINS_FILE = Path(__file__).with_name("tpe_gains.json")


@cache
def tuned_gains(env_id: str) -> dict[str, float]:
    """The gains tuned on `env_id` (`EsoArise` keyword arguments), from `GAINS_FILE`."""
    table = json.loads(GAINS_FILE.read_text()) if GAINS_FILE.is_file() else {}
    if env_id not in table:
        raise ValueError(f"no tuned ESO-ARISE gains for {env_id!r} in {GAINS_FILE}; run `ehss-gym tune --env "
                         f"{env_id}`")
    return dict(table[env_id]["gains"])


class EsoAriseTuned(EsoArise):
    """`EsoArise` with the gains tuned on `distribution` (explicit keyword arguments still override them)."""

    name = "eso-arise-tuned"
    distribution = "ehss_gym/EHSS-Robust-v0"
    #: the `module:factory` spec under which `ehss-gym evaluate` reaches it (defined below)
    entry_point = "baselines.tuned:eso_arise_tuned"

    def __init__(self, obs_index: dict[str, int], sensors: str, dt: float, u_max: float, num_envs: int = 1,
                 **gains: Any) -> None:
        super().__init__(obs_index, sensors, dt, u_max, num_envs, **{**tuned_gains(self.distribution), **gains})


class EsoAriseTunedRealistic(EsoAriseTuned):
    name = "eso-arise-tuned-realistic"
    distribution = "ehss_gym/EHSS-Realistic-v0"
    entry_point = "baselines.tuned:eso_arise_tuned_realistic"


class EsoAriseTunedWide(EsoAriseTuned):
    name = "eso-arise-tuned-wide"
    distribution = "ehss_gym/EHSS-v0"
    entry_point = "baselines.tuned:eso_arise_tuned_wide"


#: name -> class, the registry entries of the rivals
RIVALS: dict[str, type[EsoAriseTuned]] = {cls.name: cls for cls in (EsoAriseTuned, EsoAriseTunedRealistic,
                                                                    EsoAriseTunedWide)}


def eso_arise_tuned(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-tuned" for `env` (single or vector)."""
    from . import make_policy

    return make_policy(EsoAriseTuned.name, env)


def eso_arise_tuned_realistic(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-tuned-realistic" for `env` (single or vector)."""
    from . import make_policy

    return make_policy(EsoAriseTunedRealistic.name, env)


def eso_arise_tuned_wide(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-tuned-wide" for `env` (single or vector)."""
    from . import make_policy

    return make_policy(EsoAriseTunedWide.name, env)
