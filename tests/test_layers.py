"""The package's layering, read from the source with ``ast`` (docs/extending.md, DESIGN).

Data flows one way: a module may import modules of its own layer or of layers below,
never above, and the import graph between modules has no cycle. Every import counts,
also those inside functions (a lazy import is still a dependency); only imports under
``if TYPE_CHECKING:`` are skipped (annotations, never executed). No module imports a
private name (``_x``) from another module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "uamopt"

#: bottom to top; a module's layer is its first name under ``uamopt``
LAYERS: tuple[str, ...] = (
    "_version", "errors", "result", "io", "progress", "blas", "libm", "_toml", "physics", "scenario", "params", "fleet",
    "formulations", "backends", "control", "sim", "study", "report", "cli", "__init__",
    "__main__",
)


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _layer(module: str) -> int:
    parts = module.split(".")
    head = parts[1] if len(parts) > 1 else "__init__"
    return LAYERS.index(head)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(path: Path, module: str) -> list[tuple[str, list[str], int]]:
    """(imported module, imported names, line) for every executed import in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: list[tuple[str, list[str], int]] = []
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.Import):
                out.extend((a.name, [], child.lineno) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[:len(base) - child.level + 1]
                    target = ".".join(base + ([child.module] if child.module else []))
                else:
                    target = child.module or ""
                out.append((target, [a.name for a in child.names], child.lineno))
            visit(child)

    visit(tree)
    return [(m, names, line) for m, names, line in out if m == "uamopt" or m.startswith("uamopt.")]


def _edges() -> dict[str, list[tuple[str, int]]]:
    """Module -> [(imported module, line)]; ``from pkg import sub`` counts as ``pkg.sub``."""
    edges: dict[str, list[tuple[str, int]]] = {m: [] for m in MODULES}
    for mod, path in MODULES.items():
        for target, names, line in _imports(path, mod):
            subs = [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES]
            if subs:
                edges[mod].extend((s, line) for s in subs)
            if len(subs) < len(names) or not names:
                edges[mod].append((target, line))
    return edges


def test_every_module_has_a_layer() -> None:
    for mod in MODULES:
        _layer(mod)  # ValueError names a top-level module missing from LAYERS


def test_no_upward_import() -> None:
    bad = []
    for mod, targets in _edges().items():
        for target, line in targets:
            if target in MODULES and _layer(target) > _layer(mod):
                bad.append(f"{MODULES[mod].relative_to(PKG.parent)}:{line}: {mod} imports "
                           f"{target} (layer {LAYERS[_layer(target)]} is above "
                           f"{LAYERS[_layer(mod)]})")
    assert not bad, "\n".join(bad)


def test_no_import_cycle() -> None:
    edges = {m: sorted({t for t, _ in ts if t in MODULES and t != m})
             for m, ts in _edges().items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def dfs(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in edges[m]:
            if state.get(t) == 1:
                return stack[stack.index(t):] + [t]
            if t not in state:
                found = dfs(t)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state:
            cycle = dfs(m)
            assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_no_private_name_from_another_module() -> None:
    bad = []
    for mod, path in MODULES.items():
        for target, names, line in _imports(path, mod):
            for n in names:
                if (n.startswith("_") and not n.startswith("__")
                        and f"{target}.{n}" not in MODULES):
                    bad.append(f"{path.relative_to(PKG.parent)}:{line}: {n} from {target}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("probe", ["upward", "cycle"])
def test_the_checks_can_fail(probe: str, tmp_path: Path, monkeypatch) -> None:
    """The checks see a planted violation (a test that cannot fail proves nothing)."""
    fake = {"uamopt.physics.x": tmp_path / "x.py", "uamopt.physics.y": tmp_path / "y.py"}
    if probe == "upward":
        fake["uamopt.physics.x"].write_text("from uamopt.cli import app\n")
        fake["uamopt.physics.y"].write_text("")
        fake["uamopt.cli"] = tmp_path / "cli.py"
        fake["uamopt.cli"].write_text("")
        monkeypatch.setitem(globals(), "MODULES", fake)
        monkeypatch.setitem(globals(), "PKG", tmp_path)
        with pytest.raises(AssertionError, match="imports uamopt.cli"):
            test_no_upward_import()
    else:
        fake["uamopt.physics.x"].write_text("import uamopt.physics.y\n")
        fake["uamopt.physics.y"].write_text("def f():\n    import uamopt.physics.x\n")
        monkeypatch.setitem(globals(), "MODULES", fake)
        with pytest.raises(AssertionError, match="import cycle"):
            test_no_import_cycle()
