"""Layering rules, checked on the source: the domain is pure, contracts stand alone,
and importing the crowd world or a contract never imports torch."""
from __future__ import annotations

import ast
import graphlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit
REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("contracts", "splc_domain", "adapters", "services", "tests")
FORBIDDEN_IN_DOMAIN = {"zenoh", "msgpack", "mcap", "torch", "pymunk", "rosbags", "adapters", "services", "contracts", "tqdm"}


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    roots: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def test_domain_imports_nothing_from_outer_layers_or_io() -> None:
    offenders = {str(p.relative_to(REPO)): sorted(imported_roots(p) & FORBIDDEN_IN_DOMAIN)
                 for p in (REPO / "splc_domain").rglob("*.py")}
    assert not {k: v for k, v in offenders.items() if v}


def test_contracts_import_nothing_of_ours() -> None:
    ours = {"adapters", "services", "splc_domain"}
    offenders = {str(p.relative_to(REPO)): sorted(imported_roots(p) & ours) for p in (REPO / "contracts").rglob("*.py")}
    assert not {k: v for k, v in offenders.items() if v}


def test_adapters_do_not_import_services() -> None:
    offenders = {str(p.relative_to(REPO)) for p in (REPO / "adapters").rglob("*.py") if "services" in imported_roots(p)}
    assert not offenders


def test_error_root_imports_nothing() -> None:
    """``contracts.errors`` is imported by every layer but the domain, and by ``contracts._base`` first:
    it imports nothing at all (not even the standard library's)."""
    assert imported_roots(REPO / "contracts" / "errors.py") - {"__future__"} == set()


def _exception_bases() -> dict[str, tuple[str, list[str]]]:
    """Class name -> (where, base names) of every class in the project's packages."""
    classes: dict[str, tuple[str, list[str]]] = {}
    for package in ("contracts", "splc_domain", "adapters", "services"):
        for path in (REPO / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                if isinstance(node, ast.ClassDef):
                    bases = [b.id if isinstance(b, ast.Name) else b.attr for b in node.bases if isinstance(b, (ast.Name, ast.Attribute))]
                    classes[node.name] = (f"{path.relative_to(REPO)}:{node.lineno}", bases)
    return classes


def test_every_project_exception_derives_from_splc_error() -> None:
    """One error root: a class deriving from a built-in exception also derives from SplcError (directly or
    through another project error), so the CLI's one handler reaches every error the project raises."""
    import builtins

    classes = _exception_bases()

    def is_builtin_error(name: str) -> bool:
        kind = getattr(builtins, name, None)
        return isinstance(kind, type) and issubclass(kind, BaseException)

    def rooted(name: str, seen: frozenset[str] = frozenset()) -> bool:
        if name == "SplcError":
            return True
        if name not in classes or name in seen:
            return False
        return any(rooted(b, seen | {name}) for b in classes[name][1])

    offenders = [f"{where} {name}" for name, (where, bases) in classes.items()
                 if any(is_builtin_error(b) for b in bases) and not rooted(name)]
    assert not offenders, f"exceptions outside SplcError: {offenders}"


@pytest.mark.parametrize("module", ["contracts.errors", "contracts", "splc_domain", "splc_domain.crowd", "adapters.bus", "adapters.recording"])
def test_light_imports_do_not_pull_torch(module: str) -> None:
    code = f"import sys, {module}; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == "False"


def test_architecture_doc_lists_every_contract_and_service() -> None:
    import contracts

    doc = (REPO / "docs" / "architecture.md").read_text()
    missing = [name for name in contracts.REGISTRY if not name.startswith("splc.test.") and f"`{name}`" not in doc]
    assert not missing, f"docs/architecture.md lacks {missing}"
    services = [p.parent.name for p in (REPO / "services").glob("*/__main__.py") if p.parent.name != "cli"]
    absent = [s for s in services if f"`services.{s}`" not in doc]
    assert not absent, f"docs/architecture.md lacks services {absent}"


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: Path, packages: tuple[str, ...] = PACKAGES) -> dict[str, set[str]]:
    """module -> the project modules it imports, counting every import statement, also those inside
    functions: a late import that breaks a cycle at run time is still a cycle in the design."""
    files = {module_name(p, root): p for pkg in packages for p in (root / pkg).rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: climb from this module's package
                    anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [base, *(f"{base}.{a.name}" for a in node.names)]
            else:
                continue
            for target in targets:
                while target and target not in files:  # `from pkg import name`: the deepest module named
                    target = target.rpartition(".")[0]
                # Importing one's own enclosing package runs its __init__ first anyway: not a cycle.
                if target and target != module and not module.startswith(target + "."):
                    graph[module].add(target)
    return graph


def import_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One cycle of the graph as [a, b, ..., a] (a imports b), or [] when it has none."""
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as exc:
        return list(reversed(exc.args[1]))  # graphlib lists each module before the one that imports it
    return []


def test_the_cycle_finder_finds_a_cycle_through_a_late_import(tmp_path: Path) -> None:
    pkg = tmp_path / "services"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from services.b import f\n")
    (pkg / "b.py").write_text("def f():\n    from services import a  # late, as a cycle is usually hidden\n")
    (pkg / "c.py").write_text("from . import a\n")
    graph = import_graph(tmp_path, ("services",))
    assert graph["services.c"] == {"services.a"}
    assert sorted(set(import_cycle(graph))) == ["services.a", "services.b"]


def test_no_import_cycle_anywhere_in_the_tree() -> None:
    cycle = import_cycle(import_graph(REPO))
    assert not cycle, "import cycle: " + " -> ".join(cycle)


TIERS = ("unit", "training", "integration", "e2e", "reliability")


@pytest.mark.parametrize("path", sorted((REPO / "tests").rglob("test_*.py")), ids=lambda p: str(p.relative_to(REPO / "tests")))
def test_every_test_file_carries_the_tier_marker_of_its_folder(path: Path) -> None:
    """``-m unit`` (and each other tier) selects whole files, so a file without its marker would silently
    drop out of the tier it sits in."""
    line = next((ln for ln in path.read_text().splitlines() if ln.startswith("pytestmark = ")), "")
    markers = [t for t in TIERS if re.search(rf"\bpytest\.mark\.{t}\b", line)]
    folder = path.relative_to(REPO / "tests").parts[0]
    assert markers == [folder], f"{path.name}: markers {markers}, folder {folder}/"
