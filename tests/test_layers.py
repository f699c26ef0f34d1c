"""Imports point one way (docs/architecture.md): a package imports only from its own layer or the ones
below it, lazy imports inside functions included, so the simulator never depends on what is built
on it."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "lerobot_muvla"

# Bottom to top, as docs/architecture.md draws them.
LAYERS = (
    {"constants", "atomic_write"},
    {"sim"},
    {"mapping"},
    {"envs"},
    {"agents"},
    {"data"},
    {"model"},
    {"configuration_muvla", "processor_muvla", "modeling_muvla", "hub", "lerobot_plugin", "__init__"},
    {"eval"},
    {"report"},
    {"subprocess_runner", "lerobot_train"},
    {"train_pipeline", "dagger"},
    {"reproduce"},
    {"demo"},
    {"bench"},
)
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}


def imported_parts(tree: ast.AST):
    """(line, the lerobot_muvla part a statement imports) for every import in the module."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "lerobot_muvla":
            names = node.module.split(".")
            yield node.lineno, names[1] if len(names) > 1 else "__init__"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                names = alias.name.split(".")
                if names[0] == "lerobot_muvla":
                    yield node.lineno, names[1] if len(names) > 1 else "__init__"


def test_every_part_has_a_layer():
    parts = {
        p.name.removesuffix(".py")
        for p in PACKAGE.iterdir()
        if p.suffix == ".py" or (p / "__init__.py").is_file()
    }
    parts -= {"assets"}
    assert parts - set(RANK) == set(), "give the new part a layer here and in docs/architecture.md"


def test_no_part_imports_one_above_it():
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        part = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
        for line, target in imported_parts(ast.parse(path.read_text())):
            if target != part and RANK[target] > RANK[part]:
                upward.append(f"{path.relative_to(PACKAGE.parent)}:{line} imports {target} (above {part})")
    assert upward == []


def test_the_check_sees_an_upward_import():
    tree = ast.parse("def f():\n    from lerobot_muvla.eval.run import evaluate\n")
    assert list(imported_parts(tree)) == [(2, "eval")] and RANK["eval"] > RANK["sim"]
