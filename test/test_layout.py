"""The package's shape as tests: layers, import circles, private names, module and function size.

The layers of ``allan_ros`` from the bottom up (a module may import its own layer and those
below it, never one above)::

    base < io < allan < model < lsm9ds1 < report < pipeline < monitor < offline < nodes

Every import counts, also those inside functions and under ``TYPE_CHECKING``: a reader follows
them all. An allow-list entry says why it is there; an entry that no longer matches fails too,
so the lists only shrink.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "allan_ros"
LAYERS = ("base", "io", "allan", "model", "lsm9ds1", "report", "pipeline", "monitor", "offline",
          "nodes")

#: imports that run up the layers: (importer, imported) module names, each with why
UPWARD_ALLOWED: dict[tuple[str, str], str] = {}

#: module circles (strongly connected sets), each with why it is still there
CIRCLES_ALLOWED: dict[frozenset[str], str] = {}

#: private names imported across subpackages: (importer, "module:name"), each with why
PRIVATE_ALLOWED: dict[tuple[str, str], str] = {}

MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80

#: modules over MAX_MODULE_LINES, each with why it is not split yet
BIG_MODULES: dict[str, str] = {}

#: functions over MAX_FUNCTION_LINES (body, docstring excluded), each with why
BIG_FUNCTIONS: dict[str, str] = {
    "allan_ros/allan/fast_kernels.py:_block_band":
        "one FFT kernel with its error bound: its stages share the block's buffers, split "
        "they would copy them (the engine's hot loop)",
    "allan_ros/allan/fast_kernels.py:_whole_form":
        "one FFT kernel with its error bound, the whole-record form (same reason)",
    "allan_ros/io/mcap_fast.py:_scan_file":
        "the MCAP scan loop: one pass over the opcodes with local state, the reader's hot loop",
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _imports(path: Path, modules: dict[str, Path],
             text: str | None = None) -> list[tuple[str, str]]:
    """(imported module, imported name or '') of every allan_ros import of the file."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = []
    source = path.read_text() if text is None else text
    for node in ast.walk(ast.parse(source, filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, "") for a in node.names if a.name.split(".")[0] == "allan_ros"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "allan_ros":
                continue
            for alias in node.names:
                sub = f"{mod}.{alias.name}"
                # `from pkg import sub` reads the package's face too (it runs pkg/__init__)
                out += [(mod, ""), (sub, "")] if sub in modules else [(mod, alias.name)]
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = defaultdict(set)
    for name, path in modules.items():
        graph[name]
        for mod, _ in _imports(path, modules):
            if mod != name:
                graph[name].add(mod)
    return graph


def _strongly_connected(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """Tarjan's strongly connected components with more than one member."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_module_is_in_a_layer() -> None:
    """No flat modules: each module lives in one of the LAYERS subpackages."""
    stray = [m for m in _modules() if m != "allan_ros" and _layer(m) not in LAYERS]
    assert not stray, stray


def test_no_import_runs_up_the_layers() -> None:
    bad, used = [], set()
    for src, targets in _graph().items():
        for dst in targets:
            if dst == "allan_ros" or LAYERS.index(_layer(dst)) <= LAYERS.index(_layer(src)):
                continue
            if (src, dst) in UPWARD_ALLOWED:
                used.add((src, dst))
            else:
                bad.append(f"{src} -> {dst}")
    assert not bad, "imports that run up the layers:\n" + "\n".join(sorted(bad))
    stale = set(UPWARD_ALLOWED) - used
    assert not stale, f"allow-list entries that no longer occur (remove them): {stale}"


def test_no_import_circle_between_subpackages() -> None:
    collapsed: dict[str, set[str]] = defaultdict(set)
    for src, targets in _graph().items():
        for dst in targets:
            if _layer(src) != _layer(dst):
                collapsed[_layer(src)].add(_layer(dst))
    assert not _strongly_connected(collapsed), _strongly_connected(collapsed)


def test_no_import_circle_between_modules() -> None:
    circles = set(_strongly_connected(_graph()))
    new = circles - set(CIRCLES_ALLOWED)
    assert not new, "import circles:\n" + "\n".join(" <-> ".join(sorted(c)) for c in new)
    stale = set(CIRCLES_ALLOWED) - circles
    assert not stale, f"allow-list circles that are gone (remove them): {stale}"


def test_no_private_name_crosses_a_subpackage() -> None:
    modules = _modules()
    bad, used = [], set()
    for name, path in modules.items():
        for mod, imported in _imports(path, modules):
            if _layer(mod) == _layer(name):
                continue
            private = [p for p in mod.split(".") + [imported] if p.startswith("_")
                       and not p.startswith("__")]
            if not private:
                continue
            key = (name, f"{mod}:{imported}")
            if key in PRIVATE_ALLOWED:
                used.add(key)
            else:
                bad.append(f"{name} imports {mod}:{imported}")
    assert not bad, bad
    assert not set(PRIVATE_ALLOWED) - used, set(PRIVATE_ALLOWED) - used


def _function_lengths() -> dict[str, int]:
    """Body lines (docstring excluded) of every function, keyed 'path:name' (the longest of a
    name that occurs twice in one module)."""
    out: dict[str, int] = {}
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            body = node.body
            if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str) and len(body) > 1):
                body = body[1:]
            lines = (node.end_lineno or node.lineno) - body[0].lineno + 1
            key = f"{rel}:{node.name}"
            out[key] = max(lines, out.get(key, 0))
    return out


def test_no_module_over_600_lines() -> None:
    sizes = {p.relative_to(ROOT).as_posix(): len(p.read_text().splitlines())
             for p in PKG.rglob("*.py")}
    big = {p for p, n in sizes.items() if n > MAX_MODULE_LINES}
    assert not big - set(BIG_MODULES), {p: sizes[p] for p in big - set(BIG_MODULES)}
    assert not set(BIG_MODULES) - big, f"now small (remove): {set(BIG_MODULES) - big}"


def test_no_function_over_80_lines() -> None:
    lengths = _function_lengths()
    big = {k for k, n in lengths.items() if n > MAX_FUNCTION_LINES}
    assert not big - set(BIG_FUNCTIONS), {k: lengths[k] for k in big - set(BIG_FUNCTIONS)}
    assert not set(BIG_FUNCTIONS) - big, f"now short (remove): {set(BIG_FUNCTIONS) - big}"


def test_the_checks_see_a_circle_and_a_private_import(tmp_path: Path) -> None:
    """The circle finder finds a planted circle; the private-name rule sees a planted import."""
    assert _strongly_connected({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [
        frozenset({"a", "b", "c"})]
    probe = PKG / "pipeline" / "fit.py"      # parsed from a string, never written
    tree = "from allan_ros.model.fit import _basis\n"
    assert ("allan_ros.model.fit", "_basis") in _imports(probe, _modules(), tree)
