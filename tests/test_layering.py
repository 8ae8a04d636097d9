"""The package layering, enforced by walking every import (module level and inside functions).

- Stage packages (`sampling`, `amap`, `toolpath`, `postproc`, `verify`) take and return
  arrays and small frozen dataclasses: none imports `pipeline`, `job` or `cli`, and
  none imports another stage (no later stage, no sideways import).
- The floors below them (`geometry`, `machine`, `cutsim`) import no stage, and
  `geometry` imports neither `machine` nor `cutsim`.
- `pipeline` is the only package that sees a `Job` or an artifact file; it imports
  no `cli`. Only `cli` imports click.
"""

from __future__ import annotations

import ast
from pathlib import Path

import sculptcam

ROOT = Path(sculptcam.__file__).parent

#: modules every package may import
BASE = {"errors", "fileio", "parallel", "samples", "yamlsafe"}
FLOORS = {"geometry", "machine", "cutsim"}
STAGES = {"sampling", "amap", "toolpath", "postproc", "verify"}
#: what each floor may import besides BASE and itself
FLOOR_DEPS = {"geometry": set(), "machine": {"geometry"}, "cutsim": {"geometry"}}


def _top(module: str) -> str | None:
    """The first component below ``sculptcam`` of a dotted module name, or None."""
    parts = module.split(".")
    if parts[0] != "sculptcam":
        return None
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, module, names) of every import in a file, relative ones resolved."""
    rel = path.relative_to(ROOT.parent).with_suffix("")
    package = list(rel.parts if path.name == "__init__.py" else rel.parts[:-1])
    if path.name == "__init__.py":
        package = package[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name, []) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.append((node.lineno, module, [a.name for a in node.names]))
    return out


def _targets(module: str, names: list[str]) -> set[str]:
    """The sculptcam top-level parts an import statement reaches."""
    top = _top(module)
    if top is None:
        return set()
    if top == "":  # from sculptcam import x
        return set(names)
    return {top}


def violations() -> list[str]:
    """One line per import that breaks a rule: file:line, what, and the rule."""
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        own = path.relative_to(ROOT).parts[0].removesuffix(".py")
        for line, module, names in _imports(path):
            where = f"{path.relative_to(ROOT.parent)}:{line}: imports {module or names}"
            if module == "click" or module.startswith("click."):
                if own != "cli":
                    found.append(f"{where}: only cli imports click")
                continue
            for target in _targets(module, names) - {own}:
                if target == "cli":
                    if own != "__main__":
                        found.append(f"{where}: nothing below the CLI imports cli")
                elif own in STAGES | FLOORS and target in {"pipeline", "job"}:
                    found.append(f"{where}: a stage or floor never sees the job or the pipeline")
                elif own in STAGES and target in STAGES:
                    found.append(f"{where}: no stage imports another stage")
                elif own in FLOORS and target in STAGES:
                    found.append(f"{where}: a floor imports no stage")
                elif own in FLOORS and target in FLOORS - FLOOR_DEPS[own]:
                    found.append(f"{where}: {own} may import only {sorted(FLOOR_DEPS[own])}")
    return found


def test_layering():
    broken = violations()
    assert not broken, "\n".join(broken)


def test_layering_catches_a_sideways_import(tmp_path, monkeypatch):
    """The walk finds a stage importing another stage, in a function body too."""
    fake = tmp_path / "sculptcam"
    (fake / "toolpath").mkdir(parents=True)
    (fake / "__init__.py").write_text("")
    (fake / "toolpath" / "__init__.py").write_text("")
    (fake / "toolpath" / "x.py").write_text(
        "def f():\n    from sculptcam.verify import check\n    from ..job import Job\n"
    )
    (fake / "geometry.py").write_text("import click\n")
    monkeypatch.setattr(__import__(__name__, fromlist=["ROOT"]), "ROOT", fake)
    broken = violations()
    assert any("no stage imports another stage" in b for b in broken), broken
    assert any("never sees the job" in b for b in broken), broken
    assert any("only cli imports click" in b for b in broken), broken
