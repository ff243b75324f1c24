"""Dependencies point down (docs/architecture.md, "Layers"), read from imud/ with ast.

- the bottom (errors, schema, rotation, settings, native, plain, procfs) imports nothing of
  imud above it;
- the core imports nothing of configuration files, input/output, devices,
  sockets or the daemon, not even through another module;
- no two imud modules import each other, directly or round a loop (imports
  inside functions count, and importing ``a.b.c`` runs package ``a.b`` too);
- an import inside a function is only for an optional heavy dependency and
  says why on its line.

Checks the source, so it holds for code paths no other test runs.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "imud"

# and the package itself (imud/__init__.py: the version)
BOTTOM = ("imud.errors", "imud.schema", "imud.rotation", "imud.settings", "imud.native",
          "imud.plain", "imud.procfs")
CORE = "imud.core"
NOT_FOR_THE_CORE = ("imud.config", "imud.io", "imud.devices", "imud.daemon", "imud.publisher",
                    "imud.calibration", "imud.evaluation", "imud.cli", "imud.client",
                    "imud.consumer", "imud.replay", "imud.wire", "imud.security",
                    "yaml", "zmq", "serial", "h5py", "Phidget22", "matplotlib", "vqf")
# Optional extras of pyproject.toml, imported where they are needed so that
# an installation without them runs everything else.
OPTIONAL_HEAVY = ("h5py", "Phidget22", "matplotlib", "websockets", "rosbags", "mcap", "vqf", "pandas")


@dataclass(frozen=True)
class Import:
    source: str        # importing module
    path: str          # its file, relative to the repo
    line: int
    target: str        # imported module (imud: resolved to a module file) or top-level package
    in_function: bool
    commented: bool    # a "# ..." on the import's line(s)

    def __str__(self):
        where = "inside a function" if self.in_function else "at module level"
        return f"{self.path}:{self.line}: {self.source} imports {self.target} {where}"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
PACKAGES = {name for name, p in MODULES.items() if p.name == "__init__.py"}


def _resolve(name: str) -> str:
    """The imud module a dotted name lives in (``imud.schema.IN_ACC`` -> ``imud.schema``)."""
    while name not in MODULES:
        name = name.rpartition(".")[0]
    return name


def _under(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _bottom(name: str) -> bool:
    return name == "imud" or _under(name, BOTTOM)


def _imports_of(name: str, path: Path) -> list[Import]:
    text = path.read_text()
    lines = text.splitlines()
    tree = ast.parse(text)
    package = name if name in PACKAGES else name.rpartition(".")[0]
    rel = str(path.relative_to(PACKAGE.parent))
    found = []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            inner = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                      ast.Lambda))
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                if isinstance(child, ast.Import):
                    targets = [a.name for a in child.names]
                else:
                    base = child.module or ""
                    if child.level:
                        up = package.split(".")[: len(package.split(".")) - child.level + 1]
                        base = ".".join(up + ([base] if base else []))
                    targets = [f"{base}.{a.name}" for a in child.names] if base.startswith("imud") \
                        else [base]
                commented = "#" in " ".join(lines[child.lineno - 1: child.end_lineno])
                for t in targets:
                    t = _resolve(t) if t.split(".")[0] == "imud" else t.split(".")[0]
                    found.append(Import(name, rel, child.lineno, t, in_function, commented))
            visit(child, inner)

    visit(tree, False)
    return found


IMPORTS = [imp for name, path in MODULES.items() for imp in _imports_of(name, path)]


def _edges(imp: Import) -> list[str]:
    """The imud modules an import runs: the target and the packages above it that the
    importing module is not itself inside of (those are already running)."""
    if not imp.target.startswith("imud"):
        return []
    parts = imp.target.split(".")
    chain = [".".join(parts[:i]) for i in range(1, len(parts) + 1)]
    return [m for m in chain if m != imp.source and not _under(imp.source, [m])]


def _graph(imports) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {name: set() for name in MODULES}
    for imp in imports:
        graph[imp.source].update(_edges(imp))
    return graph


GRAPH = _graph(IMPORTS)


# ---------------------------------------------------------------- the rules
# Each rule lists its violations, one message each.


def bottom_violations(imports=IMPORTS):
    return [str(i) for i in imports if _bottom(i.source)
            and i.target.startswith("imud") and not _bottom(i.target)]


def core_violations(imports=IMPORTS):
    """What the core reaches, also through the modules it imports, that it must not."""
    bad = set()
    for start in (m for m in MODULES if _under(m, [CORE])):
        seen, todo = {start}, [start]
        while todo:
            m = todo.pop()
            for imp in (i for i in imports if i.source == m):
                if _under(imp.target, NOT_FOR_THE_CORE):
                    bad.add(f"{start} reaches {imp.target}: {imp}")
                for nxt in _edges(imp):
                    if nxt not in seen:
                        seen.add(nxt)
                        todo.append(nxt)
    return sorted(bad)


def cycles(graph=GRAPH) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def cycle_violations(imports=IMPORTS):
    out = []
    for comp in cycles(_graph(imports)):
        arrows = [i for i in imports if i.source in comp and set(_edges(i)) & set(comp)]
        text = "cycle " + " <-> ".join(comp) + ":\n    " + "\n    ".join(map(str, arrows))
        out.append(text)
    return out


def function_level_violations(imports=IMPORTS):
    out = {}
    for i in imports:
        if i.in_function and i.target not in OPTIONAL_HEAVY:
            out[str(i)] = (f": only an optional heavy dependency "
                           f"({', '.join(OPTIONAL_HEAVY)}) may be imported inside a function")
        elif i.in_function and not i.commented:
            out[str(i)] = ": say why beside it (# ...)"
    return [text + why for text, why in out.items()]


RULES = {
    "bottom": bottom_violations,
    "core": core_violations,
    "cycles": cycle_violations,
    "function_level": function_level_violations,
}


@pytest.mark.parametrize("rule", sorted(RULES))
def test_rule_holds(rule):
    violations = RULES[rule]()
    assert not violations, "\n".join(violations)


def test_the_walk_sees_the_imports():
    """The rules above read real arrows: known ones are there."""
    assert "imud.schema" in GRAPH["imud.ring"]
    assert "imud.daemon.control" in GRAPH["imud.daemon.lifecycle"]
    assert "imud.devices" in GRAPH["imud.daemon.lifecycle"]       # the package runs first
    assert any(i.target == "h5py" and i.in_function and i.commented for i in IMPORTS)
    assert len(MODULES) > 80


def test_the_rules_catch_what_they_forbid():
    def imp(source, target, in_function=False, commented=False):
        return Import(source, str(MODULES[source].relative_to(PACKAGE.parent)), 1, target,
                      in_function, commented)

    def caught(rule, *extra):
        return set(RULES[rule](IMPORTS + list(extra))) - set(RULES[rule]())

    assert caught("bottom", imp("imud.schema", "imud.config"))
    assert caught("bottom", imp("imud.rotation.arrays", "imud.io.samples"))
    assert not caught("bottom", imp("imud.settings", "imud.errors"))
    reach = caught("core", imp("imud.core.kernel", "imud.calibration.files"))
    assert any("reaches imud.config" in t for t in reach)      # through calibration.files
    assert caught("core", imp("imud.core.params", "zmq"))
    assert caught("cycles", imp("imud.errors", "imud.daemon.runner", in_function=True))
    assert caught("cycles", imp("imud.devices.timebase", "imud.devices.fake"))
    assert caught("function_level", imp("imud.ring", "imud.errors", in_function=True))
    assert caught("function_level", imp("imud.io.broad", "h5py", in_function=True))
    assert not caught("function_level", imp("imud.io.broad", "h5py", True, commented=True))
