"""The package's layers only point down (docs/architecture.md).

Reads every module's imports with ``ast`` (module level and inside functions alike) and
fails on an import of a higher layer, and on any function-local import of a hamrgen
module outside the entry points (``LAZY_ENTRY_POINTS``): a local import is how a cycle
hides. ``python tests/test_layering.py`` prints the package graph (package -> packages it
imports).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "hamrgen"

#: Layer of each package or base module, bottom first. A module may import its own
#: layer's package and anything below it.
LAYERS = [
    ("hamrgen._version", "hamrgen.errors", "hamrgen.atomic"),
    # the trajectory format's channels are the robot's (robot/shape.py)
    ("hamrgen.robot", "hamrgen.trajectory"),
    ("hamrgen.plant",),
    ("hamrgen.ident",),
    ("hamrgen.design",),
    ("hamrgen.codegen",),
    ("hamrgen.sil",),
    # the rooms above the SIL: each builds on it, none on another (ROOMS)
    ("hamrgen.whole", "hamrgen.targets", "hamrgen.checks", "hamrgen.tuning"),
    ("hamrgen.report",),
    # the build's stages and the workspace they (and the CLI) take designs and firmware from
    ("hamrgen.stages", "hamrgen.workspace"),
    # the sweep: whole-robot trials of the workspace's designs on Dask, and their report
    ("hamrgen.sweep",),
    ("hamrgen.api", "hamrgen.cli", "hamrgen.__main__", "hamrgen"),
]
RANK = {unit: i for i, units in enumerate(LAYERS) for unit in units}
#: Layers whose units are independent rooms: a unit there may not import another unit of
#: its own layer (the whole robot, a target, the firmware checks and the tuning search each
#: stand on the SIL alone, so one can be read, moved or removed without the others).
ROOMS = (RANK["hamrgen.whole"],)
#: Modules whose function-local imports are allowed (still layer-checked): the entry points
#: import their sub-commands' and the API's modules on use, so that `hamrgen --help` does not
#: pay ~2-3 s of CasADi/MuJoCo/SciPy imports. Nothing imports them (the top layer), so no
#: cycle can pass through them.
LAZY_ENTRY_POINTS = ("hamrgen.cli", "hamrgen")


def unit_of(module: str) -> str:
    """The layer unit (package or base module) a dotted module name belongs to."""
    parts = module.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in RANK:
            return ".".join(parts[:n])
    raise KeyError(module)


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(path: Path) -> list[tuple[str, bool, int]]:
    """(imported hamrgen module, inside a function?, line) of one source file."""
    tree = ast.parse(path.read_text(), str(path))
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: list[tuple[str, bool, int]] = []

    def visit(node: ast.AST, local: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                out.extend((a.name, local, child.lineno) for a in child.names
                           if a.name.split(".")[0] == "hamrgen")
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    anchor = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                if base.split(".")[0] == "hamrgen":
                    for a in child.names:
                        full = f"{base}.{a.name}"
                        # `from hamrgen.x import y`: y is a module when such a file exists
                        is_mod = (ROOT.parent / Path(*full.split("."))).with_suffix(".py").exists() \
                            or (ROOT.parent / Path(*full.split("."))).is_dir()
                        out.append((full if is_mod else base, local, child.lineno))
            visit(child, inner)

    visit(tree, False)
    return out


def graph() -> tuple[dict[str, set[str]], list[str]]:
    """Package graph and the list of violations of the package at ``ROOT``."""
    g: dict[str, set[str]] = {}
    bad: list[str] = []
    for path in sorted(ROOT.rglob("*.py")):
        me = module_name(path)
        mine = unit_of(me)
        g.setdefault(mine, set())
        for target, local, line in imports(path):
            other = unit_of(target)
            rel = path.relative_to(ROOT.parent)
            if local and me not in LAZY_ENTRY_POINTS:
                bad.append(f"{rel}:{line}: function-local import of {target}")
            if RANK[other] > RANK[mine]:
                bad.append(f"{rel}:{line}: {mine} (layer {RANK[mine]}) imports {target} "
                           f"(layer {RANK[other]}): layers only point down")
            if other != mine and RANK[other] == RANK[mine] and RANK[mine] in ROOMS:
                bad.append(f"{rel}:{line}: {mine} imports {target}, a room of its own layer "
                           f"(layer {RANK[mine]}): rooms stand on the layers below only")
            if other != mine:
                g[mine].add(other)
    return g, bad


def format_graph(g: dict[str, set[str]]) -> str:
    order = sorted(g, key=lambda u: (RANK[u], u))
    return "\n".join(f"{u} -> {', '.join(sorted(g[u], key=lambda v: (RANK[v], v))) or '-'}"
                     for u in order)


def test_layers_only_point_down():
    g, bad = graph()
    print(format_graph(g))
    assert not bad, "\n".join(bad)


def _fake_package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "hamrgen"
    for rel, text in {"__init__.py": "", **files}.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


def test_an_upward_import_is_caught(tmp_path, monkeypatch):
    # the checker itself, on a package with one import of each kind it must refuse
    root = _fake_package(tmp_path, {
        "sil/__init__.py": "", "sil/host.py": "from hamrgen.whole import run\n",
        "whole/__init__.py": "", "whole/run.py": "from hamrgen.tuning import x\n",
        "tuning.py": "x = 1\n",
        "codegen/__init__.py": "", "codegen/plan.py": "def f():\n    from hamrgen.design import y\n",
        "design/__init__.py": "y = 1\n",
        "report/__init__.py": "", "report/ok.py": "from hamrgen.whole import run\n",
    })
    monkeypatch.setattr(sys.modules[__name__], "ROOT", root)
    _, bad = graph()
    assert any("hamrgen/sil/host.py:1: hamrgen.sil (layer 6) imports hamrgen.whole.run" in b
               for b in bad), bad
    assert any("hamrgen/whole/run.py:1" in b and "a room of its own layer" in b for b in bad), bad
    assert any("hamrgen/codegen/plan.py:2: function-local import" in b for b in bad), bad
    assert not any("report/ok.py" in b for b in bad), bad   # downward: allowed
    assert len(bad) == 3, bad


def test_every_module_has_a_layer():
    for path in ROOT.rglob("*.py"):
        unit_of(module_name(path))


if __name__ == "__main__":
    g, bad = graph()
    print(format_graph(g))
    print("\n".join(bad) or "no upward or function-local imports")
    sys.exit(1 if bad else 0)
