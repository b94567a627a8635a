"""Layering rules: only shakebot_tui.ui imports textual; drivers never imports shakebot_tui; the
import-linter contracts in pyproject.toml hold; and no module imports itself through a circle
(imports inside functions and under TYPE_CHECKING count: grimp sees them all)."""

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parent.parent


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_only_ui_imports_textual():
    offenders = []
    for path in list((ROOT / "shakebot_tui").rglob("*.py")) + list((ROOT / "drivers").rglob("*.py")):
        if "ui" in path.relative_to(ROOT).parts[:2]:
            continue
        if "textual" in _imports(path):
            offenders.append(str(path.relative_to(ROOT)))
    assert offenders == []


def test_drivers_never_import_shakebot_tui():
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "drivers").rglob("*.py")
                 if "shakebot_tui" in _imports(p)]
    assert offenders == []


def test_core_imports_without_textual_or_rich():
    core = ["shakebot_tui." + p.name for p in (ROOT / "shakebot_tui").iterdir()
            if p.is_dir() and (p / "__init__.py").exists() and p.name not in ("ui", "commands")]
    code = (
        "import sys, importlib, pkgutil\n"
        f"for name in {core!r}:\n"
        "    pkg = importlib.import_module(name)\n"
        "    for m in pkgutil.walk_packages(pkg.__path__, name + '.'):\n"
        "        importlib.import_module(m.name)\n"
        "import drivers, drivers.base, drivers.rig\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('textual', 'rich'))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""


def import_cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """One shortest circle (a, b, ..., a) through every direct import that closes one, deduplicated
    by the set of modules on it."""
    seen: set[frozenset[str]] = set()
    cycles = []
    for importer in sorted(graph.modules):
        for imported in sorted(graph.find_modules_directly_imported_by(importer)):
            back = graph.find_shortest_chain(importer=imported, imported=importer)
            if back is None:
                continue
            cycle = [importer, *back]
            if frozenset(cycle) not in seen:
                seen.add(frozenset(cycle))
                cycles.append(cycle)
    return cycles


def test_cycle_finder_finds_direct_indirect_and_no_circles():
    g = grimp.ImportGraph()
    for a, b in [("p.a", "p.b"), ("p.b", "p.c"), ("p.c", "p.a"), ("p.c", "p.d"), ("p.x", "p.y"), ("p.y", "p.x")]:
        g.add_import(importer=a, imported=b)
    found = import_cycles(g)
    assert sorted(frozenset(c) for c in found) == sorted([frozenset({"p.a", "p.b", "p.c"}), frozenset({"p.x", "p.y"})])
    assert all(c[0] == c[-1] for c in found)
    g.remove_import(importer="p.c", imported="p.a")
    g.remove_import(importer="p.y", imported="p.x")
    assert import_cycles(g) == []


def test_no_import_circles():
    for pkg in ("shakebot_tui", "drivers"):
        origin = Path(importlib.util.find_spec(pkg).origin).resolve()
        assert origin.is_relative_to(ROOT), f"{pkg} imports from {origin}, not this checkout: run from {ROOT}"
    # imports under `if TYPE_CHECKING:` never run (typed `self.app` on screens), as in the contracts
    graph = grimp.build_graph("shakebot_tui", "drivers", cache_dir=None, exclude_type_checking_imports=True)
    assert len(graph.modules) > 100  # the whole project, not an empty graph
    cycles = import_cycles(graph)
    assert cycles == [], "import circles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_import_linter_contracts_hold():
    code = "from importlinter.cli import lint_imports\nraise SystemExit(lint_imports(no_cache=True, no_logo=True))\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert "Contracts: " in out.stdout, out.stdout + out.stderr
    assert out.returncode == 0, out.stdout + out.stderr


def test_modules_and_functions_stay_small():
    """Issue 11's size rule: no product module over 400 lines, no function over 60."""
    import ast

    big = []
    for p in sorted([*(ROOT / "shakebot_tui").rglob("*.py"), *(ROOT / "drivers").rglob("*.py")]):
        src = p.read_text()
        if src.count("\n") > 400:
            big.append(f"{p.relative_to(ROOT)}: {src.count(chr(10))} lines")
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > 60:
                    big.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name}(): {n} lines")
    assert big == [], "split these:\n" + "\n".join(big)
