"""The reference article's four controllers as scripted, batched policies with SB3's `predict`.

`make_policy(name, env, **gains)` builds one for a single env, a vector env, or a wrapper of either;
`list_policies()` lists the names: "eso-arise" (I), "arise" (II), "pi" (III), "bp-pid" (IV). `make_policy` also
builds the tuned rivals of `baselines.tuned` (`list_rivals()`: "eso-arise-tuned", ...) and its compensated
references ("eso-arise-compensated-realistic"), which the evaluator reaches through their entry points
("baselines.tuned:eso_arise_tuned", ...).
"""

from __future__ import annotations

from typing import Any

from .arise import Arise
from .base import BatchPolicy
from .bp_pid import BPPID
from .eso import ExtendedStateObserver
from .eso_arise import EsoArise
from .pi import PI
from .tuned import COMPENSATED, RIVALS

_POLICIES: dict[str, type[BatchPolicy]] = {"eso-arise": EsoArise, "arise": Arise, "pi": PI, "bp-pid": BPPID}


def list_policies() -> list[str]:
    """The article's controllers, in its order (I-IV); `make_policy` also accepts `list_rivals()`."""
    return list(_POLICIES)


def list_rivals() -> list[str]:
    """Names of the tuned rivals `make_policy` also accepts (`baselines.tuned`)."""
    return list(RIVALS)


def list_references() -> list[str]:
    """Names of the compensated references `make_policy` also accepts (`baselines.tuned`; not rivals)."""
    return list(COMPENSATED)


def list_controllers() -> list[str]:
    """Every name `make_policy` accepts: the article's controllers, the tuned rivals, the compensated references."""
    return list_policies() + list_rivals() + list_references()


def make_policy(name: str, env: Any, **kwargs: Any) -> BatchPolicy:
    """The controller `name` for `env`, with the article's gains unless overridden by `kwargs`.

    Reads `obs_index`, `config.sensors`, `config.dt`, `config.u_max` from `env.unwrapped` and the batch size
    from `num_envs` (1 for a single env). Unknown names raise `ValueError` listing the valid ones; unknown gain
    names raise `TypeError`.
    """
    classes = {**_POLICIES, **RIVALS, **COMPENSATED}
    if name not in classes:
        raise ValueError(f"unknown policy {name!r}; valid names: {list_policies()}, the tuned rivals "
                         f"{list_rivals()} and the compensated references {list_references()}")
    base = env.unwrapped
    config = base.config
    num_envs = int(getattr(env, "num_envs", getattr(base, "num_envs", 1)))
    return classes[name](base.obs_index, config.sensors, config.dt, config.u_max, num_envs, **kwargs)


__all__ = ["BPPID", "PI", "Arise", "BatchPolicy", "EsoArise", "ExtendedStateObserver", "list_controllers",
           "list_policies", "list_references", "list_rivals", "make_policy"]
