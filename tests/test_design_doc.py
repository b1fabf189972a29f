"""docs/DESIGN.md's layout list and dependency claims, checked against the tree and the imports.

The layout block (section 2) is parsed as the doc describes it: each line names paths separated
by single spaces, then says what they hold after two or more spaces; indentation nests a path in
the folder above it. Every named path must exist, and every module and folder of the listed
scopes must be named. The dependency paragraph under the block is parsed for the core's
third-party packages, which must be exactly what the core imports.
"""

from __future__ import annotations

import ast
import fnmatch
import importlib.metadata
import re
import sys
from pathlib import Path

from support import REPO

DESIGN = REPO / "docs" / "DESIGN.md"
PRODUCT = ("components", "firmware_sim", "deploy")
#: Folders whose every module (``*.py`` but ``__init__.py``) the layout names.
MODULE_SCOPES = ("components", "components/core", "deploy", "firmware_sim")
#: Folders whose every sub-folder the layout names ("" is the top level).
FOLDER_SCOPES = ("", "components", "deploy")
_CONTINUATION_INDENT = 20  # a line indented this far only continues a description
_PATH = re.compile(r"^[\w.-]+(/[\w.-]*)?$")


def _section(title: str) -> str:
    text = DESIGN.read_text()
    start = text.index(title)
    end = text.find("\n## ", start + 1)
    return text[start : None if end < 0 else end]


def layout() -> set[str]:
    """The paths the layout block names, relative to the root (folders end with ``/``)."""
    section = _section("## 2. Layout")
    block = section.split("```", 2)[1]
    named: set[str] = set()
    folders: list[tuple[int, str]] = []  # (indent, path) of the enclosing folders
    for line in block.splitlines():
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip())
        if indent >= _CONTINUATION_INDENT:
            continue
        names = re.split(r"\s{2,}", line.strip(), maxsplit=1)[0].split(" ")
        assert all(_PATH.match(n) for n in names), f"not a path list: {line!r}"
        while folders and folders[-1][0] >= indent:
            folders.pop()
        parent = folders[-1][1] if folders else ""
        paths = [parent + n for n in names]
        named.update(paths)
        if len(paths) == 1 and paths[0].endswith("/"):
            folders.append((indent, paths[0]))
    return named


def _ignored(name: str) -> bool:
    patterns = [
        p.rstrip("/") for p in (REPO / ".gitignore").read_text().split() if "/" not in p[:-1]
    ]
    return name.startswith(".") or any(fnmatch.fnmatch(name, p) for p in patterns)


def test_every_path_the_layout_names_exists():
    missing = sorted(p for p in layout() if not (REPO / p.rstrip("/")).exists())
    assert not missing, f"docs/DESIGN.md names paths that do not exist: {missing}"


def test_the_layout_names_every_module_and_folder():
    named = layout()
    unnamed = []
    for scope in MODULE_SCOPES:
        for f in sorted((REPO / scope).glob("*.py")):
            rel = f"{scope}/{f.name}"
            if f.name != "__init__.py" and rel not in named:
                unnamed.append(rel)
    for scope in FOLDER_SCOPES:
        for d in sorted((REPO / scope).iterdir()):
            rel = f"{scope}/{d.name}/" if scope else f"{d.name}/"
            if d.is_dir() and not _ignored(d.name) and rel not in named:
                unnamed.append(rel)
    assert not unnamed, f"docs/DESIGN.md's layout does not name: {unnamed}"


def _imports(path: Path) -> set[str]:
    """Absolute modules ``path`` imports (inside functions too), relative imports resolved."""
    out: set[str] = set()
    package = ".".join(path.relative_to(REPO).with_suffix("").parts[:-1])
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
    return out


def _third_party(paths: list[Path]) -> set[str]:
    tops = {m.split(".")[0] for p in paths for m in _imports(p)}
    return tops - set(sys.stdlib_module_names) - {"__future__", *PRODUCT}


def _import_names(distribution: str) -> set[str]:
    """The top-level import names an installed distribution provides."""
    found = importlib.metadata.packages_distributions().items()
    return {m for m, dists in found if distribution.lower() in (d.lower() for d in dists)}


def test_the_core_imports_what_the_doc_says():
    text = " ".join(_section("## 2. Layout").split("```", 2)[2].split())
    claim = re.search(r"`components/core` imports the standard library and (.+?) only;", text)
    assert claim, "the dependency claim for components/core is missing"
    packages = [p for p in re.split(r",\s*|\s+and\s+", claim.group(1)) if p]
    claimed = {p: _import_names(p) for p in packages}
    assert all(claimed.values()), f"not installed distributions: {claimed}"
    core = sorted((REPO / "components" / "core").glob("*.py"))
    # "pure logic: no sockets, no zenoh, no threads", and section 7: the core reads no clock
    tops = {m.split(".")[0] for f in core for m in _imports(f)}
    assert not tops & {"socket", "threading", "asyncio", "zenoh", "time"}, tops
    actual = _third_party(core)
    assert actual == set().union(*claimed.values()), (
        f"the core imports {sorted(actual)}; docs/DESIGN.md says {packages}"
    )


def _product_modules() -> dict[str, Path]:
    mods = {}
    for top in PRODUCT:
        for f in (REPO / top).rglob("*.py"):
            name = ".".join(f.relative_to(REPO).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = f
    return mods


def test_contract_and_zenoh_claims():
    contract = REPO / "components" / "contract.py"
    assert not _third_party([contract]), "contract.py imports beyond the standard library"
    importers = sorted(
        name for name, f in _product_modules().items() if "zenoh" in _third_party([f])
    )
    assert importers == ["components.ros2.graph", "components.zenoh_transport"], importers


def test_no_import_circle_among_the_product_modules():
    mods = _product_modules()
    edges: dict[str, set[str]] = {}
    for name, f in mods.items():
        targets = set()
        for t in _imports(f):
            while t and t not in mods:
                t = t.rpartition(".")[0]
            if t and t != name and not name.startswith(t + "."):
                targets.add(t)
        edges[name] = targets
    # depth-first search for a back edge
    state: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(v: str, path: list[str]) -> list[str] | None:
        state[v] = 1
        for w in sorted(edges[v]):
            if state.get(w) == 1:
                return [*path[path.index(w) :], w] if w in path else [v, w]
            if w not in state:
                found = visit(w, [*path, w])
                if found:
                    return found
        state[v] = 2
        return None

    for v in sorted(mods):
        if v not in state:
            circle = visit(v, [v])
            assert circle is None, f"import circle: {' -> '.join(circle)}"
