"""Benchmark suites: fixed, hashed lists of scenarios that every policy is scored on.

A suite is committed data (`ehss_gym/benchmark/suites/<name>.json`), never edited by hand: `build_suite(name)` draws it
from documented seeds and `ehss-gym suites build` rewrites the files; `ehss-gym suites check` and tests/test_suite.py
prove that a rebuild gives the committed content (`matches_rebuild`). The committed files, hashes included, are
what the benchmark loads; a rebuild on another CPU can differ from them in the last bits of the random force's
and reference's amplitudes, which are scaled by a peak measured through numpy's sin and a matrix product, both of
whose vectorised paths depend on the CPU (on an AVX2 machine without AVX-512, 3 of nominal's 64 scenarios rebuilt
1 ulp off; which of the two differs was not isolated), so a rebuild is compared up to `REBUILD_RTOL`.

Each entry is a scenario (`Scenario.to_dict()`, noise seed included) with its metric window [t0, t1] in
seconds: the episode is scored up to t1 (its length) over t0 <= t <= t1.

Seeds: scenario i of a suite with seed s is drawn from `numpy.random.SeedSequence(s, spawn_key=(i,))`.
`reset(seed=n)` of a Gymnasium env seeds `SeedSequence(n)` with an empty spawn key, so no training seed ever
reproduces a suite's draw: the suites' seeds are disjoint from every training run's by construction.

The hash is the sha256 of the canonical JSON of everything but the hash itself (sorted keys, no whitespace,
floats as Python's shortest round-trip repr); every result carries it.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import PAPER_TASKS
from ..distributions import DEFAULT_SENSOR_NOISE, TRAINING_ENVS
from ..disturbances import paper_force
from ..params import PlantParams
from ..scenario import DEFAULT_RANGES, Scenario, ScenarioSampler
from ..signals import AtanSine, Constant, MultiSine, Signal, SmoothSteps, sine
from ..task import TaskConfig
from ..trajectories import PAPER_CASES, paper_trajectory

SUITE_DIR = Path(__file__).parent / "suites"
SUITE_VERSION = 1
CONTROL_RATE = 1000.0
#: Length and metric window of the randomised suites [s]: the first second (references ramp in over 0.5-1 s,
#: steps start after 0.5 s) is the transient left out of the metrics.
EPISODE = 5.0
TRANSIENT = 1.0

#: Held-out plant ranges: outside EHSS-v0's (`DEFAULT_RANGES`, which contain every other training range) on
#: mass, spring, damping and valve gain; inside on the rest.
HELD_OUT_RANGES: dict[str, tuple[float, float, str]] = {
    **DEFAULT_RANGES,
    "m_p": (0.88, 1.05, "uniform"),
    "k": (13000.0, 16000.0, "uniform"),
    "f_v": (60.0, 85.0, "uniform"),
    "k_t": (0.70 * 5.656e-8, 0.85 * 5.656e-8, "uniform"),
}

_DESCRIPTIONS = {
    "paper": (
        "The reference article's three cases (normal, low, fast: x_d = 10 atan(sin(omega t)) (1 - e^-t)/0.7854 mm "
        "with omega = pi, 0.2 pi, 4 pi rad/s; its force f(t) = 20 atan(sin(0.8 pi t)) (1 - e^-t)/0.7854 N) on "
        "Table 1's plant at P_s = 7.43 MPa, no sensor noise, sensors='pressure' (position and chamber pressures: "
        "velocity and acceleration must be estimated). Episodes of 10, 30 and 5 s; metrics over the last two "
        "reference periods, as the article's Tables 2-4. Deterministic, so no seed. Training distribution: "
        "EHSS-Nominal-v0 (the same plant, every trajectory and force class)."),
    "paper-oracle": (
        "The 'paper' suite with sensors='full': exact position, velocity, acceleration and pressures, the oracle "
        "setting the article's own simulations appear to use. Training distribution: EHSS-Nominal-v0 with "
        "sensors='full'."),
    "nominal": (
        "Table 1's plant (P_s = 7.43 MPa) without noise; reference and force classes drawn over all classes "
        "('mixed': sine, multisine, chirp, steps, random, the article's; force: the article's, none, constant, "
        "step, multisine, random). 5 s episodes, metrics after the first second. Isolates tracking of varied "
        "references from plant uncertainty. Drawn from EHSS-Nominal-v0's distribution."),
    "robust": (
        "The region the article's stability result covers: plant parameters uniform over a box all of whose "
        "corners give alpha inside the article's projection bounds (alpha1 in [5e-5, 7e-5], alpha2 in "
        "[0.03, 0.07], alpha3 in [2.5, 3.5], alpha4 in [8e-3, 20.2e-3]; each alpha is monotone in each "
        "parameter, so the corners bound the box). Table 1's plant sits next to alpha1's upper bound, so the box "
        "is one-sided: m_p 0.67-0.762 kg, beta_e 2.0-2.3e8 Pa, k_t 1-1.03x nominal, P_s 7.43-7.9 MPa, f_v "
        "108-130 N s/m, k 10000-12500 N/m, C_t 0.9-1.5e-13 m^3/(s Pa); the disturbance Delta drawn through the "
        "leakage flows q_1, q_2 (0-5e-12 m^3/s) and all force classes; all trajectory classes; EHSS-v0's sensor "
        "noise. 5 s, metrics after 1 s. Drawn from EHSS-Robust-v0's distribution."),
    "wide": (
        "EHSS-v0's default ranges: m_p 0.65-0.88 kg, k 9000-13000 N/m, f_v 85-120 N s/m, beta_e 2e8-1.5e9 Pa "
        "(log-uniform, entrained air to clean oil), C_t 5e-14-2e-13 (log), k_t +-15 %, P_s 7.0-7.9 MPa, q_1, q_2 "
        "0-5e-12 m^3/s; all trajectory and force classes; EHSS-v0's sensor noise. Goes far outside the article's "
        "alpha bounds: stiff oil (beta_e above about 0.8 GPa) makes fixed-gain controllers limit-cycle. 5 s, "
        "metrics after 1 s. Drawn from EHSS-v0's distribution."),
    "realistic": (
        "The 'wide' plant plus the non-idealities the article leaves out. Servo-valve spool as a second-order "
        "lag at 80-200 Hz (log-uniform), damping 0.5-0.9: the bandwidth range of flapper-nozzle and direct-drive "
        "servo valves (Merritt, Hydraulic Control Systems, 1967, ch. 5; Jelali and Kroll, Hydraulic Servo-systems, "
        "2003, ch. 3; manufacturers' data sheets quote 90-degree phase points of 100-200 Hz). Stribeck friction "
        "[F_c + (F_s - F_c) exp(-(v/v_s)^2)] sign(v): F_c 5-20 N, F_s 20-35 N, v_s 5-20 mm/s (log), i.e. 10-30 % "
        "of the actuator force these references need (Armstrong-Helouvry, Dupont and Canudas de Wit, Automatica "
        "30(7), 1994). Valve dead zone 0-0.1 V (up to 1 % of the 10 V input; spool overlap, Jelali and Kroll "
        "ch. 3). A one-sample (1 ms) computation delay. Position noise 0.1-1 um (log) with 0.1 um quantisation "
        "(incremental encoders and LVDTs at this stroke), pressure noise 10-50 kPa (log; 0.1-0.5 % of a 10 MPa "
        "transducer's full scale) with 1 kPa quantisation. 5 s, metrics after 1 s. Drawn from "
        "EHSS-Realistic-v0's distribution."),
    "held-out": (
        "What no registered training distribution (EHSS-v0, -Nominal, -Robust, -Realistic) contains. Plant: "
        "m_p 0.88-1.05 kg, k 13000-16000 N/m, f_v 60-85 N s/m and k_t 0.70-0.85x nominal, all outside EHSS-v0's "
        "ranges (which contain the others'); beta_e, C_t, P_s, q_1, q_2 inside them; EHSS-v0's sensor noise. "
        "References at frequencies training never reaches (no training class has a component above 3 Hz: the "
        "'random' class's cutoff is at most 3 Hz, every other class and the article's cases at most 2 Hz; steps "
        "rise in at least 0.05 s): a sine of 2-5 mm at 3.2-5 Hz, the article's atan(sin) shape of 3-6 mm at "
        "3.2-5 Hz, a two-tone 2-4 mm multisine with both components in 3.2-5 Hz, or steps of +-8 mm rising in "
        "0.02-0.04 s; one chosen uniformly. Loads beyond training's 40 N: a constant 40-60 N (either sign) or a "
        "1-5 Hz sine of 40-60 N peak. 5 s, metrics after 1 s. Training distribution named: EHSS-v0."),
}

#: name -> (seed, number of scenarios, training env id, training kwargs, sensors)
SUITES: dict[str, tuple[int | None, int, str, dict[str, Any], str]] = {
    "paper": (None, 3, "ehss_gym/EHSS-Nominal-v0", {}, "pressure"),
    "paper-oracle": (None, 3, "ehss_gym/EHSS-Nominal-v0", {"sensors": "full"}, "full"),
    "nominal": (20261, 64, "ehss_gym/EHSS-Nominal-v0", {}, "pressure"),
    "robust": (20262, 128, "ehss_gym/EHSS-Robust-v0", {}, "pressure"),
    "wide": (20263, 128, "ehss_gym/EHSS-v0", {}, "pressure"),
    "realistic": (20264, 128, "ehss_gym/EHSS-Realistic-v0", {}, "pressure"),
    "held-out": (20265, 128, "ehss_gym/EHSS-v0", {}, "pressure"),
}


def list_suites() -> list[str]:
    """Names of the built-in suites, from the article's cases to the held-out one."""
    return list(SUITES)


@dataclass(frozen=True)
class Suite:
    """A suite as loaded from its file: see the module docstring for the fields."""

    name: str
    version: int
    description: str
    seed: int | None
    training_env: dict[str, Any]
    env_kwargs: dict[str, Any]
    entries: tuple[dict[str, Any], ...]
    sha256: str

    def __len__(self) -> int:
        return len(self.entries)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "version": self.version, "description": self.description, "seed": self.seed,
                "training_env": self.training_env, "env_kwargs": self.env_kwargs, "scenarios": list(self.entries),
                "sha256": self.sha256}


def canonical_json(obj: Any) -> str:
    """The JSON text that hashes are taken of: sorted keys, no whitespace, shortest round-trip floats."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True)


def content_hash(content: dict[str, Any]) -> str:
    """sha256 (hex) of the canonical JSON of a suite's content without its "sha256" entry."""
    body = {key: value for key, value in content.items() if key != "sha256"}
    return hashlib.sha256(canonical_json(body).encode("ascii")).hexdigest()


def scenario_rng(seed: int, i: int) -> np.random.Generator:
    """The generator of scenario i of a suite drawn with `seed` (see the module docstring)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))


def _entry(scenario: Scenario, t0: float, t1: float, label: str) -> dict[str, Any]:
    return {"label": label, "scenario": scenario.to_dict(), "window": [t0, t1]}


def _paper_entries() -> list[dict[str, Any]]:
    out = []
    for case, t1 in PAPER_TASKS.values():
        period = 2.0 * math.pi / PAPER_CASES[case]
        sc = Scenario(PlantParams(), paper_trajectory(case), paper_force(), noise_seed=0)
        out.append(_entry(sc, t1 - 2.0 * period, t1, case))
    return out


def _held_out_trajectory(rng: np.random.Generator) -> Signal:
    kind = int(rng.integers(4))
    omega = 2.0 * math.pi * rng.uniform(3.2, 5.0)
    if kind == 0:
        return sine(rng.uniform(0.002, 0.005), omega, rng.uniform(0.0, 2.0 * math.pi), ramp_tau=0.5)
    if kind == 1:
        return AtanSine(amplitude=rng.uniform(0.003, 0.006), omega=omega, ramp_tau=0.5)
    if kind == 2:
        amps = rng.uniform(0.3, 1.0, 2)
        amps *= rng.uniform(0.002, 0.004) / amps.sum()
        return MultiSine(tuple(amps), tuple(2.0 * math.pi * rng.uniform(3.2, 5.0, 2)),
                         tuple(rng.uniform(0.0, 2.0 * math.pi, 2)), ramp_tau=0.5)
    n = int(rng.integers(2, 5, endpoint=True))
    times = 0.5 + np.cumsum(rng.uniform(0.6, 1.0, n))
    levels = rng.uniform(-0.008, 0.008, n)
    return SmoothSteps(tuple(times), tuple(np.diff(levels, prepend=0.0)), rng.uniform(0.02, 0.04))


def _held_out_force(rng: np.random.Generator) -> Signal:
    peak = rng.uniform(40.0, 60.0) * rng.choice([-1.0, 1.0])
    if rng.integers(2) == 0:
        return Constant(peak, ramp_tau=rng.uniform(0.2, 1.0))
    return sine(peak, 2.0 * math.pi * rng.uniform(1.0, 5.0), rng.uniform(0.0, 2.0 * math.pi), ramp_tau=0.5)


def _draw(name: str, seed: int, n: int) -> list[dict[str, Any]]:
    """n scenarios of suite `name`'s distribution, scenario i from `scenario_rng(seed, i)`."""
    _, _, env_id, _, _ = SUITES[name]
    if name == "held-out":
        plant = ScenarioSampler(PlantParams(**DEFAULT_SENSOR_NOISE), "normal", "none", True, HELD_OUT_RANGES)
    else:
        plant = TaskConfig(**TRAINING_ENVS[env_id]).sampler
    out = []
    for i in range(n):
        rng = scenario_rng(seed, i)
        sc = plant.sample(rng)
        if name == "held-out":
            sc = Scenario(sc.params, _held_out_trajectory(rng), _held_out_force(rng))
        sc = Scenario(sc.params, sc.trajectory, sc.force, noise_seed=int(rng.integers(0, 2**53)))
        out.append(_entry(sc, TRANSIENT, EPISODE, f"{name}-{i:03d}"))
    return out


def build_suite(name: str, resample: int | None = None) -> dict[str, Any]:
    """The content of suite `name` (with its "sha256"), drawn from its documented seed, or with seed
    `resample` instead: a fresh draw of the same size from the same distribution (a deterministic suite such
    as "paper" has nothing to resample and refuses)."""
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; valid: {list_suites()}")
    if resample is not None and (isinstance(resample, bool) or not isinstance(resample, int) or resample < 0):
        raise ValueError(f"resample must be an integer seed >= 0, got {resample!r}")
    seed, n, env_id, train_kwargs, sensors = SUITES[name]
    if seed is None:
        if resample is not None:
            raise ValueError(f"suite {name!r} is deterministic (the article's cases): nothing to resample")
        entries = _paper_entries()
    else:
        if resample is not None:
            seed = resample
        entries = _draw(name, seed, n)
    duration = max(entry["window"][1] for entry in entries)
    content = {"name": name, "version": SUITE_VERSION, "description": _DESCRIPTIONS[name], "seed": seed,
               "training_env": {"id": env_id, "kwargs": train_kwargs},
               "env_kwargs": {"sensors": sensors, "control_rate": CONTROL_RATE, "duration": duration},
               "scenarios": entries}
    # a JSON round trip, so that the hash is of exactly what a file holds (tuples become lists)
    content = json.loads(canonical_json(content))
    content["sha256"] = content_hash(content)
    return content


#: relative tolerance of `matches_rebuild` on floats: a few units in the last place of a double
REBUILD_RTOL = 1e-13


def matches_rebuild(committed: Any, rebuilt: Any, rtol: float = REBUILD_RTOL) -> bool:
    """Whether a suite's `rebuilt` content (`build_suite`) is its `committed` content: the same keys, lists,
    strings and integers, floats equal to `rtol` (module docstring), the hash left out (it changes with any bit)."""
    if isinstance(committed, dict):
        keys = set(committed) - {"sha256"}
        return (isinstance(rebuilt, dict) and keys == set(rebuilt) - {"sha256"}
                and all(matches_rebuild(committed[k], rebuilt[k], rtol) for k in keys))
    if isinstance(committed, list):
        return (isinstance(rebuilt, list) and len(committed) == len(rebuilt)
                and all(matches_rebuild(a, b, rtol) for a, b in zip(committed, rebuilt, strict=True)))
    if isinstance(committed, float) and isinstance(rebuilt, float):
        return committed == rebuilt or math.isclose(committed, rebuilt, rel_tol=rtol, abs_tol=0.0)
    return type(committed) is type(rebuilt) and committed == rebuilt


def suite_text(content: dict[str, Any]) -> str:
    """The file text of a suite: indented for reading; the hash is of the canonical form."""
    return json.dumps(content, indent=1, allow_nan=True) + "\n"


def build_all(out: str | Path = SUITE_DIR) -> dict[str, str]:
    """Rewrite every built-in suite file in `out`; returns name -> sha256."""
    from ..io import write_atomic

    hashes = {}
    for name in SUITES:
        content = build_suite(name)
        write_atomic(Path(out) / f"{name}.json", suite_text(content))
        hashes[name] = content["sha256"]
    return hashes


def suite_from_dict(content: dict[str, Any]) -> Suite:
    """A `Suite` from file content; a wrong hash or a malformed entry raises `ValueError`."""
    keys = {"name", "version", "description", "seed", "training_env", "env_kwargs", "scenarios", "sha256"}
    if not isinstance(content, dict) or set(content) != keys:
        got = sorted(content) if isinstance(content, dict) else type(content).__name__
        raise ValueError(f"a suite needs exactly the keys {sorted(keys)}, got {got}")
    digest = content_hash(content)
    if digest != content["sha256"]:
        raise ValueError(f"suite {content['name']!r}: content hash {digest} differs from its sha256 "
                         f"{content['sha256']} (edited by hand? rebuild with `ehss-gym suites build`)")
    for entry in content["scenarios"]:
        Scenario.from_dict(entry["scenario"])
        t0, t1 = entry["window"]
        if not 0 <= t0 < t1 <= content["env_kwargs"]["duration"]:
            raise ValueError(f"suite {content['name']!r}, {entry['label']}: bad window {entry['window']!r}")
    return Suite(content["name"], content["version"], content["description"], content["seed"],
                 content["training_env"], content["env_kwargs"], tuple(content["scenarios"]), content["sha256"])


def rebuild_matches(name: str) -> bool:
    """Whether the committed file of the built-in suite `name` passes its own hash check (else `ValueError`, as
    `load_suite`) and matches its rebuild (`matches_rebuild`)."""
    content = _read_content(name)
    suite_from_dict(content)
    return matches_rebuild(content, build_suite(name))


def _read_content(spec: str | Path) -> dict[str, Any]:
    """The parsed file of a built-in suite by name, or of a suite file by path (not checked)."""
    path = Path(spec)
    if str(spec) in SUITES:
        path = SUITE_DIR / f"{spec}.json"
    elif not path.is_file():
        raise ValueError(f"unknown suite {str(spec)!r}: neither a built-in name {list_suites()} nor a file")
    try:
        return json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"suite file {str(spec)!r} is not valid JSON ({exc})") from exc


def load_suite(spec: str | Path) -> Suite:
    """A built-in suite by name, or a suite file by path (hash checked)."""
    return suite_from_dict(_read_content(spec))
