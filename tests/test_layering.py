"""Imports flow one way: experiments -> trainers -> torchprox; torchprox never needs TorchRL."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_import_torchprox_loads_neither_torchrl_nor_trainers():
    code = ("import sys, torchprox, torchprox.export, torchprox.costmap, torchprox.plotting, torchprox.ros; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torchrl', 'tensordict', 'trainers', "
            "'experiments')); print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout + res.stderr


def test_cli_help_loads_no_torchrl():
    code = ("import sys; from trainers.cli import build_parser; build_parser().format_help(); "
            "sys.exit(1 if 'torchrl' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_torchprox_source_never_imports_upward():
    for path in (ROOT / "torchprox").rglob("*.py"):
        assert not _imports(path) & {"trainers", "experiments", "torchrl", "tensordict"}, path


def test_trainers_never_import_experiments():
    for path in (ROOT / "trainers").rglob("*.py"):
        assert "experiments" not in _imports(path), path


def _module_of(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _resolve(path: Path, root: Path, node: ast.ImportFrom) -> str:
    """The absolute module an ``ImportFrom`` names (relative imports resolved from ``path``)."""
    if not node.level:
        return node.module or ""
    package = _module_of(path, root).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    base = package[: len(package) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _is_module(root: Path, dotted: str) -> bool:
    path = root.joinpath(*dotted.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def private_imports(path: Path, root: Path = ROOT) -> list[str]:
    """Imports in ``path`` of another module's private name (``from m import _x``) or of a private
    module of another package (``torchprox._io`` from ``trainers``), and reads of a private name
    through an imported module of the project (``tasks._FRONT_CONE``)."""
    own_package = _module_of(path, root).split(".")[0]
    tree = ast.parse(path.read_text())
    bad = []
    modules: dict[str, str] = {}  # local name -> the project module it is bound to
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            module = _resolve(path, root, node)
            names = [a.name for a in node.names]
            modules.update({a.asname or a.name: f"{module}.{a.name}" for a in node.names
                            if _is_module(root, f"{module}.{a.name}")})
        elif isinstance(node, ast.Import):
            module, names = "", [a.name for a in node.names]
            modules.update({a.asname: a.name for a in node.names if a.asname and _is_module(root, a.name)})
        else:
            continue
        for full in ([module] if module else []) + [f"{module}.{n}" if module else n for n in names]:
            parts = full.split(".")
            hit = next((i for i, part in enumerate(parts[1:], start=1) if _private(part)), None)
            # a private module of another package, or a private name taken from any other module
            if hit is not None and (parts[0] != own_package or (hit == len(parts) - 1 and full != module)):
                bad.append(f"{path.relative_to(root)}:{node.lineno} imports {full}")
                break
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and _private(node.attr) and isinstance(node.value, ast.Name)
                and node.value.id in modules):
            bad.append(f"{path.relative_to(root)}:{node.lineno} reads {modules[node.value.id]}.{node.attr}")
    return sorted(set(bad))


def test_no_module_imports_another_modules_private_names():
    found = [hit for top in ("torchprox", "trainers", "experiments") for path in sorted((ROOT / top).rglob("*.py"))
             for hit in private_imports(path)]
    assert not found, "private names imported across modules:\n" + "\n".join(found)


def test_the_private_import_rule_catches_what_it_should(tmp_path):
    pkg = tmp_path / "trainers"
    pkg.mkdir()
    src = pkg / "probe.py"
    (pkg / "env.py").write_text("_MEANS = 1\n")
    (tmp_path / "torchprox" / "planning").mkdir(parents=True)
    (tmp_path / "torchprox" / "planning" / "tasks.py").write_text("_FRONT_CONE = 1\n")
    src.write_text("from torchprox._io import atomic_write_text\nfrom .env import _MEANS\n"
                   "from torchprox.planning.trrt import plan_trrt\nfrom ._config import check\nimport torchprox._io\n"
                   "from torchprox.planning import tasks\nx = tasks._FRONT_CONE + tasks.FRONT\nself._ok = 1\n")
    hits = private_imports(src, tmp_path)
    assert [h.split(" ", 1)[1] for h in hits] == [
        "imports torchprox._io", "imports trainers.env._MEANS", "imports torchprox._io",
        "reads torchprox.planning.tasks._FRONT_CONE"], hits


def _project_imports(path: Path) -> set[str]:
    """Every project module ``path`` imports, relative imports resolved (``trainers.runs.learn``)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            module = _resolve(path, ROOT, node)
            found.add(module)
            found |= {f"{module}.{a.name}" for a in node.names if _is_module(ROOT, f"{module}.{a.name}")}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
    return {m for m in found if m.split(".")[0] in ("torchprox", "trainers", "experiments")}


def test_learners_never_import_runs_or_the_cli():
    for path in sorted((ROOT / "trainers" / "learners").rglob("*.py")):
        bad = {m for m in _project_imports(path) if m.startswith(("trainers.runs", "trainers.cli"))}
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_runs_never_import_the_cli():
    for path in sorted((ROOT / "trainers" / "runs").rglob("*.py")):
        bad = {m for m in _project_imports(path) if m.startswith("trainers.cli")}
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


#: What the feedback log may import from the project: the layers at or below the social model.
_BELOW_SOCIAL = {"torchprox", "torchprox.errors", "torchprox.io", "torchprox.validate", "torchprox.membership",
                 "torchprox.fis", "torchprox.social", "torchprox.feedback.answers"}


def _closure(start: str) -> set[str]:
    """``start`` and every project module it imports, transitively (module files only)."""
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        path = ROOT.joinpath(*m.split("."))
        file = path.with_suffix(".py") if path.with_suffix(".py").is_file() else path / "__init__.py"
        # the root package re-exports everything: its own imports are not the log's
        if m != "torchprox" and file.is_file():
            todo.extend(x for x in _project_imports(file) if x.startswith("torchprox"))
    return seen


def test_the_feedback_log_imports_nothing_above_the_social_model():
    used = _closure("torchprox.feedback.log") - {"torchprox.feedback.log"}
    assert used <= _BELOW_SOCIAL, f"torchprox.feedback.log reaches {sorted(used - _BELOW_SOCIAL)}"
