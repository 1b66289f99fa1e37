"""Layering rules, checked on the source: the domain is pure, contracts stand alone,
and importing the crowd world or a contract never imports torch."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit
REPO = Path(__file__).resolve().parents[2]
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
    """Every layer imports ``splc_errors``, so it may import nothing at all (not even the standard library's)."""
    offenders = {str(p.relative_to(REPO)): sorted(imported_roots(p) - {"__future__"}) for p in (REPO / "splc_errors").rglob("*.py")}
    assert not {k: v for k, v in offenders.items() if v}


def _exception_bases() -> dict[str, tuple[str, list[str]]]:
    """Class name -> (where, base names) of every class in the project's packages."""
    classes: dict[str, tuple[str, list[str]]] = {}
    for package in ("splc_errors", "contracts", "splc_domain", "adapters", "services"):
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


@pytest.mark.parametrize("module", ["splc_errors", "contracts", "splc_domain", "splc_domain.crowd", "adapters.bus", "adapters.recording"])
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
