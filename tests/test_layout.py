"""The repository root is the package ``armcap`` and nothing else gets installed."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent


def _pyproject() -> dict[str, Any]:
    with (ROOT / "pyproject.toml").open("rb") as f:
        return tomllib.load(f)


def test_packages_list_every_package_folder() -> None:
    listed = set(_pyproject()["tool"]["setuptools"]["packages"])
    found = {"armcap"}
    for init in ROOT.rglob("__init__.py"):
        rel = init.parent.relative_to(ROOT)
        if rel.parts and rel.parts[0] in {"tests", "build", ".venv"} or "egg-info" in str(rel):
            continue
        if rel.parts:
            found.add("armcap." + ".".join(rel.parts))
    assert found == listed, f"missing from packages: {found - listed}; stale: {listed - found}"


def test_root_is_mapped_onto_armcap() -> None:
    assert _pyproject()["tool"]["setuptools"]["package-dir"] == {"armcap": "."}


def test_layout_has_the_fixed_top_level() -> None:
    for name in ["capture", "calibration", "processing", "ioc", "datasets", "configs", "tests"]:
        assert (ROOT / name / ("__init__.py" if name != "tests" else "")).exists(), name
    for name in ["pyproject.toml", "README.md", "__init__.py", "__main__.py", ".ci/run"]:
        assert (ROOT / name).exists(), name
    assert not (ROOT / "tests" / "__init__.py").exists()
    assert (ROOT / "tests" / "conftest.py").exists()
    # no other .py at the root but the CLI's own modules
    stray = [
        p.name
        for p in ROOT.glob("*.py")
        if not (p.name in {"__init__.py", "__main__.py"} or p.name.startswith("_cli"))
    ]
    assert stray == []


def test_no_data_file_is_tracked_at_the_root() -> None:
    # Outputs of a command run at the root (an .mcap, a config) must not be committed.
    git = shutil.which("git")
    assert git is not None and (ROOT / ".git").exists(), "the tests run in a git checkout"
    tracked = subprocess.run(
        [git, "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    allowed = {".gitignore", "README.md", "pyproject.toml", "py.typed"}
    root = [name for name in tracked if "/" not in name]
    assert [n for n in root if n not in allowed and not n.endswith(".py")] == []


def test_bare_stage_names_do_not_resolve_to_armcap(tmp_path: Path) -> None:
    """``import datasets`` must never find our folder (it would shadow Hugging Face)."""
    code = (
        "import importlib.util, json\n"
        "names = ['capture', 'calibration', 'processing', 'ioc', 'datasets', 'configs']\n"
        "found = {}\n"
        "for n in names:\n"
        "    spec = importlib.util.find_spec(n)\n"
        "    found[n] = None if spec is None else str(spec.origin)\n"
        "print(json.dumps(found))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    ).stdout
    import json

    found = json.loads(out)
    for name, origin in found.items():
        assert origin is None or not str(origin).startswith(str(ROOT)), (name, origin)


def test_armcap_imports_from_outside_the_repository(tmp_path: Path) -> None:
    code = "import armcap, armcap.capture, armcap.configs; print(armcap.__version__)"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == _pyproject()["project"]["version"]


def test_no_module_imports_a_folder_by_its_bare_name() -> None:
    bad = []
    names = ("capture", "calibration", "processing", "ioc", "datasets", "configs")
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT)
        if rel.parts[0] in {"build", ".venv"}:
            continue
        for line in path.read_text(encoding="utf-8").splitlines():
            s = line.strip()
            for n in names:
                if s.startswith((f"import {n}", f"from {n} ", f"from {n}.")):
                    bad.append(f"{rel}: {s}")
    assert bad == []


def _imported_modules(path: Path, package: str) -> set[str]:
    """Absolute names of the armcap modules a file imports (relative imports resolved)."""
    import ast

    tree = ast.parse(path.read_text(encoding="utf-8"))
    here = package.split(".")
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                names.add(".".join(base + ([node.module] if node.module else [])))
            elif node.module:
                names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return {n for n in names if n.startswith("armcap")}


def test_layers_import_only_to_their_left() -> None:
    order = ["configs", "datasets", "capture", "calibration", "processing", "ioc"]
    bad = []
    for i, folder in enumerate(order):
        later = set(order[i + 1 :])
        for path in (ROOT / folder).rglob("*.py"):
            package = "armcap." + folder
            for name in _imported_modules(path, package):
                parts = name.split(".")
                if len(parts) > 1 and parts[1] in later:
                    bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert bad == []


def _lazy_and_type_checking_names(init: Path, lazy: str) -> tuple[dict[str, str], dict[str, str]]:
    """The module's ``lazy`` dict (name -> module) and its ``if TYPE_CHECKING:`` imports."""
    import ast

    tree = ast.parse(init.read_text(encoding="utf-8"))
    mapping: dict[str, str] = {}
    imported: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == lazy for t in node.targets
        ):
            mapping = ast.literal_eval(node.value)
        if (
            isinstance(node, ast.If)
            and isinstance(node.test, ast.Name)
            and node.test.id == "TYPE_CHECKING"
        ):
            for stmt in node.body:
                assert isinstance(stmt, ast.ImportFrom)
                for alias in stmt.names:
                    assert alias.asname == alias.name  # "as" re-exports it
                    imported[alias.name] = "." + (stmt.module or "")
    return mapping, imported


def test_lazily_imported_names_are_the_ones_the_type_checker_sees() -> None:
    # The two lists are kept by hand: a name only in the lazy map would reach the type
    # checker as Any (module __getattr__), silently unchecked.
    lazy_maps = {"ioc": "_LAZY", "datasets": "_LAZY_VIEW"}
    for package, lazy in lazy_maps.items():
        init = ROOT / package / "__init__.py"
        mapping, imported = _lazy_and_type_checking_names(init, lazy)
        assert mapping, init
        assert imported == mapping, init
