"""agents.seeds: every seed range of training and the studies is disjoint from the others and from the benchmark
suites, the modules, plans and sweep files draw from those ranges, and the module's table says what they are."""

from __future__ import annotations

import ast
import functools
import inspect
import json
import math
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from gymnasium.utils import seeding

from agents import seeds
from agents.seeds import RANGES, SeedRange
from ehss_gym.benchmark.suite import (
    SUITES,
    build_suite,
    canonical_json,
    list_suites,
    load_suite,
    matches_rebuild,
    scenario_rng,
)

ROOT = Path(__file__).resolve().parents[1]
PLANS = sorted((ROOT / "agents" / "studies" / "plans").glob("*.yml"))
SWEEPS = sorted((ROOT / "agents" / "sweeps").glob("*.yml"))
HYPERPARAMS = sorted((ROOT / "agents" / "hyperparams").glob("*.yml"))
#: the ranges whose every seed is drawn here (TRAIN's million are checked where the committed runs use them)
STUDY_RANGES = [r for r in RANGES.values() if r is not seeds.TRAIN]
#: the gain-schedule study's runs (agents/studies/gain_schedule.py's docstring; their folders are not committed)
GAIN_SCHEDULE_RUN_SEED = 100
#: envs per batch of a draw (a larger batch starts the kernel's threads, which costs more than it saves here)
CHUNK = 64

Key = tuple[int, tuple[int, ...]]


def collisions(ranges: Iterable[SeedRange]) -> list[tuple[str, str, int]]:
    """(a, b, shared draws) of every pair of `ranges` whose scenarios start from a shared `SeedSequence`."""
    ranges = list(ranges)
    return [(a.name, b.name, a.overlap(b)) for i, a in enumerate(ranges) for b in ranges[i + 1:] if a.overlap(b)]


def _state(key: Key) -> bytes:
    """The initial state of the PCG64 generator a draw of `key` starts from (PCG64 seeds from these 4 words)."""
    entropy, spawn_key = key
    return np.random.SeedSequence(entropy, spawn_key=spawn_key).generate_state(4, np.uint64).tobytes()


def _resume_points(config: dict[str, Any]) -> list[int]:
    """The step counts T of the checkpoints a run of `config` writes while learning (agents.train: the first
    multiple of n_envs at or past each multiple of checkpoint_freq, below n_timesteps), from which `--resume`
    reseeds env i with seed + T + i."""
    n_envs, freq, total = config["n_envs"], config["checkpoint_freq"], config["n_timesteps"]
    points, k = set(), 1
    while (t := math.ceil(k * freq / n_envs) * n_envs) < total:
        points.add(t)
        k = t // freq + 1
    return sorted(points)


@functools.lru_cache(maxsize=1)
def run_configs() -> tuple[dict[str, Any], ...]:
    """Every run configuration the repository holds or describes, resolved by `agents.train.resolve_config`:
    the committed runs' config.json files, every group x seed of the sweep files, every trained variant x seed of
    the ablation plans (their `set` applied), and every hyperparameter file alone on the seeds those use and on
    the gain-schedule study's seed."""
    from agents.studies.ablation import load_plan, variant_hyperparams
    from agents.train import ALGOS, resolve_config

    configs = [json.loads(p.read_text()) for p in sorted((ROOT / "results").rglob("config.json"))]
    run_seeds = {GAIN_SCHEDULE_RUN_SEED}
    for path in SWEEPS:
        sweep = yaml.safe_load(path.read_text())
        for group in sweep["groups"].values():
            config = resolve_config(group["algo"], group["env"], group["base"], 0, group.get("timesteps"),
                                    ROOT / group["hyperparams"])
            for seed in group.get("seeds", sweep.get("seeds", [])):
                run_seeds.add(seed)
                configs.append({**config, "seed": seed})
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        for path in PLANS:
            plan = load_plan(path)
            for name, variant in plan["variants"].items():
                if "hyperparams" not in variant:
                    continue  # scores runs trained elsewhere
                hp_file = Path(tmp) / f"{path.stem}-{name}.yml"
                hp_file.write_text(yaml.safe_dump(variant_hyperparams(variant), sort_keys=False))
                config = resolve_config(variant["algo"], plan["env_id"], variant.get("base", plan["base"]), 0,
                                        plan["timesteps"], hp_file)
                for seed in plan["seeds"]:
                    run_seeds.add(seed)
                    configs.append({**config, "seed": seed})
    for path in HYPERPARAMS:
        algo = next(a for a in ALGOS if a in path.stem.split("-"))
        config = resolve_config(algo, "ehss_gym/EHSS-Realistic-v0", "eso-arise-tuned-realistic", 0, None, path)
        configs += [{**config, "seed": seed} for seed in sorted(run_seeds)]
    return tuple(configs)


def _train_seeds_used() -> range:
    return range(0, max(c["seed"] + c["n_envs"] for c in run_configs()))


# --- (0) the table --------------------------------------------------------------------------------------------------

def test_the_docstring_table_is_the_ranges():
    rows = [line for line in seeds.__doc__.splitlines() if re.match(r"^\| [a-z]+ +\| [0-9,]+ +\|", line)]
    table = [[cell.strip() for cell in row.strip("|").split("|")] for row in rows]
    assert [row[0] for row in table] == list(RANGES)
    for name, first, count, how, _ in table:
        r = RANGES[name]
        assert (int(first.replace(",", "")), int(count.replace(",", "")), how) == (r.first, r.count, r.how), name
    for r in RANGES.values():
        prefix = r.name.upper()
        if hasattr(seeds, f"{prefix}_SEED"):
            assert getattr(seeds, f"{prefix}_SEED") == r.first
        if hasattr(seeds, f"{prefix}_SCENARIOS"):
            assert getattr(seeds, f"{prefix}_SCENARIOS") == r.count


def test_a_seed_range_is_checked_and_knows_its_draws():
    r = SeedRange("x", 10, 3, "reset", "")
    assert list(r.range()) == [10, 11, 12] and r.keys() == {(10, ()), (11, ()), (12, ())}
    r = SeedRange("y", 10, 3, "resample", "")
    assert list(r.range()) == [10] and r.keys() == {(10, (0,)), (10, (1,)), (10, (2,))}
    for bad in ({"how": "spawn"}, {"first": -1}, {"count": 0}, {"first": True}, {"count": 2.0}):
        with pytest.raises(ValueError):
            SeedRange(**{"name": "z", "first": 0, "count": 1, "how": "reset", "what": "", **bad})


# --- (1) no two ranges overlap --------------------------------------------------------------------------------------

def test_no_two_ranges_and_no_range_and_suite_share_a_draw():
    assert collisions([*RANGES.values(), *seeds.suite_ranges().values()]) == []
    # overlap() counts what keys() lists (on every pair but TRAIN's million)
    small = [*STUDY_RANGES, *seeds.suite_ranges().values()]
    assert all(a.overlap(b) == len(a.keys() & b.keys()) for a in small for b in small)
    # the reset ranges as plain intervals [first, first + count), and the resample seeds against the suites' seeds
    reset = sorted((r for r in RANGES.values() if r.how == "reset"), key=lambda r: r.first)
    for a, b in zip(reset, reset[1:], strict=False):
        assert a.first + a.count <= b.first, (a.name, b.name)
    suite_seeds = {spec[0] for spec in SUITES.values() if spec[0] is not None}
    resample = [r.first for r in RANGES.values() if r.how == "resample"]
    assert len(set(resample)) == len(resample) and not set(resample) & suite_seeds
    # a resample range covers every scenario a fresh draw of a suite can hold
    assert all(r.count >= max(spec[1] for spec in SUITES.values()) for r in RANGES.values() if r.how == "resample")


def test_the_overlap_check_finds_a_colliding_seed():
    """What the test above would say if a seed were moved onto another's draws."""
    moved = {**RANGES, "tune": SeedRange("tune", seeds.EVAL_SEED + seeds.EVAL_SCENARIOS - 1, 64, "reset", ""),
             "resample": SeedRange("resample", SUITES["wide"][0], 128, "resample", "")}
    found = {(a, b): n for a, b, n in collisions([*moved.values(), *seeds.suite_ranges().values()])}
    assert found == {("eval", "tune"): 1, ("resample", "wide"): SUITES["wide"][1]}
    # a reset seed equal to a suite's seed draws nothing of the suite's (TRAIN holds 20261-20265)
    assert all(spec[0] in seeds.TRAIN.range() for spec in SUITES.values() if spec[0] is not None)


# --- (2) no range reproduces a suite's scenarios --------------------------------------------------------------------

def test_reset_draws_and_suite_draws_start_from_different_seed_sequences():
    """The structural fact behind the key model: env i of `reset(seed=s)` runs the generator of
    `SeedSequence(s + i)` (empty spawn key), scenario i of a suite with seed s that of `SeedSequence(s, (i,))`."""
    from agents.rivals.gainsets import training_scenarios
    from ehss_gym.distributions import TRAINING_ENVS
    from ehss_gym.task import TaskConfig

    for r in STUDY_RANGES:
        if r.how != "reset":
            continue
        sampler = TaskConfig(**TRAINING_ENVS["ehss_gym/EHSS-v0"]).sampler
        _, entries = training_scenarios("ehss_gym/EHSS-v0", 3, r.first)
        for i, entry in enumerate(entries):
            rng = seeding.np_random(r.first + i)[0]
            seq = rng.bit_generator.seed_seq
            assert (seq.entropy, tuple(seq.spawn_key)) == (r.first + i, ())
            assert entry["scenario"] == sampler.sample(rng, draw_noise_seed=True).to_dict()
    for seed, n, *_ in SUITES.values():
        if seed is None:
            continue
        for i in (0, n - 1):
            seq = scenario_rng(seed, i).bit_generator.seed_seq
            assert (seq.entropy, tuple(seq.spawn_key)) == (seed, (i,))
    # and a resample with a suite's own seed is that suite: why a resample seed must differ from every suite's
    # (up to the last bits of a CPU's vectorised sin: `matches_rebuild`)
    assert matches_rebuild(load_suite("nominal").to_dict(), build_suite("nominal", resample=SUITES["nominal"][0]))


def test_no_drawn_generator_starts_where_a_suite_scenario_does():
    """Every scenario of every study range (TRAIN: the seeds the committed runs use, and its last), as the initial
    state of its generator, against every suite scenario's: none is shared, and no two draws share one."""
    draws = [key for r in STUDY_RANGES for key in r.keys()]
    draws += [(s, ()) for s in _train_seeds_used()] + [(seeds.TRAIN.range()[-1], ())]
    suites = [key for r in seeds.suite_ranges().values() for key in r.keys()]
    drawn, suite = [_state(k) for k in draws], [_state(k) for k in suites]
    assert len(set(drawn)) == len(draws) and len(set(suite)) == len(suites)
    assert not set(drawn) & set(suite)


def _physical(scenario: dict[str, Any]) -> str:
    """What an episode depends on: the plant, reference and force, and the noise seed where there is noise."""
    noisy = scenario["params"]["noise_x"] > 0 or scenario["params"]["noise_P"] > 0
    return canonical_json({k: v for k, v in scenario.items() if noisy or k != "noise_seed"})


def _atoms() -> set[tuple[str, str]]:
    """(reference, force) of the draws a distribution gives with positive probability: the article's cases with the
    article's force or none (`ehss_gym.trajectories`, `ehss_gym.disturbances`: the classes that ignore the rng)."""
    from ehss_gym.disturbances import FORCE_CLASSES
    from ehss_gym.trajectories import PAPER_CASES, paper_trajectory

    forces = [FORCE_CLASSES[c](None).to_dict() for c in ("paper", "none")]
    return {(canonical_json(paper_trajectory(case).to_dict()), canonical_json(f)) for case in PAPER_CASES
            for f in forces}


@functools.lru_cache(maxsize=8)
def _reset_draws(env_id: str) -> tuple[tuple[int, dict[str, Any]], ...]:
    """(seed, scenario) of every seed of the study ranges and of the committed runs' training seeds, drawn by
    `reset(seed=...)` of the plant task `env_id` in batches of CHUNK envs (env i seeded seed + i)."""
    from agents.rivals.gainsets import training_scenarios

    spans = [r.range() for r in STUDY_RANGES if r.how == "reset"]
    spans += [_train_seeds_used(), range(seeds.TRAIN.range()[-1], seeds.TRAIN.range()[-1] + 1)]
    out = []
    for span in spans:
        for start in range(span.start, span.stop, CHUNK):
            _, entries = training_scenarios(env_id, min(CHUNK, span.stop - start), start)
            out += [(start + i, e["scenario"]) for i, e in enumerate(entries)]
    return tuple(out)


@pytest.mark.parametrize("name", list_suites())
def test_no_range_draws_a_scenario_of_the_suite(name):
    """Every seed of every reset range drawn on the suite's training env, and the resample range's fresh draw of
    the suite, against the suite's entries: a plant the suite holds is never drawn where the plant is randomised;
    on EHSS-Nominal-v0 (one plant, no noise) only the distribution's own atoms can recur, the article's cases with
    its force or none, whatever the seed (the `paper` suites are three of them: no seed keeps them out)."""
    suite = load_suite(name)
    entries = [e["scenario"] for e in suite.entries]
    physical = {_physical(sc) for sc in entries}
    plants = {canonical_json(sc["params"]) for sc in entries}
    randomised = suite.training_env["id"] != "ehss_gym/EHSS-Nominal-v0"
    assert randomised == (len(plants) > 1)
    draws = [sc for _, sc in _reset_draws(suite.training_env["id"])]
    if suite.seed is not None:
        for r in RANGES.values():
            if r.how == "resample":
                draws += [e["scenario"] for e in build_suite(name, resample=r.first)["scenarios"][:r.count]]
    matched = [sc for sc in draws if _physical(sc) in physical]
    if randomised:
        assert not [sc for sc in draws if canonical_json(sc["params"]) in plants]
        assert matched == []
    else:
        atoms = _atoms()
        assert all((canonical_json(sc["trajectory"]), canonical_json(sc["force"])) in atoms for sc in matched)


def test_no_range_is_drawn_on_ehss_nominal():
    """So the article's cases (previous test) are in no draw of this repository: no plan, sweep, committed run or
    committed study result draws on EHSS-Nominal-v0, and no study defaults to it."""
    used = [yaml.safe_load(p.read_text())["env_id"] for p in PLANS]
    used += [g["env"] for p in SWEEPS for g in yaml.safe_load(p.read_text())["groups"].values()]
    used += [c["env_id"] for c in run_configs()]
    for folder in ("ablations", "rivals"):
        for path in (ROOT / "results" / "agents" / folder).rglob("*.json"):
            used += re.findall(r'"env_id": *"([^"]+)"', path.read_text())
    for module in ("dither", "compensation", "identify"):
        source = (ROOT / "agents" / "studies" / f"{module}.py").read_text()
        used += re.findall(r'"--env", default="([^"]+)"', source)
    assert len(used) > 100 and "ehss_gym/EHSS-Nominal-v0" not in used


# --- training runs: the train range, the eval range, resumes --------------------------------------------------------

def test_every_run_trains_and_evaluates_inside_its_ranges():
    configs = run_configs()
    assert len(configs) > 100
    train_end = seeds.TRAIN.first + seeds.TRAIN.count
    assert all(seeds.TRAIN.first <= c["seed"] and c["seed"] + c["n_envs"] <= train_end for c in configs)
    assert max(c["eval_envs"] for c in configs) <= seeds.EVAL_SCENARIOS


def test_resumed_runs_reseed_outside_every_study_range():
    """`--resume` reseeds env i with seed + T + i (T the checkpoint's steps), past TRAIN: for every run
    configuration none of those seeds is a study range's."""
    assert _resume_points({"n_envs": 256, "checkpoint_freq": 500_000, "n_timesteps": 3_000_000}) == [
        500_224, 1_000_192, 1_500_160, 2_000_128, 2_500_096]
    study = [r for r in STUDY_RANGES if r.how == "reset"]
    hits = set()
    for c in run_configs():
        for t in _resume_points(c):
            lo, hi = c["seed"] + t, c["seed"] + t + c["n_envs"]
            hits |= {(r.name, c["seed"], t) for r in study if lo < r.first + r.count and r.first < hi}
    assert hits == set()


# --- (3) plans, sweeps and the studies' defaults come from agents.seeds ---------------------------------------------

@pytest.mark.parametrize("path", PLANS, ids=lambda p: p.stem)
def test_a_plans_scenarios_are_a_range_of_the_table(path):
    plan = yaml.safe_load(path.read_text())
    firsts = {r.first: r for r in RANGES.values() if r.how == "reset" and r is not seeds.TRAIN}
    assert plan["scenario_seed"] in firsts
    assert plan["scenarios"] <= firsts[plan["scenario_seed"]].count


def test_the_plans_score_on_the_ablation_range():
    assert {yaml.safe_load(p.read_text())["scenario_seed"] for p in PLANS} == {seeds.ABLATION_SEED}


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_a_sweeps_resample_is_a_resample_seed_of_the_table(path):
    sweep = yaml.safe_load(path.read_text())
    if sweep.get("resample") is not None:
        assert sweep["resample"] in {r.first for r in RANGES.values() if r.how == "resample"}


class _Stop(Exception):
    pass


def _cli_defaults(monkeypatch, module, argv: list[str]) -> tuple[tuple, dict]:
    """The arguments `module.main(argv)` hands its `study` function (which is stopped there)."""
    calls = []

    def fake(*args, **kwargs):
        calls.append((args, kwargs))
        raise _Stop

    monkeypatch.setattr(module, "study", fake)
    with pytest.raises(_Stop):
        module.main(argv)
    return calls[0]


def test_the_studies_and_tuners_default_to_their_ranges(monkeypatch, tmp_path):
    import agents.rivals.grid as grid
    import agents.rivals.tpe as tpe
    import agents.studies.compensation as compensation
    import agents.studies.dither as dither
    import agents.studies.gain_schedule as gain_schedule
    import agents.studies.identify as identify
    import agents.train as train

    out = ["--out", str(tmp_path / "x"), "--quiet"]
    args, _ = _cli_defaults(monkeypatch, dither, out)
    assert args[4:6] == (seeds.ABLATION_SCENARIOS, seeds.ABLATION_SEED)
    args, _ = _cli_defaults(monkeypatch, compensation, ["--grid", "dither=0.1", *out])
    assert args[3:6] == (seeds.ABLATION_SCENARIOS, seeds.ABLATION_SEED, None)  # None: the holdout's default
    args, _ = _cli_defaults(monkeypatch, identify, out)
    assert args[1:3] == (seeds.IDENTIFY_SCENARIOS, seeds.IDENTIFY_SEED)
    args, _ = _cli_defaults(monkeypatch, gain_schedule, [str(tmp_path)])
    assert args[1] == seeds.RESAMPLE_SEED and args[2] <= seeds.RESAMPLE.count
    monkeypatch.undo()

    def defaults(fn):
        return {k: p.default for k, p in inspect.signature(fn).parameters.items() if p.default is not p.empty}

    assert defaults(grid.tune) == {"n": seeds.TUNE_SCENARIOS, "seed": seeds.TUNE_SEED, "progress": True}
    assert defaults(tpe.compare) == {"n": seeds.HOLDOUT_SCENARIOS, "seed": seeds.HOLDOUT_SEED}
    assert defaults(tpe.run_study)["seed"] == seeds.SAMPLER_SEED
    assert tpe.TRIAL_SCENARIOS <= seeds.TUNE_SCENARIOS
    for fn, r in ((dither.study, seeds.ABLATION), (compensation.study, seeds.ABLATION),
                  (identify.study, seeds.IDENTIFY)):
        assert (defaults(fn)["n"], defaults(fn)["seed"]) == (r.count, r.first), fn.__module__
    assert (compensation.HOLDOUT_SCENARIOS, compensation.HOLDOUT_SEED) == (seeds.HOLDOUT_SCENARIOS, seeds.HOLDOUT_SEED)
    assert train.EVAL_SEED == seeds.EVAL_SEED
    assert (grid.TUNE_SEED, grid.TUNE_SCENARIOS) == (seeds.TUNE_SEED, seeds.TUNE_SCENARIOS)


def test_no_module_writes_a_seed_of_the_table_itself():
    """The seeds are integers of agents/seeds.py alone: no other module of agents/ holds one as a literal."""
    values = {r.first for r in RANGES.values() if r.first > 0}
    found = []
    for path in sorted((ROOT / "agents").rglob("*.py")):
        if path.name == "seeds.py" and path.parent.name == "agents":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and type(node.value) is int and node.value in values:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value}")
    assert found == []


def test_the_committed_results_were_drawn_from_these_seeds():
    """The values are those every committed result was made with (so they regenerate to the bit)."""
    rivals = [json.loads(p.read_text()) for p in sorted((ROOT / "results/agents/rivals").glob("*/summary.json"))]
    assert rivals and {(r["tune_seed"], r["holdout_seed"], r["holdout_scenarios"]) for r in rivals} == {
        (seeds.TUNE_SEED, seeds.HOLDOUT_SEED, seeds.HOLDOUT_SCENARIOS)}
    ablations = ROOT / "results/agents/ablations"
    with_seed = [json.loads(p.read_text()) for p in sorted(ablations.glob("*.json"))]
    scenario_seeds = {r["scenario_seed"] for r in with_seed if "scenario_seed" in r}
    assert scenario_seeds == {seeds.ABLATION_SEED}
    identify = json.loads((ablations / "gain-identification.json").read_text())
    assert (identify["seed"], identify["scenarios"]) == (seeds.IDENTIFY_SEED, seeds.IDENTIFY_SCENARIOS)
    assert f"--seed {seeds.RESAMPLE_SEED} " in json.loads((ablations / "gains.json").read_text())["command"]
