"""The package's import structure: layers point down, the named boundaries hold, no import cycles.

Static: every `import` in every module (also those inside functions) is read with `ast`.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "ssm_imitation"
APPS = {"__main__", "collect", "serve"}
# rank of each top-level part: a module may import from its own rank and those below
RANKS = {
    **dict.fromkeys(("keys", "config", "config_schema", "seeding", "mujoco_raw", "files", "task_files", "errors", "study"), 0),
    **dict.fromkeys(("models", "control", "robot"), 1),
    **dict.fromkeys(("policy", "envs", "data", "report"), 2),
    **dict.fromkeys(("teleop", "train", "evaluate", "warmup"), 3),
    **dict.fromkeys(APPS, 4),
}
NEVER = [("evaluate", "train", "evaluation imports no training code"),
         ("control", "robot", "controllers know no robot model"),
         ("models", "envs", "encoders know no simulator"),
         ("models", "data", "encoders know no storage"),
         ("data", "models", "datasets know no model")]


def _modules() -> dict[str, Path]:
    mods = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = path
    return mods


def _imports(name: str, path: Path, mods: dict) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")[: len(name.split(".")) - node.level + (path.name == "__init__.py")]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out |= {mod} | {f"{mod}.{a.name}" for a in node.names}
    return {m for m in out if m in mods and m != name}


def _part(module: str) -> str | None:
    """The top-level part of a package module ("evaluate" for ssm_imitation.evaluate.online)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


GRAPH = {m: _imports(m, p, _modules()) for m, p in _modules().items()}


def test_every_part_has_a_layer():
    assert {p for m in GRAPH if (p := _part(m))} <= set(RANKS)


def test_imports_point_down_and_respect_the_boundaries():
    broken = []
    for mod, deps in GRAPH.items():
        src = _part(mod)
        for dep in deps:
            dst = _part(dep)
            if src is None or dst is None or src == dst:
                continue  # the package facade, or within one part
            if RANKS[dst] > RANKS[src]:
                broken.append(f"{mod} -> {dep} (imports a higher layer)")
            if dst in APPS:
                broken.append(f"{mod} -> {dep} (nothing imports an app module)")
            broken += [f"{mod} -> {dep} ({why})" for a, b, why in NEVER if (src, dst) == (a, b)]
    assert not broken, "\n".join(broken)


def test_there_is_no_import_cycle():
    """Depth-first search for a back edge; a package importing its own submodules does not count."""
    def related(a: str, b: str) -> bool:
        return a.startswith(b + ".") or b.startswith(a + ".")

    state: dict[str, int] = {}  # 1 = on the current path, 2 = done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for d in sorted(GRAPH[m]):
            if related(m, d):
                continue
            if state.get(d) == 1:
                return path[path.index(d):] + [d]
            if d not in state and (cycle := visit(d)):
                return cycle
        path.pop()
        state[m] = 2
        return None

    for m in sorted(GRAPH):
        if m not in state:
            cycle = visit(m)
            assert cycle is None, " -> ".join(cycle)


def test_the_check_finds_a_crossing():
    """The rule itself: an evaluation module importing the trainer is caught."""
    GRAPH["ssm_imitation.evaluate.online"].add("ssm_imitation.train.trainer")
    try:
        try:
            test_imports_point_down_and_respect_the_boundaries()
        except AssertionError as e:
            assert "evaluation imports no training code" in str(e)
        else:
            raise AssertionError("an evaluate -> train import went unnoticed")
    finally:
        GRAPH["ssm_imitation.evaluate.online"].discard("ssm_imitation.train.trainer")
