"""The seeds of every training distribution and study draw, in one place; tests/test_seeds.py proves them disjoint
from one another and from the benchmark suites.

Scenarios are drawn from a seed in one of two ways:

- **reset**: `reset(seed=s)` of a vector env of n envs seeds env i with s + i (the generator of
  `gymnasium.utils.seeding.np_random(s + i)`, from `numpy.random.SeedSequence(s + i)`, whose spawn key is empty);
  a draw of n scenarios from seed s is the range [s, s + n). A training env's later episodes go on with its
  generator; the draws below never reseed.
- **resample**: `ehss_gym.benchmark.suite.build_suite(name, resample=s)` draws scenario i of a fresh suite from
  `SeedSequence(s, spawn_key=(i,))`, as every seeded suite draws its own from its seed
  (`ehss_gym.benchmark.suite.SUITES`: nominal 20261, robust 20262, wide 20263, realistic 20264, held-out 20265).

So the two ways never meet: every reset draw starts from an empty spawn key and every suite or resample scenario
from the spawn key (i,), whatever the numbers (`TRAIN` holds 20261-20265 as reset seeds, which draw nothing of
the suites'). Reset ranges must not overlap one another, and a resample seed must differ from every suite's
seed and from every other resample seed. The article's `paper` suites have no seed: they are the article's
three cases, which EHSS-Nominal-v0 itself draws whenever it picks the article's reference and force (about 3 %
of its scenarios), so no seed keeps them out of that distribution's draws; no study or training here runs on it.

Each range R below is a `SeedRange` constant (`RANGES` holds them all by name) and R_SEED, R_SCENARIOS its first
seed and count, which the modules that draw import (`TRAIN` has no such pair; `RESAMPLE` only `RESAMPLE_SEED`):

| range    | first     | count     | how      | drawn by: env i (reset) or scenario i (resample) of a draw gets  |
|----------|-----------|-----------|----------|------------------------------------------------------------------|
| train    | 0         | 1,000,000 | reset    | `ehss-gym train --seed S`: S + i, with S + n_envs <= 1,000,000   |
| eval     | 1,000,003 | 32        | reset    | `agents.train`'s periodic evaluations: 1,000,003 + i, i < eval_envs |
| tune     | 2,000,003 | 64        | reset    | `agents.rivals.grid` (64); `agents.rivals.tpe`: trials (the first |
|          |           |           |          | `TRIAL_SCENARIOS`, 32), re-ranking (64): 2,000,003 + i           |
| ablation | 3,000,017 | 64        | reset    | every plan's `scenario_seed` (`agents/studies/plans/*.yml`, its  |
|          |           |           |          | observation jitter too), `agents.studies.dither`,                |
|          |           |           |          | `agents.studies.compensation`'s ranking: 3,000,017 + i           |
| holdout  | 4,000,037 | 128       | reset    | `agents.rivals.tpe.compare`, `agents.studies.compensation`'s     |
|          |           |           |          | held-back re-score: 4,000,037 + i                                |
| identify | 5,000,011 | 512       | reset    | `agents.studies.identify`: 5,000,011 + i                         |
| resample | 777,001   | 128       | resample | `agents.studies.gain_schedule` (the first `--scenarios`, 64, of  |
|          |           |           |          | its fresh draw), a sweep file's `resample:`:                     |
|          |           |           |          | `SeedSequence(777001, spawn_key=(i,))`, i < the suite's size     |

A count is the most scenarios the range's users draw (the resample count: the largest seeded suite); a study
run with more (`--scenarios`) leaves its range. The committed runs use S = 0-4 (`agents/sweeps/main.yml`, the
plans) and S = 100 (the gain-schedule study's runs) with up to 256 envs.

Resumed runs: `ehss-gym train --resume` reseeds env i with S + T + i, T the checkpoint's step count (the first
multiple of n_envs at or above a multiple of `checkpoint_freq`), in `TRAIN` below 1,000,000 and past it above;
for every configuration of this repository these seeds lie in no other range (tests/test_seeds.py), but a new
one can land there (e.g. 256 envs with a checkpoint at T = 999,936 and S <= 98 would train on the eval range).

Not scenario seeds: `SAMPLER_SEED`, the TPE sampler's (trial t uses `TPESampler(seed=SAMPLER_SEED + t)`), the
fold split of `agents.studies.identify.folds_of` and the bootstrap's `ehss_gym.benchmark.scoring.BOOTSTRAP_SEED`.
"""

from __future__ import annotations

from dataclasses import dataclass

#: the ways a seed draws scenarios (module docstring)
HOW = ("reset", "resample")


@dataclass(frozen=True)
class SeedRange:
    """The seeds one use draws its scenarios from: `count` scenarios from `first`, drawn `how` ("reset": env i
    gets first + i; "resample": scenario i from `SeedSequence(first, spawn_key=(i,))`); `what` says who draws."""

    name: str
    first: int
    count: int
    how: str
    what: str

    def __post_init__(self) -> None:
        if self.how not in HOW:
            raise ValueError(f"{self.name}: how must be one of {HOW}, got {self.how!r}")
        for field, low in (("first", 0), ("count", 1)):
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{self.name}: {field} must be an integer >= {low}, got {value!r}")

    def range(self) -> range:
        """The integers handed to the draws: first .. first + count - 1 for "reset", `first` alone for
        "resample" (whose scenarios differ by spawn key)."""
        return range(self.first, self.first + (self.count if self.how == "reset" else 1))

    def keys(self) -> frozenset[tuple[int, tuple[int, ...]]]:
        """(entropy, spawn key) of the `numpy.random.SeedSequence` of every scenario the range draws."""
        if self.how == "reset":
            return frozenset((seed, ()) for seed in self.range())
        return frozenset((self.first, (i,)) for i in range(self.count))

    def overlap(self, other: SeedRange) -> int:
        """How many scenarios this range and `other` draw from the same `SeedSequence` (`keys()` in common,
        counted without listing them): none between a reset and a resample range (empty spawn key against
        (i,)), the common seeds of two reset ranges, the common spawn keys of two resample ranges of one seed."""
        if self.how != other.how:
            return 0
        if self.how == "reset":
            return max(0, min(self.first + self.count, other.first + other.count) - max(self.first, other.first))
        return min(self.count, other.count) if self.first == other.first else 0


TRAIN = SeedRange("train", 0, 1_000_000, "reset",
                  "training envs of `ehss-gym train --seed S` (env i gets S + i, S + n_envs <= 1,000,000)")
EVAL = SeedRange("eval", 1_000_003, 32, "reset", "agents.train's periodic evaluations (eval_envs)")
TUNE = SeedRange("tune", 2_000_003, 64, "reset", "agents.rivals.grid and agents.rivals.tpe's trials and re-ranking")
ABLATION = SeedRange("ablation", 3_000_017, 64, "reset",
                     "the ablation plans' scenario_seed, agents.studies.dither, agents.studies.compensation's ranking")
HOLDOUT = SeedRange("holdout", 4_000_037, 128, "reset",
                    "agents.rivals.tpe.compare and agents.studies.compensation's held-back re-score")
IDENTIFY = SeedRange("identify", 5_000_011, 512, "reset", "agents.studies.identify")
RESAMPLE = SeedRange("resample", 777_001, 128, "resample",
                     "agents.studies.gain_schedule's fresh draws, a sweep file's resample")

#: every range by name
RANGES: dict[str, SeedRange] = {r.name: r for r in (TRAIN, EVAL, TUNE, ABLATION, HOLDOUT, IDENTIFY, RESAMPLE)}

EVAL_SEED, EVAL_SCENARIOS = EVAL.first, EVAL.count
TUNE_SEED, TUNE_SCENARIOS = TUNE.first, TUNE.count
ABLATION_SEED, ABLATION_SCENARIOS = ABLATION.first, ABLATION.count
HOLDOUT_SEED, HOLDOUT_SCENARIOS = HOLDOUT.first, HOLDOUT.count
IDENTIFY_SEED, IDENTIFY_SCENARIOS = IDENTIFY.first, IDENTIFY.count
RESAMPLE_SEED = RESAMPLE.first
#: the TPE sampler's seed (trial t: SAMPLER_SEED + t); draws no scenario
SAMPLER_SEED = 0


def suite_ranges() -> dict[str, SeedRange]:
    """Built-in seeded suite name -> its own draw as a resample range (seed, size): scenario i from
    `SeedSequence(seed, spawn_key=(i,))`. The paper suites, which have no seed, are left out."""
    from ehss_gym.benchmark.suite import SUITES

    return {name: SeedRange(name, seed, n, "resample", f"the benchmark suite {name!r}")
            for name, (seed, n, *_) in SUITES.items() if seed is not None}
