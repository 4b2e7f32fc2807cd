"""DESIGN.md's layers: each layer imports only those below it, and the scripts in agents/ use
the package's public names only.

physics (pure kernels) -> instrumented vehicle -> task (with maneuvers, scenarios,
curriculum, spec, params, config) -> envs / controllers / wrappers / evaluation / rendering.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "fourws_gym"
GUI = {"gymnasium", "gym", "pygame", "highway_env"}


def imports(path: Path) -> list[tuple[str, tuple[str, ...]]]:
    """(module, names) of every import statement; relative imports resolved to fourws_gym."""
    out: list[tuple[str, tuple[str, ...]]] = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, ()) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.append((node.module, tuple(a.name for a in node.names)))
    return out


def top_modules(path: Path) -> set[str]:
    return {m.split(".")[0] for m, _ in imports(path)}


def project_modules(path: Path) -> set[str]:
    """fourws_gym.* modules imported (``from fourws_gym import x`` counts as fourws_gym.x)."""
    mods = set()
    for m, names in imports(path):
        if m == "fourws_gym":
            mods |= {f"fourws_gym.{n}" for n in names}
        elif m.startswith("fourws_gym."):
            mods.add(m)
    return mods


PHYSICS = sorted((PKG / "physics").glob("*.py"))
LOWER = [
    PKG / "instrumented.py", PKG / "spec.py", PKG / "params.py", PKG / "config.py",
    PKG / "maneuvers.py", PKG / "scenarios.py", PKG / "curriculum.py", PKG / "simulate.py",
    *sorted((PKG / "task").glob("*.py")),
    PKG / "envs" / "track" / "kernel.py", PKG / "envs" / "track" / "route.py",
]
ABOVE_TASK = ("fourws_gym.envs", "fourws_gym.controllers", "fourws_gym.wrappers", "fourws_gym.evaluation",
              "fourws_gym.rendering", "fourws_gym.mirror")


@pytest.mark.parametrize("path", PHYSICS, ids=lambda p: p.name)
def test_physics_imports_nothing_above_it(path: Path) -> None:
    assert not top_modules(path) & GUI
    above = {m for m in project_modules(path) if not m.startswith("fourws_gym.physics")}
    assert not above, f"{path.name} imports {sorted(above)}"


@pytest.mark.parametrize("path", LOWER, ids=lambda p: "/".join(p.parts[-2:]))
def test_vehicle_and_task_layers_import_no_gui_and_nothing_above(path: Path) -> None:
    assert not top_modules(path) & GUI
    own = "fourws_gym.envs.track." if "track" in path.parts else "-"  # the track kernel's own route
    above = {m for m in project_modules(path) if m.startswith(ABOVE_TASK) and not m.startswith(own)}
    assert not above, f"{path.name} imports {sorted(above)}"


def test_instrumented_vehicle_imports_only_physics_and_spec() -> None:
    mods = project_modules(PKG / "instrumented.py")
    assert mods and all(m.startswith(("fourws_gym.physics", "fourws_gym.spec")) for m in mods), mods


AGENT_FILES = sorted((ROOT / "agents").rglob("*.py"))

INTERNALS = ("fourws_gym.task.kernel", "fourws_gym.instrumented", "fourws_gym.physics.layout",
             "fourws_gym.envs.vector_env", "fourws_gym.envs.fourws_env", "fourws_gym.envs.track.kernel",
             "fourws_gym.envs.track.route", "fourws_gym.envs.track.vehicle")


@pytest.mark.parametrize(
    "path", [*sorted((PKG / "controllers").glob("*.py")), PKG / "mirror.py"], ids=lambda p: p.name
)
def test_controllers_and_mirror_do_not_import_env_internals(path: Path) -> None:
    bad = {m for m in project_modules(path) if m.startswith(INTERNALS) and not m == "fourws_gym.physics.layout"}
    assert not bad, f"{path.name} imports {sorted(bad)}"
    # the observation layout comes from the spec, never from hard-coded kernel constants
    text = path.read_text()
    assert "OBS_BETA_SCALE" not in text and "K.NOBS" not in text


@pytest.mark.parametrize("path", AGENT_FILES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_agents_scripts_use_public_names_only(path: Path) -> None:
    """Scripts never reach into a core's arrays or private helpers: no ``_name`` imported from
    fourws_gym, and no import of the kernels' internal modules."""
    for mod, names in imports(path):
        if not (mod == "fourws_gym" or mod.startswith("fourws_gym.")):
            continue
        private = [n for n in names if n.startswith("_") and not n.endswith("__")]
        assert not private, f"{path.name} imports private {private} from {mod}"
        assert not mod.startswith(("fourws_gym.task.kernel", "fourws_gym.instrumented")), (
            f"{path.name} imports the kernel module {mod}"
        )


@pytest.mark.parametrize("path", AGENT_FILES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_agents_scripts_do_not_read_a_cores_arrays(path: Path) -> None:
    """No ``<env>.core`` attribute in agents/: the task core's arrays are the env's internals
    (what scripts need of them is public on the env, e.g. ``FourWSVectorEnv.filter_state``)."""
    bad = [n.lineno for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.Attribute) and n.attr == "core"]
    assert not bad, f"{path.name} reads .core on lines {bad}"


# ---- agents/: one dependency direction ------------------------------------------------------
#
# common <- backends (sb3, es, ray; never each other) <- loading, train (the training
# dispatcher) <- eval, tools <- cli (the `fourws` dispatcher). Function-level imports count,
# and so do the dispatcher's table of subcommand modules.

RANK = {"common": 0, "sb3": 1, "es": 1, "ray": 1, "loading": 2, "train": 2, "eval": 3, "tools": 4, "cli": 5,
        "__main__": 6, "__init__": 0}
BACKENDS = ("sb3", "es", "ray")


def agents_module(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def agents_imports(path: Path) -> set[str]:
    """agents.* modules a file imports anywhere in it (``from agents.x import y`` counts as
    agents.x.y when that is a module); the CLI's table of subcommand modules too."""
    modules = {agents_module(p) for p in AGENT_FILES}
    own = agents_module(path)
    out = set()
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in modules:
            names = [node.value]  # importlib by name (agents/cli.py's COMMANDS)
        out |= {n for n in names if n in modules and n != own}
    return out


GRAPH = {agents_module(p): agents_imports(p) for p in AGENT_FILES}


def package_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_the_graph_sees_function_level_imports_and_the_cli_table() -> None:
    """The checks below would pass on an empty graph: make sure it holds what it must."""
    assert "agents.common.objective" in GRAPH["agents.es.train"]  # a top-level import
    assert "agents.es.train" in GRAPH["agents.train"]  # a function-level one
    assert "agents.eval.benchmark" in GRAPH["agents.cli"]  # a name in COMMANDS


def test_agents_has_no_import_circle() -> None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(GRAPH.get(m, ())):
            if state.get(n) == 1:
                raise AssertionError("import circle: " + " -> ".join([*stack[stack.index(n):], n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


@pytest.mark.parametrize("module", sorted(GRAPH), ids=str)
def test_agents_imports_only_downwards(module: str) -> None:
    """A module imports its own package or the packages ranked below it; a backend never
    imports another backend."""
    mine = package_of(module)
    for dep in GRAPH[module]:
        theirs = package_of(dep)
        if theirs == mine:
            continue
        assert RANK[theirs] < RANK[mine], f"{module} imports {dep} ({theirs} is not below {mine})"
        assert not (mine in BACKENDS and theirs in BACKENDS), f"backend {module} imports backend {dep}"


@pytest.mark.parametrize("path", AGENT_FILES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_agents_modules_import_no_private_name_of_another(path: Path) -> None:
    own = agents_module(path)
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("agents") and node.module != own:
            private = [a.name for a in node.names if a.name.startswith("_")]
            assert not private, f"{own} imports private {private} from {node.module}"


def test_importing_agents_leaves_the_environment_alone() -> None:
    """No module changes os.environ's thread settings at import (the CI failure of stop 24).

    numba re-reads NUMBA_* variables before each compile; one module that set
    NUMBA_NUM_THREADS at import, after a parallel kernel had started numba's threads, made
    every later compile in the process raise RuntimeError.
    """
    import subprocess
    import sys

    script = (
        "import os, pkgutil, importlib, agents\n"
        "keys = ('NUMBA_NUM_THREADS', 'OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS')\n"
        "before = {k: os.environ.get(k) for k in keys}\n"
        "for m in pkgutil.walk_packages(agents.__path__, 'agents.'):\n"
        "    if not m.name.endswith('__main__') and not m.name.startswith('agents.ray'):\n"
        "        importlib.import_module(m.name)\n"
        "after = {k: os.environ.get(k) for k in keys}\n"
        "assert before == after, (before, after)\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if not k.endswith("_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1], timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
