"""The reference article's four controllers as scripted, batched policies with SB3's `predict`.

`make_policy(name, env, **gains)` builds one for a single env, a vector env, or a wrapper of either;
`list_policies()` lists the names: "eso-arise" (I), "arise" (II), "pi" (III), "bp-pid" (IV), then the tuned
rivals "eso-arise-tuned" (-realistic, -wide) of `baselines.tuned`.
"""

from __future__ import annotations

from typing import Any

from .arise import Arise
from .base import BatchPolicy
from .bp_pid import BPPID
from .eso import ExtendedStateObserver
from .eso_arise import EsoArise
from .pi import PI
from .tuned import EsoAriseTuned, EsoAriseTunedRealistic, EsoAriseTunedWide

_POLICIES: dict[str, type[BatchPolicy]] = {"eso-arise": EsoArise, "arise": Arise, "pi": PI, "bp-pid": BPPID}
#: ESO-ARISE with gains tuned per training distribution (`baselines.tuned`)
_POLICIES.update({cls.name: cls for cls in (EsoAriseTuned, EsoAriseTunedRealistic, EsoAriseTunedWide)})


def list_policies() -> list[str]:
    """Names `make_policy` accepts, in the article's order (controllers I-IV), then the tuned rivals."""
    return list(_POLICIES)


def make_policy(name: str, env: Any, **kwargs: Any) -> BatchPolicy:
    """The controller `name` for `env`, with the article's gains unless overridden by `kwargs`.

    Reads `obs_index`, `config.sensors`, `config.dt`, `config.u_max` from `env.unwrapped` and the batch size
    from `num_envs` (1 for a single env). Unknown names raise `ValueError` listing the valid ones; unknown gain
    names raise `TypeError`.
    """
    if name not in _POLICIES:
        raise ValueError(f"unknown policy {name!r}; valid names: {list_policies()}")
    base = env.unwrapped
    config = base.config
    num_envs = int(getattr(env, "num_envs", getattr(base, "num_envs", 1)))
    return _POLICIES[name](base.obs_index, config.sensors, config.dt, config.u_max, num_envs, **kwargs)


__all__ = ["BPPID", "PI", "Arise", "BatchPolicy", "EsoArise", "ExtendedStateObserver", "list_policies",
           "make_policy"]
