"""ESO-ARISE with one gain set tuned per training distribution: the honest classical rivals of learned agents.

Two tunings, both on the training env's scenarios only, never on a benchmark suite:

- the grid (`ehss-gym tune --env ID`, `agents.rivals.grid`): observer bandwidth omega0 and a common scale of k3, kr;
  gains in `tuned_gains.json` next to this file; the rivals eso-arise-tuned(-realistic, -wide);
- optuna's TPE over all the gains (`ehss-gym tune --method tpe --env ID`, `agents.rivals.tpe`): k1, k2, k3, kr, beta,
  omega0 and a scale of the adaptation rates, objective penalising limit cycles; gains in `tpe_gains.json`,
  written only for the distributions where the TPE winner beats the grid's on held-back training scenarios;
  the rivals eso-arise-tpe(-realistic, -wide), registered only where `tpe_gains.json` has their gains.

`strongest(distribution)` is the rival the project's goals refer to: the TPE one where it exists, else the
grid's.

Beside the rivals, a classical reference that is not one: eso-arise-compensated-realistic, the realistic grid
rival with the governed dither, dead-zone feedforward and pressure feedback that `ehss-gym study compensation
--install` chose on training scenarios (settings in `compensated.json`). On held-back training scenarios it has
one limit cycle more than the rival (9 of 128 against 8), which the rule the TPE rivals are installed by does not
allow (results/agents/ablations/compensation-realistic-governed.md), so the goals never refer to it.

`baselines.make_policy` takes the names, the evaluator (`ehss-gym evaluate --policy ...`) the entry points:

| name                       | entry point                                 | tuned on                      |
|----------------------------|---------------------------------------------|-------------------------------|
| eso-arise-tuned            | baselines.tuned:eso_arise_tuned             | ehss_gym/EHSS-Robust-v0       |
| eso-arise-tuned-realistic  | baselines.tuned:eso_arise_tuned_realistic   | ehss_gym/EHSS-Realistic-v0    |
| eso-arise-tuned-wide       | baselines.tuned:eso_arise_tuned_wide        | ehss_gym/EHSS-v0              |
| eso-arise-tpe              | baselines.tuned:eso_arise_tpe               | ehss_gym/EHSS-Robust-v0       |
| eso-arise-tpe-realistic    | baselines.tuned:eso_arise_tpe_realistic     | ehss_gym/EHSS-Realistic-v0    |
| eso-arise-tpe-wide         | baselines.tuned:eso_arise_tpe_wide          | ehss_gym/EHSS-v0              |
| eso-arise-compensated-realistic | baselines.tuned:eso_arise_compensated_realistic | ehss_gym/EHSS-Realistic-v0 |
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

from .eso_arise import EsoArise

GAINS_FILE = Path(__file__).with_name("tuned_gains.json")
#: the gains of the TPE rivals (`ehss-gym tune --method tpe`, `agents.rivals.tpe`)
TPE_GAINS_FILE = Path(__file__).with_name("tpe_gains.json")
#: the compensations of the compensated references (`ehss-gym study compensation --install`)
COMPENSATED_FILE = Path(__file__).with_name("compensated.json")


@cache
def _table(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text()) if path.is_file() else {}


def tuned_gains(env_id: str, path: Path = GAINS_FILE) -> dict[str, Any]:
    """The gains tuned on `env_id` (`EsoArise` keyword arguments), from `path` (`GAINS_FILE` or
    `TPE_GAINS_FILE`)."""
    table = _table(Path(path))
    if env_id not in table:
        method = " --method tpe" if Path(path).name == TPE_GAINS_FILE.name else ""
        raise ValueError(f"no tuned ESO-ARISE gains for {env_id!r} in {path}; run `ehss-gym tune{method} --env "
                         f"{env_id}`")
    return dict(table[env_id]["gains"])


def compensation(env_id: str, path: Path = COMPENSATED_FILE) -> dict[str, Any]:
    """The compensations (`EsoArise` keyword arguments: dither, dither_limit, deadzone_ff, pressure_feedback) chosen on
    `env_id`, from `path`."""
    table = _table(Path(path))
    if env_id not in table:
        raise ValueError(f"no compensations for {env_id!r} in {path}; run `ehss-gym study compensation --env "
                         f"{env_id} --grid ... --install`")
    return dict(table[env_id]["setting"])


class EsoAriseTuned(EsoArise):
    """`EsoArise` with the gains tuned on `distribution` (explicit keyword arguments still override them)."""

    name = "eso-arise-tuned"
    distribution = "ehss_gym/EHSS-Robust-v0"
    #: the `module:factory` spec under which `ehss-gym evaluate` reaches it (defined below)
    entry_point = "baselines.tuned:eso_arise_tuned"
    gains_file = GAINS_FILE

    def __init__(self, obs_index: dict[str, int], sensors: str, dt: float, u_max: float, num_envs: int = 1,
                 **gains: Any) -> None:
        tuned = tuned_gains(self.distribution, self.gains_file)
        super().__init__(obs_index, sensors, dt, u_max, num_envs, **{**tuned, **gains})


class EsoAriseTunedRealistic(EsoAriseTuned):
    name = "eso-arise-tuned-realistic"
    distribution = "ehss_gym/EHSS-Realistic-v0"
    entry_point = "baselines.tuned:eso_arise_tuned_realistic"


class EsoAriseTunedWide(EsoAriseTuned):
    name = "eso-arise-tuned-wide"
    distribution = "ehss_gym/EHSS-v0"
    entry_point = "baselines.tuned:eso_arise_tuned_wide"


class EsoAriseTpe(EsoAriseTuned):
    name = "eso-arise-tpe"
    entry_point = "baselines.tuned:eso_arise_tpe"
    gains_file = TPE_GAINS_FILE


class EsoAriseTpeRealistic(EsoAriseTpe):
    name = "eso-arise-tpe-realistic"
    distribution = "ehss_gym/EHSS-Realistic-v0"
    entry_point = "baselines.tuned:eso_arise_tpe_realistic"


class EsoAriseTpeWide(EsoAriseTpe):
    name = "eso-arise-tpe-wide"
    distribution = "ehss_gym/EHSS-v0"
    entry_point = "baselines.tuned:eso_arise_tpe_wide"


class EsoAriseCompensatedRealistic(EsoAriseTunedRealistic):
    """eso-arise-tuned-realistic with the compensations chosen on its training distribution (`compensation`;
    explicit keyword arguments still override them). A classical reference, not a rival (module docstring)."""

    name = "eso-arise-compensated-realistic"
    entry_point = "baselines.tuned:eso_arise_compensated_realistic"
    #: the rival whose gains it keeps, the base `agents.studies.compensation` studies its compensations on
    rival = EsoAriseTunedRealistic.name

    def __init__(self, obs_index: dict[str, int], sensors: str, dt: float, u_max: float, num_envs: int = 1,
                 **gains: Any) -> None:
        super().__init__(obs_index, sensors, dt, u_max, num_envs, **{**compensation(self.distribution), **gains})


GRID_RIVALS = (EsoAriseTuned, EsoAriseTunedRealistic, EsoAriseTunedWide)
#: the TPE rivals whose gains `TPE_GAINS_FILE` holds (the distributions where TPE beat the grid)
TPE_RIVALS = tuple(cls for cls in (EsoAriseTpe, EsoAriseTpeRealistic, EsoAriseTpeWide)
                   if cls.distribution in _table(TPE_GAINS_FILE))
#: name -> class, the registry entries of the rivals
RIVALS: dict[str, type[EsoAriseTuned]] = {cls.name: cls for cls in GRID_RIVALS + TPE_RIVALS}


#: the compensated references, one per distribution at most
REFERENCES = (EsoAriseCompensatedRealistic,)
#: name -> class of the compensated references whose settings `COMPENSATED_FILE` holds
COMPENSATED: dict[str, type[EsoAriseTuned]] = {
    cls.name: cls for cls in REFERENCES if cls.distribution in _table(COMPENSATED_FILE)}


def strongest(distribution: str) -> type[EsoAriseTuned] | None:
    """The rival of `distribution` that the goals refer to: the TPE one where it exists, else the grid's (None
    for a distribution without a tuned rival)."""
    return next((cls for cls in TPE_RIVALS + GRID_RIVALS if cls.distribution == distribution), None)


def _make(cls: type[EsoAriseTuned], env: Any) -> EsoAriseTuned:
    from . import make_policy

    return make_policy(cls.name, env)


def eso_arise_tuned(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-tuned" for `env` (single or vector)."""
    return _make(EsoAriseTuned, env)


def eso_arise_tuned_realistic(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-tuned-realistic" for `env` (single or vector)."""
    return _make(EsoAriseTunedRealistic, env)


def eso_arise_tuned_wide(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-tuned-wide" for `env` (single or vector)."""
    return _make(EsoAriseTunedWide, env)


def eso_arise_tpe(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-tpe" for `env` (single or vector)."""
    return _make(EsoAriseTpe, env)


def eso_arise_tpe_realistic(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-tpe-realistic" for `env` (single or vector)."""
    return _make(EsoAriseTpeRealistic, env)


def eso_arise_tpe_wide(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-tpe-wide" for `env` (single or vector)."""
    return _make(EsoAriseTpeWide, env)


def eso_arise_compensated_realistic(env: Any) -> EsoAriseTuned:
    """Entry point of "eso-arise-compensated-realistic" for `env` (single or vector)."""
    return _make(EsoAriseCompensatedRealistic, env)
