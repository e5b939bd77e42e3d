"""What a fixed dither does to a rival: is the learned residuals' chatter a dither against dead zone and friction?

Every residual trained on EHSS-Realistic-v0 that learned a large correction ended by chattering
(results/agents/ablations/README.md, rounds 5-11), and the chattering policies had the lowest errors: 61 um
against the base's 158 um on the ablations' training scenarios (round 10). The realistic plant has what the
article's has not: a valve dead zone and Stribeck friction, the two nonlinearities against which hydraulics
engineers add a dither, a small periodic signal on the valve command that keeps the spool and the rod from
sticking. This study adds a fixed sinusoidal dither to the base controller's command (`baselines.EsoArise`'s
`dither`, `dither_frequency`),

    u_k = clip(u_base,k + A sin(2 pi f k dt), -1, 1)      (action units, u / u_max; k from the episode's start)

for a grid of amplitudes A and frequencies f, on fresh training scenarios of a plant task (never a suite), and
scores each with the ablations' scorer (`agents.episodes.run_scenarios`: IQM of the mean |e| after 1 s, the
evaluator's limit-cycle flag, which fires when the command's RMS above 10 Hz exceeds 0.02; in closed loop the
command carries what the loop leaves of the dither, see `baselines.eso_arise`), with the paired geometric-mean
ratio to the base alone and, per plant parameter, the Spearman rank correlation of the per-scenario log ratio
with that parameter (which plants the dither helps).

    ehss-gym study dither --env ehss_gym/EHSS-Realistic-v0 --base eso-arise-tuned-realistic \\
        --out results/agents/ablations/dither-realistic
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

import numpy as np

#: the ablations' training scenarios (`agents.seeds.ABLATION`, the plans' `scenario_seed`), so that the rows compare
#: with the ablation tables' "base alone" and learned residuals
from agents.seeds import ABLATION_SCENARIOS as SCENARIOS
from agents.seeds import ABLATION_SEED as SEED

#: dither amplitudes [action units] and frequencies [Hz] of the grid
AMPLITUDES = (0.01, 0.015, 0.02, 0.03, 0.05)
FREQUENCIES = (50.0, 100.0, 150.0, 250.0)
#: plant parameters whose rank correlation with the dither's per-scenario gain is reported (where the task draws them)
PARAMETERS = ("u_dead", "F_c", "F_s", "v_s", "valve_omega", "beta_e", "noise_x", "delay_steps")


def rank_correlations(log_ratio: np.ndarray, params: Sequence[dict[str, Any]]) -> dict[str, float]:
    """Spearman's rho of `log_ratio` (per scenario) with each of `PARAMETERS` that varies over the scenarios; none
    where the ratio itself does not vary (rho is undefined)."""
    from scipy.stats import spearmanr

    out: dict[str, float] = {}
    if not np.ptp(log_ratio) > 0:
        return out
    for name in PARAMETERS:
        values = np.array([float(p.get(name, np.nan)) for p in params])
        if np.isfinite(values).all() and np.ptp(values) > 0:
            out[name] = float(spearmanr(values, log_ratio).statistic)
    return out


def study(env_id: str, base: str, amplitudes: Sequence[float] = AMPLITUDES,
          frequencies: Sequence[float] = FREQUENCIES, n: int = SCENARIOS, seed: int = SEED,
          progress: bool = True) -> dict[str, Any]:
    """The base alone and every (amplitude, frequency) of the grid on the same n training scenarios of `env_id`
    (env i seeded seed + i), with the paired ratio to the base and the rank correlations (module docstring)."""
    from tqdm import tqdm

    from agents.episodes import run_scenarios, scored_errors
    from agents.rivals.gainsets import training_scenarios
    from agents.tasks.base import plant_kwargs
    from baselines import make_policy
    from ehss_gym import EHSSVectorEnv
    from ehss_gym.benchmark.scoring import paired_ratio_by_scenario

    if not amplitudes or not frequencies:
        raise ValueError(f"need at least one amplitude and one frequency, got {list(amplitudes)}, {list(frequencies)}")

    def run(dither: dict[str, float]) -> dict[str, Any]:
        return run_scenarios(lambda plant: make_policy(base, plant, **{k: v * plant.config.u_max if k == "dither"
                                                                       else v for k, v in dither.items()}),
                             env_id, n, seed)

    _, entries = training_scenarios(env_id, n, seed)
    params = [entry["scenario"]["params"] for entry in entries]
    try:
        make_policy(base, EHSSVectorEnv(1, **plant_kwargs(env_id)), dither=0.0)
    except TypeError:
        raise ValueError(f"the base {base!r} takes no dither (ESO-ARISE, ARISE and their tuned rivals do)") from None
    alone = run({})
    base_error = scored_errors(alone["mean_abs_error"])
    rows = []
    grid = [(float(a), float(f)) for a in amplitudes for f in frequencies]
    for amplitude, frequency in tqdm(grid, desc=f"dither on {n} scenarios", unit="setting", disable=not progress):
        result = run({"dither": amplitude, "dither_frequency": frequency})
        error = scored_errors(result["mean_abs_error"])
        rows.append({"amplitude": amplitude, "frequency_hz": frequency, **result,
                     "vs_base": paired_ratio_by_scenario(error, base_error),
                     "rank_correlations": rank_correlations(np.log10(error / base_error), params)})
    return {"env_id": env_id, "base": base, "scenarios": n, "scenario_seed": seed, "base_alone": alone,
            "rows": rows}


def table(result: dict[str, Any]) -> str:
    """The study as Markdown: one row per setting, the base alone first."""
    from ehss_gym.benchmark.runner import LIMIT_CYCLE_HZ, LIMIT_CYCLE_RMS
    from ehss_gym.benchmark.suite import TRANSIENT

    alone = result["base_alone"]
    names = sorted({name for row in result["rows"] for name in row["rank_correlations"]})
    lines = [f"# A fixed dither on {result['base']} ({result['env_id']})", "",
             f"{result['scenarios']} training scenarios (seeds {result['scenario_seed']} + i, not a suite). u = "
             f"u_base + A sin(2 pi f t) (action units); IQM of the per-scenario mean |e| after {TRANSIENT:g} s; limit "
             f"cycle = the evaluator's flag (RMS above {LIMIT_CYCLE_HZ:g} Hz over {LIMIT_CYCLE_RMS:g}); ratio = paired "
             "geometric mean of the per-scenario error "
             "over the base's, with its 95 % bootstrap interval; rho = Spearman's rank correlation of the "
             "per-scenario log ratio with a plant parameter (negative: the dither helps more where it is larger).",
             "", "| A | f [Hz] | IQM mean abs(e) [um] | median [um] | median u_hf_rms | limit cycles | failures | "
             "ratio to the base | " + " | ".join(f"rho {n}" for n in names) + " |",
             "|" + "---|" * (8 + len(names)),
             f"| base alone | - | {alone['iqm'] * 1e6:.1f} | {alone['median'] * 1e6:.1f} | "
             f"{alone['median_u_hf_rms']:.4f} | {alone['limit_cycle_rate']:.0%} | {alone['failures']:.0%} | 1 | "
             + " | ".join("-" for _ in names) + " |"]
    for row in result["rows"]:
        ratio = row["vs_base"]
        lines.append(f"| {row['amplitude']:g} | {row['frequency_hz']:g} | {row['iqm'] * 1e6:.1f} | "
                     f"{row['median'] * 1e6:.1f} | {row['median_u_hf_rms']:.4f} | {row['limit_cycle_rate']:.0%} | "
                     f"{row['failures']:.0%} | {ratio['ratio']:.3f} [{ratio['ci95'][0]:.3f}, {ratio['ci95'][1]:.3f}] | "
                     + " | ".join(f"{row['rank_correlations'].get(n, float('nan')):+.2f}" for n in names) + " |")
    return "\n".join(lines) + "\n"


def _numbers(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def main(argv: list[str] | None = None, prog: str = "ehss-gym study dither") -> int:
    from agents.studies import study_main

    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="ehss_gym/EHSS-Realistic-v0", help="plant task")
    parser.add_argument("--base", default="eso-arise-tuned-realistic", help="base controller")
    parser.add_argument("--amplitudes", type=_numbers, default=list(AMPLITUDES), help="A [action units], a,b,...")
    parser.add_argument("--frequencies", type=_numbers, default=list(FREQUENCIES), help="f [Hz], a,b,...")
    parser.add_argument("--scenarios", type=int, default=SCENARIOS, help="training scenarios")
    parser.add_argument("--seed", type=int, default=SEED, help="seed of the scenarios (env i gets seed + i)")
    return study_main(parser, argv, lambda args: study(args.env, args.base, args.amplitudes, args.frequencies,
                                                       args.scenarios, args.seed, progress=not args.quiet), table)

