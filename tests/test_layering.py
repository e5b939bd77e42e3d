"""The layers, checked on the source files: the environment core (`ehss_gym` outside `ehss_gym/benchmark`)
imports nothing from the benchmark wing, `agents` or `baselines`; `baselines` imports nothing from the wing or
`agents`. Every import statement counts, at module level or inside a function, and so does
`importlib.import_module` with a literal name."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: modules of the `ehss_gym` package that sit above every layer and so are no part of the core: the command
#: line dispatches to the wing and to `agents`; `submissions` is the wing's module under its former path
ABOVE_CORE = {"ehss_gym/cli.py": "the ehss-gym command", "ehss_gym/submissions.py": "the wing's module, former path"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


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


def imports_of(path: Path) -> set[str]:
    return imported_modules(path.read_text(), module_name(path), path.name == "__init__.py")


def reaches(names: set[str], forbidden: tuple[str, ...]) -> list[str]:
    return sorted(n for n in names if any(n == f or n.startswith(f + ".") for f in forbidden))


def core_files() -> list[Path]:
    wing = ROOT / "ehss_gym" / "benchmark"
    return [p for p in sorted((ROOT / "ehss_gym").rglob("*.py"))
            if wing not in p.parents and p.relative_to(ROOT).as_posix() not in ABOVE_CORE]


def test_resolver_sees_relative_absolute_and_dynamic_imports():
    source = ("from ..benchmark import runner\nfrom . import kernel\nimport baselines.pi\n"
              "def f():\n    from agents.train import train\n    importlib.import_module('ehss_gym.benchmark.suite')\n")
    names = imported_modules(source, "ehss_gym.sub.mod", is_package=False)
    assert {"ehss_gym.benchmark.runner", "ehss_gym.sub.kernel", "baselines.pi", "agents.train",
            "ehss_gym.benchmark.suite"} <= names
    assert "ehss_gym.kernel" in imported_modules("from . import kernel\n", "ehss_gym", is_package=True)


def test_core_is_the_environment():
    files = core_files()
    # the core is the env and what it is built from; the wing's and the front's modules are elsewhere
    assert {"env.py", "vector_env.py", "kernel.py", "task.py", "rollout.py", "throughput.py"} <= {p.name for p in files}
    assert not {"suite.py", "evaluate.py", "leaderboard.py", "runner.py"} & {p.name for p in files}


@pytest.mark.parametrize("path", core_files(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_core_imports_no_outer_layer(path):
    assert reaches(imports_of(path), ("ehss_gym.benchmark", "agents", "baselines")) == []


@pytest.mark.parametrize("path", sorted((ROOT / "baselines").rglob("*.py")), ids=lambda p: p.name)
def test_baselines_import_neither_the_wing_nor_agents(path):
    assert reaches(imports_of(path), ("ehss_gym.benchmark", "agents")) == []



def test_former_submissions_path_is_the_wing_module():
    import ehss_gym.benchmark.submissions as current
    import ehss_gym.submissions as former
    from ehss_gym.submissions import export_sb3_model, load_policy

    assert former is current
    assert load_policy is current.load_policy and export_sb3_model is current.export_sb3_model


def test_every_policy_the_committed_leaderboard_names_still_loads(monkeypatch):
    import json

    from ehss_gym import EHSSVectorEnv
    from ehss_gym.benchmark.submissions import load_policy

    monkeypatch.chdir(ROOT)  # model paths are relative to the repository root
    listed = json.loads((ROOT / "results" / "leaderboard" / "submissions.json").read_text())["submissions"]
    env = EHSSVectorEnv(num_envs=2)
    for sub in listed:
        assert callable(load_policy(sub["policy"], env).predict), sub
    assert any(sub["policy"].startswith("baselines.tuned:") for sub in listed)


def test_the_readme_layout_names_every_module():
    readme = (ROOT / "README.md").read_text()
    layout = readme.split("## Layout", 1)[1].split("```")[1]
    named = {line.split()[0] for line in layout.splitlines() if line.strip()}
    wing = [f"{p.name}" for p in sorted((ROOT / "ehss_gym" / "benchmark").glob("*.py")) if p.name != "__init__.py"]
    flat = [p.relative_to(ROOT).as_posix() for folder in ("ehss_gym", "agents")
            for p in sorted((ROOT / folder).glob("*.py")) if p.name != "__init__.py"]
    missing = [name for name in wing + flat if name not in named]
    assert missing == []
