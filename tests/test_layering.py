"""The layers, bottom to top, checked on the source files. A module may import only from its own layer and the
layers below; so may every string entry point ("module:attr") it holds, with one exception: the registrations of
a higher layer by Gymnasium's lazy entry-point strings (`LAZY_ENTRY_POINTS`: the task ids `ehss_gym` registers,
the submission wrappers the wing names), which import nothing until used. Every entry-point string resolves.

Every import statement counts, at module level or inside a function, and so does `importlib.import_module` with a
literal name. The README's Layout section shows the same layers in the same order and names every module."""

from __future__ import annotations

import ast
import importlib
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: bottom to top: (name, what it is, the module prefixes that make it). A module belongs to the layer of its longest
#: matching prefix.
LAYERS = [
    ("core", "the env core: plant, kernel, tasks of the plant, envs", ("ehss_gym",)),
    ("baselines", "the article's controllers and the tuned rivals", ("baselines",)),
    ("benchmark", "the benchmark wing: suites, evaluator, leaderboard, safe loader",
     ("ehss_gym.benchmark", "ehss_gym.submissions")),
    ("tasks", "the learning tasks: a baseline composed with the plant env", ("agents.tasks",)),
    ("library", "the agents library: SB3 glue, training, sweeps, rivals, seeds", ("agents",)),
    ("studies", "one-off studies on training scenarios", ("agents.studies",)),
    ("cli", "the ehss-gym command, the face above them all", ("ehss_gym.cli",)),
]

#: where a lower layer may name a higher one by a lazy entry-point string: file -> the layer its strings reach
LAZY_ENTRY_POINTS = {"ehss_gym/__init__.py": "tasks", "ehss_gym/benchmark/submissions.py": "tasks"}

_ENTRY_POINT = re.compile(r"^(ehss_gym|baselines|agents)(\.\w+)*:\w+$")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str) -> int:
    """Index in `LAYERS` of the module `module` (a dotted name), by its longest matching prefix."""
    best, length = None, -1
    for i, (_, _, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > length:
                best, length = i, len(prefix)
    if best is None:
        raise ValueError(f"{module!r} is in no layer")
    return best


def imported_modules(source: str, module: str, is_package: bool) -> set[str]:
    """Absolute names of every module `source` (the text of `module`) imports, relative imports resolved."""
    package = module if is_package else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module
            # `from pkg import name` may import the submodule pkg.name: count both
            found.add(prefix)
            found.update(f"{prefix}.{alias.name}" for alias in node.names)
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None))
              in ("import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)):
            found.add(node.args[0].value)
    return found


def entry_point_strings(source: str) -> set[str]:
    """Every string constant of `source` of the form "module:attr" naming one of the project's packages."""
    return {node.value for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and _ENTRY_POINT.match(node.value)}


def ours(names: set[str]) -> set[str]:
    return {n for n in names if n.split(".")[0] in ("ehss_gym", "baselines", "agents")}


def source_files() -> list[Path]:
    return sorted(p for folder in ("ehss_gym", "baselines", "agents") for p in (ROOT / folder).rglob("*.py"))


FILES = source_files()


def _id(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def test_resolver_sees_relative_absolute_and_dynamic_imports():
    source = ("from ..benchmark import runner\nfrom . import kernel\nimport baselines.pi\n"
              "def f():\n    from agents.train import train\n    importlib.import_module('ehss_gym.benchmark.suite')\n")
    names = imported_modules(source, "ehss_gym.sub.mod", is_package=False)
    assert {"ehss_gym.benchmark.runner", "ehss_gym.sub.kernel", "baselines.pi", "agents.train",
            "ehss_gym.benchmark.suite"} <= names
    assert "ehss_gym.kernel" in imported_modules("from . import kernel\n", "ehss_gym", is_package=True)
    assert entry_point_strings("X = {'a': 'agents.tasks.residual:ResidualEnv', 'b': 'not one', 'c': 'os:path'}\n") == {
        "agents.tasks.residual:ResidualEnv"}


def test_the_layers_place_the_modules_one_expects():
    expect = {"ehss_gym.env": "core", "ehss_gym.throughput": "core", "ehss_gym.highpass": "core",
              "baselines.eso_arise": "baselines", "ehss_gym.benchmark.runner": "benchmark",
              "ehss_gym.submissions": "benchmark", "agents.tasks.residual": "tasks", "agents.train": "library",
              "agents.sb3.vecenv": "library", "agents.rivals.tpe": "library", "agents.studies.dither": "studies",
              "ehss_gym.cli": "cli"}
    assert {m: LAYERS[layer_of(m)][0] for m in expect} == expect


@pytest.mark.parametrize("path", FILES, ids=_id)
def test_imports_go_down_the_layers(path):
    here = layer_of(module_name(path))
    names = ours(imported_modules(path.read_text(), module_name(path), path.name == "__init__.py"))
    upward = sorted(f"{n} ({LAYERS[layer_of(n)][0]})" for n in names if layer_of(n) > here)
    assert upward == [], f"{_id(path)} is in layer {LAYERS[here][0]!r}"


@pytest.mark.parametrize("path", FILES, ids=_id)
def test_entry_point_strings_resolve_and_go_down_the_layers(path):
    here = layer_of(module_name(path))
    allowed = max(here, [name for name, _, _ in LAYERS].index(LAZY_ENTRY_POINTS.get(_id(path), LAYERS[here][0])))
    for spec in sorted(entry_point_strings(path.read_text())):
        module, _, attr = spec.partition(":")
        assert layer_of(module) <= allowed, f"{_id(path)} names {spec} ({LAYERS[layer_of(module)][0]})"
        assert callable(getattr(importlib.import_module(module), attr)), spec


def test_the_lazy_entry_points_are_where_they_are_expected():
    """The registrations and the submission wrappers are the only strings that reach up, and they are seen."""
    import gymnasium as gym

    import ehss_gym
    from ehss_gym.benchmark.submissions import WRAPPERS

    for env_id in (ehss_gym.RESIDUAL_ENV_ID, ehss_gym.GAIN_SCHEDULE_ENV_ID):
        spec = gym.spec(env_id)
        for entry in (spec.entry_point, spec.vector_entry_point):
            assert entry.startswith("agents.tasks.") and entry in entry_point_strings(
                (ROOT / "ehss_gym" / "__init__.py").read_text())
    assert set(WRAPPERS.values()) <= entry_point_strings((ROOT / "ehss_gym/benchmark/submissions.py").read_text())


def test_importing_the_core_loads_no_higher_layer():
    """`import ehss_gym` (and making a plant env) registers the task ids without importing `agents` or
    `baselines`: the entry points are strings until a task is made."""
    import subprocess
    import sys

    code = ("import sys, gymnasium as gym, ehss_gym; gym.make('ehss_gym/EHSS-v0').reset(seed=0); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'agents', 'baselines'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_former_submissions_path_is_the_wing_module():
    import ehss_gym.benchmark.submissions as current
    import ehss_gym.submissions as former
    from ehss_gym.submissions import export_sb3_model, load_policy

    assert former is current
    assert load_policy is current.load_policy and export_sb3_model is current.export_sb3_model


def test_every_policy_the_committed_leaderboard_names_still_loads(monkeypatch):
    from ehss_gym import EHSSVectorEnv
    from ehss_gym.benchmark.submissions import load_policy

    monkeypatch.chdir(ROOT)  # model paths are relative to the repository root
    listed = json.loads((ROOT / "results" / "leaderboard" / "submissions.json").read_text())["submissions"]
    env = EHSSVectorEnv(num_envs=2)
    for sub in listed:
        assert callable(load_policy(sub["policy"], env).predict), sub
    assert any(sub["policy"].startswith("baselines.tuned:") for sub in listed)


def readme_layout() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    return readme.split("## Layout", 1)[1].split("```")[1].strip("\n").splitlines()


def test_the_readme_layout_shows_the_layers_in_order_and_names_every_module():
    """The Layout block has a header line per layer, `N. <name>: ...`, bottom first, and names every module (its
    path, or its file name under a folder line) below its own layer's header."""
    lines = readme_layout()
    headers = [(i, m.group(1)) for i, line in enumerate(lines) if (m := re.match(r"^\d+\. (\w+):", line))]
    assert [name for _, name in headers] == [name for name, _, _ in LAYERS]
    bounds = [i for i, _ in headers] + [len(lines)]
    text_of = {name: "\n".join(lines[bounds[k]:bounds[k + 1]]) for k, (_, name) in enumerate(headers)}
    missing = []
    for path in FILES:
        if path.name == "__init__.py" and path.parent.name not in ("site",):
            continue
        rel = _id(path)
        block = text_of[LAYERS[layer_of(module_name(path))][0]]
        shown = rel in block or re.search(rf"(^|\s){re.escape(path.name)}(\s|$)", block)
        if path.parent.name == "site":
            shown = "site/" in block
        if not shown:
            missing.append(rel)
    assert missing == []
