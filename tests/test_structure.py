"""The package's import structure, read from the source with `ast` (no import runs):
no private name used outside its package, layers that import one way, no import circles.

Layers (lowest first): gearjax's own top-level modules (`_checks`, `_io`, `random`, ...),
`mesh` (geometry, stiffness, errors, faults: pure functions), `dynamics` (assembly and the
solvers), `presets` (which builds trains), then `datasets` and `calibrate`, then `cli`
(docs/architecture.md). A layer imports only from those
below it. Imports inside functions count: they hide a circle, they do not remove it.

KNOWN_* are the violations the code has today, each to be removed by issue 38 (the
restructure); the tests assert the exact sets, so a new violation fails, and so does a
removed one until it is struck from the list here.
"""
import ast
import collections
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "gearjax"

# (importing module, imported module) pairs that run up a layer
KNOWN_UPWARD = set()      # mesh.modulation -> dynamics (x3) and mesh.deviations -> presets: moved (issue 38)
# import circles, each as the sorted tuple of its modules
KNOWN_CIRCLES = set()     # the four of 2026-12-24 (docs/architecture.md) are gone
# what each layer must not import (prefixes)
FORBIDDEN = {
    "gearjax.mesh": ("gearjax.dynamics", "gearjax.presets", "gearjax.datasets", "gearjax.calibrate", "gearjax.cli",
                     "gearjax.plots", "gearjax.reference"),
    "gearjax.dynamics": ("gearjax.presets", "gearjax.datasets", "gearjax.calibrate", "gearjax.cli",
                         "gearjax.reference"),
    "gearjax.datasets": ("gearjax.cli", "gearjax.calibrate"),
    "gearjax.calibrate": ("gearjax.cli", "gearjax.datasets"),
}


def _modules() -> dict:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = p.relative_to(PKG.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


MODULES = _modules()


def _package(mod: str) -> str:
    """gearjax.<subpackage> for a module inside one, else gearjax."""
    parts = mod.split(".")
    return ".".join(parts[:2]) if len(parts) > 2 or (len(parts) == 2 and MODULES[mod].name == "__init__.py") \
        else "gearjax"


def _imports():
    """(edges: module -> imported gearjax modules, private: (module, target, name) of every
    `_name` imported or read as an attribute of an imported gearjax module)."""
    edges, private = collections.defaultdict(set), []
    for mod, path in MODULES.items():
        here = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
        aliases = {}
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here.split(".")[: len(here.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if not target.startswith("gearjax"):
                    continue
                for a in node.names:
                    sub = f"{target}.{a.name}"
                    if sub in MODULES:
                        edges[mod].add(sub)
                        aliases[a.asname or a.name] = sub
                    else:
                        edges[mod].add(target)
                        if a.name.startswith("_") and not a.name.startswith("__"):
                            private.append((mod, target, a.name))
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("gearjax"):
                        edges[mod].add(a.name)
                        if a.asname:
                            aliases[a.asname] = a.name
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                private.append((mod, aliases[node.value.id], node.attr))
    return edges, private


EDGES, PRIVATE = _imports()


def _circles(edges) -> set:
    """Strongly connected components of more than one module (Tarjan), not counting a
    package's __init__ importing its own submodules or a submodule importing its package."""
    def keep(m, t):
        init_m, init_t = MODULES[m].name == "__init__.py", t in MODULES and MODULES[t].name == "__init__.py"
        return t in MODULES and not (init_m and t.startswith(m + ".")) and not (init_t and m.startswith(t + "."))

    g = {m: {t for t in ts if keep(m, t)} for m, ts in edges.items()}
    index, low, stack, on, out = {}, {}, [], set(), set()

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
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
                out.add(tuple(sorted(comp)))

    for v in sorted(MODULES):
        if v not in index:
            visit(v)
    return out


def test_the_scan_sees_the_package():
    """The scan finds the modules and their imports (a broken scan would pass everything)."""
    assert len(MODULES) > 50 and "gearjax.dynamics.modal" in MODULES
    assert "gearjax.mesh.stiffness" in EDGES["gearjax.dynamics.assembly"]
    assert "gearjax.mesh.geometry" in EDGES["gearjax.mesh.stiffness"]


def test_no_private_name_used_outside_its_package():
    """`from gearjax.x import _name` or `x._name` only within x's own package (gearjax's
    top-level private modules, `_checks`, `_io`, ..., are the package's own helpers)."""
    cross = sorted({(m, t, n) for m, t, n in PRIVATE if _package(m) != _package(t) and _package(t) != "gearjax"})
    assert cross == [], cross


def test_layers_import_one_way():
    upward = {(m, t) for m, ts in EDGES.items() for t in ts
              for low, banned in FORBIDDEN.items() if m.startswith(low + ".") and t.startswith(banned)}
    assert upward == KNOWN_UPWARD, (sorted(upward - KNOWN_UPWARD), sorted(KNOWN_UPWARD - upward))


def test_no_new_import_circles():
    found = _circles(EDGES)
    assert found == KNOWN_CIRCLES, (sorted(found - KNOWN_CIRCLES), sorted(KNOWN_CIRCLES - found))


def test_public_api_resolves_and_holds_no_solver_internals():
    """Every name of `gearjax.__all__` resolves (the lazy map and __all__ agree), the
    user-facing types are there (faults, conventions, deviations, excitations), and the
    solvers' internals are not (issue 38)."""
    import gearjax

    names = set(gearjax.__all__) - {"__version__"}
    assert names == set(gearjax._API)
    assert all(getattr(gearjax, n) is not None for n in sorted(names))
    assert {"RootCrack", "FaceFault", "DeviationConventions", "ToothDeviations", "MeshExcitation",
            "profile_errors_for"} <= names
    assert not {"ModalETDRK4", "BatchedGMS", "fast_run_batch"} & names
