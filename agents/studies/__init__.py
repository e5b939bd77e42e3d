"""One-off studies of the learning half, each run on fresh training scenarios (never on a benchmark suite) and
started one way: `ehss-gym study NAME [ARGS...]` (`ehss-gym study NAME --help` lists a study's arguments).

| name          | module                          | what it asks                                                  |
|---------------|---------------------------------|---------------------------------------------------------------|
| ablation      | `agents.studies.ablation`       | variants x seeds of a plan (`agents/studies/plans/*.yml`)     |
| dither        | `agents.studies.dither`         | what a fixed dither on a rival's command buys                 |
| compensation  | `agents.studies.compensation`   | dither, dead-zone feedforward, pressure feedback on a rival   |
| identify      | `agents.studies.identify`       | can the best gain set per scenario be read from observations  |
| gain-bound    | `agents.studies.gain_bound`     | per suite scenario the best of the grid's gains, in hindsight |
| gain-schedule | `agents.studies.gain_schedule`  | trained gain schedulers against their rival                   |

Each module has `main(argv, prog)`; results go to `results/agents/ablations/` (the gain bound:
`results/agents/gain-bound/`).
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable, Sequence
from typing import Any

#: study name -> (module, one line on what it asks)
STUDIES = {
    "ablation": ("agents.studies.ablation", "variants x seeds of a plan file, trained and scored"),
    "dither": ("agents.studies.dither", "a fixed dither on a rival's command, over amplitudes x frequencies"),
    "compensation": ("agents.studies.compensation", "dither, dead-zone feedforward and pressure feedback on a rival"),
    "identify": ("agents.studies.identify", "can a policy tell from its observations which gain set suits a plant"),
    "gain-bound": ("agents.studies.gain_bound", "per suite scenario the best of the grid's gain sets (a bound)"),
    "gain-schedule": ("agents.studies.gain_schedule", "trained gain schedulers against their rival"),
}


def run_study(name: str, argv: Sequence[str]) -> int:
    """Run the study `name` (`STUDIES`) with its command-line arguments `argv`; its exit status."""
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; valid names: {sorted(STUDIES)}")
    module = importlib.import_module(STUDIES[name][0])
    return int(module.main(list(argv), prog=f"ehss-gym study {name}") or 0)


def study_main(parser: argparse.ArgumentParser, argv: Sequence[str] | None,
               run: Callable[[argparse.Namespace], dict[str, Any]], table: Callable[[dict[str, Any]], str]) -> int:
    """The command line of a study that writes one report: `parser` with --out and --quiet added; the "tools"
    extra checked; `run(args)` (bad input: exit 2 with its message); the result written to <out>.json and its
    `table` to <out>.md, and printed."""
    from ehss_gym.extras import MissingExtraError, require
    from ehss_gym.io import write_report

    parser.add_argument("--out", required=True, help="output stem: writes <out>.json and <out>.md")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        for module in ("tqdm", "scipy"):
            require(module, "tools", parser.prog)
        result = run(args)
    except (ValueError, MissingExtraError) as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    write_report(args.out, result, table(result))
    print(table(result))
    return 0
