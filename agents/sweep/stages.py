"""`ehss-gym sweep`: train every (group, seed) of a sweep file, evaluate the models on benchmark suites, and
aggregate the groups across seeds (`agents.sweep.aggregate`); resumable at every stage.

## Sweep file (YAML, e.g. `agents/sweeps/main.yml`)

    out: results/agents              # where runs/, eval/ and the report go (relative to the working directory)
    seeds: [0, 1, 2, 3, 4]           # every group's seeds, unless the group names its own
    suites: [nominal, paper, robust, wide, realistic, held-out]
    resample: 777001                 # optional: fresh draws of those suites' distributions instead (below)
                                     # (`agents.seeds.RESAMPLE_SEED`)
    groups:
      residual-ppo-realistic:        # the run folders are OUT/runs/<group>/s<seed>/
        algo: ppo                    # sac, td3 or ppo (`agents.train.ALGOS`)
        env: ehss_gym/EHSS-Realistic-v0   # the training distribution
        base: eso-arise-tuned-realistic   # base controller, "none" for pure RL
        hyperparams: agents/hyperparams/ppo-residual.yml
        timesteps: 1000000           # optional: overrides the file's n_timesteps
        label: residual PPO on eso-arise-tuned-realistic   # optional: the name in tables and figures

Every option of a run lives in its hyperparameters file (`agents.train`), so a group is exactly reproduced by
`ehss-gym train --algo A --env E --base B --seed S --hyperparams H --out OUT/runs/<group>/s<S>`.

## Stages
- **train**: runs without a `model.zip` are trained: a run with a checkpoint resumes from it, a run folder with
  no checkpoint yet (it died before its first one) starts again from scratch. Runs go to `--workers` local
  processes (one torch thread each) or to Ray tasks (`--backend ray`, one CPU each), started as the evaluator's
  (`ehss_gym.benchmark.backends.run_tasks`); each run is reported as it finishes.
- **evaluate**: every finished model on every suite of the file (`ehss-gym evaluate`, resumable per episode
  chunk), and beside them the references each group is compared with: its base controller, the tuned rival of
  its training distribution (`baselines.tuned.strongest`) and the article's ESO-ARISE, into `OUT/eval/`.
- **report**: `agents.sweep.aggregate.report` writes `OUT/tables.md`, `OUT/summary.json` and the learning curves.

With `resample: SEED` every suite is replaced by a fresh draw of the same size from its distribution
(`ehss-gym evaluate --resample SEED`; the article's deterministic `paper` suites cannot be redrawn): a sweep
that selects hyperparameters or compares variants (an ablation) does so on these, never on a benchmark suite's
scenarios. SEED must differ from every suite's own seed; `agents.seeds.RESAMPLE_SEED` is the one kept for it
(tests/test_seeds.py checks that every sweep file's `resample` is a resample seed of `agents.seeds.RANGES`).

`--stage train|evaluate|report|all` (default all) runs one stage or all three in this order.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

STAGES = ("train", "evaluate", "report", "all")
_GROUP_KEYS = {"algo", "env", "base", "hyperparams", "timesteps", "seeds", "label"}
_FILE_KEYS = {"out", "seeds", "suites", "resample", "groups"}


@dataclass(frozen=True)
class Group:
    """One configuration of a sweep, trained once per seed."""

    name: str
    algo: str
    env: str
    base: str
    hyperparams: str | None
    seeds: tuple[int, ...]
    timesteps: int | None = None
    label: str | None = None

    def run_dir(self, out: Path, seed: int) -> Path:
        return out / "runs" / self.name / f"s{seed}"


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file (module docstring)."""

    path: Path
    out: Path
    suites: tuple[str, ...]
    groups: tuple[Group, ...] = field(default_factory=tuple)
    resample: int | None = None

    def eval_name(self, suite: str) -> str:
        """The folder of `suite`'s result files under OUT/eval (the evaluator names a fresh draw this way)."""
        return suite if self.resample is None else f"{suite}-resample{self.resample}"

    def runs(self) -> list[tuple[Group, int]]:
        return [(group, seed) for group in self.groups for seed in group.seeds]


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(s, int) and not isinstance(s, bool)
                                                            for s in value):
        raise ValueError(f"{where}: seeds must be a non-empty list of integers, got {value!r}")
    if len(set(value)) != len(value):
        raise ValueError(f"{where}: seeds must be distinct, got {value!r}")
    return tuple(value)


def load_sweep(path: str | Path) -> Sweep:
    """Parse and check a sweep file; every error names the file, the group and the bad value."""
    from agents.train import ALGOS
    from baselines import list_controllers
    from ehss_gym.benchmark.suite import list_suites

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ValueError(f"cannot read the sweep file {path}: {exc.strerror}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("groups"), dict) or not data["groups"]:
        raise ValueError(f"{path}: a sweep file is a mapping with a non-empty 'groups' mapping")
    unknown = set(data) - _FILE_KEYS
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {sorted(unknown)}; valid: {sorted(_FILE_KEYS)}")
    suites = data.get("suites", [])
    if not isinstance(suites, list) or any(s not in list_suites() for s in suites):
        raise ValueError(f"{path}: suites must be a list of {list_suites()}, got {suites!r}")
    resample = data.get("resample")
    if resample is not None:
        from ehss_gym.benchmark.suite import SUITES

        own = sorted(spec[0] for spec in SUITES.values() if spec[0] is not None)
        if isinstance(resample, bool) or not isinstance(resample, int) or resample < 0 or resample in own:
            raise ValueError(f"{path}: resample must be an integer seed >= 0 other than the suites' own {own}, "
                             f"got {resample!r}")
        fixed = [s for s in suites if SUITES[s][0] is None]
        if fixed:
            raise ValueError(f"{path}: the suites {fixed} are the article's fixed cases and cannot be redrawn "
                             "(resample)")
    default_seeds = _seeds(data["seeds"], str(path)) if "seeds" in data else None
    bases = ["none", *list_controllers()]
    groups = []
    for name, spec in data["groups"].items():
        where = f"{path}: group {name!r}"
        if not isinstance(spec, dict):
            raise ValueError(f"{where} must be a mapping, got {spec!r}")
        unknown = set(spec) - _GROUP_KEYS
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}; valid: {sorted(_GROUP_KEYS)}")
        if spec.get("algo") not in ALGOS:
            raise ValueError(f"{where}: algo must be one of {list(ALGOS)}, got {spec.get('algo')!r}")
        if not isinstance(spec.get("env"), str):
            raise ValueError(f"{where}: env must be a plant task id (e.g. ehss_gym/EHSS-Realistic-v0), "
                             f"got {spec.get('env')!r}")
        if spec.get("base") not in bases:
            raise ValueError(f"{where}: base must be one of {bases}, got {spec.get('base')!r}")
        hyperparams = spec.get("hyperparams")
        if hyperparams is not None and not Path(hyperparams).is_file():
            raise ValueError(f"{where}: hyperparams file {hyperparams!r} does not exist")
        timesteps = spec.get("timesteps")
        if timesteps is not None and (isinstance(timesteps, bool) or not isinstance(timesteps, int) or timesteps < 1):
            raise ValueError(f"{where}: timesteps must be an integer >= 1, got {timesteps!r}")
        if "seeds" in spec:
            seeds = _seeds(spec["seeds"], where)
        elif default_seeds is None:
            raise ValueError(f"{where} has no seeds and the file names none")
        else:
            seeds = default_seeds
        groups.append(Group(name, spec["algo"], spec["env"], spec["base"], hyperparams, seeds, timesteps,
                            spec.get("label")))
    return Sweep(path, Path(data.get("out", "results/agents")), tuple(suites), tuple(groups), resample)


def run_state(run_dir: Path) -> str:
    """"done" (a model.zip), "resume" (a checkpoint) or "new" (nothing, or a run that died before checkpointing)."""
    if (run_dir / "model.zip").is_file():
        return "done"
    if (run_dir / "checkpoint" / "state.json").is_file():
        return "resume"
    return "new"


def train_one(group: Group, seed: int, out: Path) -> dict[str, Any]:
    """Train (or resume) one run; returns its folder, state before the call and wall time."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from agents.train import train

    run_dir = group.run_dir(out, seed)
    state = run_state(run_dir)
    if state == "new" and run_dir.exists():
        shutil.rmtree(run_dir)  # died before its first checkpoint: nothing in it can be resumed
    tic = time.perf_counter()
    train(group.algo, group.env, group.base, group.timesteps, seed, run_dir, resume=state == "resume",
          progress=False, hyperparams=group.hyperparams)
    return {"run": str(run_dir), "from": state, "wall_s": time.perf_counter() - tic}


def train_all(sweep: Sweep, workers: int = 1, backend: str = "local", address: str | None = None,
              progress: bool = True, say: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Every unfinished run of `sweep`, `workers` at a time; returns one record per run trained."""
    todo = [(g, s) for g, s in sweep.runs() if run_state(g.run_dir(sweep.out, s)) != "done"]
    say(f"sweep {sweep.path.name}: {len(sweep.runs()) - len(todo)} of {len(sweep.runs())} runs done, "
        f"{len(todo)} to train on {workers} {backend} worker(s)")
    if not todo:
        return []
    from ehss_gym.benchmark.backends import run_tasks

    bar = None
    if progress:
        from ehss_gym.extras import require

        bar = require("tqdm", "tools", "progress bars").tqdm(total=len(todo), unit="run", desc="train")
    records = []
    try:
        for _, record in run_tasks(train_one, [(g, s, sweep.out) for g, s in todo], workers, backend, address,
                                   label="ehss-gym sweep --backend ray"):
            records.append(record)
            say(f"  {record['run']}: trained ({record['from']}) in {record['wall_s']:.0f} s")
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return records


def rival_of(env_id: str) -> tuple[str, str] | None:
    """(name, policy spec) of the strongest tuned rival of the training distribution `env_id`
    (`baselines.tuned.strongest`: the TPE rival where it beat the grid's), None if it has none."""
    from baselines.tuned import strongest

    cls = strongest(env_id)
    return None if cls is None else (cls.name, cls.entry_point)


def suite_rival(suite: str) -> tuple[str, str] | None:
    """The tuned rival of the training distribution of the benchmark suite `suite`."""
    from ehss_gym.benchmark.suite import load_suite

    return rival_of(load_suite(suite).training_env["id"])


def references(sweep: Sweep) -> dict[str, str]:
    """Reference name -> policy spec: the article's ESO-ARISE, each group's base controller and the tuned rivals
    of the groups' training distributions and of the suites' training distributions."""
    from baselines.tuned import RIVALS

    refs = {"eso-arise": "eso-arise"}
    for group in sweep.groups:
        if group.base != "none":
            refs[group.base] = RIVALS[group.base].entry_point if group.base in RIVALS else group.base
    for rival in [rival_of(g.env) for g in sweep.groups] + [suite_rival(s) for s in sweep.suites]:
        if rival is not None:
            refs[rival[0]] = rival[1]
    return refs


def evaluate_all(sweep: Sweep, workers: int = 1, progress: bool = True, say: Callable[[str], None] = print) -> int:
    """Every finished model and every reference on every suite of `sweep` into OUT/eval; returns how many
    evaluations ran (finished ones are read back from their files)."""
    from ehss_gym.benchmark.evaluate import evaluate

    models = [str(g.run_dir(sweep.out, s) / "model.zip") for g, s in sweep.runs()
              if run_state(g.run_dir(sweep.out, s)) == "done"]
    missing = len(sweep.runs()) - len(models)
    if missing:
        say(f"sweep {sweep.path.name}: {missing} run(s) not trained yet are not evaluated")
    policies = [*references(sweep).values(), *models]
    total = len(policies) * len(sweep.suites)
    count = 0
    for suite in sweep.suites:
        for policy in policies:
            count += 1
            result = evaluate(suite, policy, out=sweep.out / "eval", workers=workers, resample=sweep.resample,
                              progress=progress)
            s = result["summary"]
            say(f"  [{count}/{total}] {suite}: {policy}: IQM {s['mu_mm']['iqm']['value']:.4g} mm, limit cycles "
                f"{s['limit_cycle_rate']['value']:.0%}")
    return count
