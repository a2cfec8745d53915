"""The one-way data flow: every import inside viscoarm goes down the layers, never up.

params -> dynamics -> human / equipment / identification -> control -> learning ->
trajectories / analysis -> loop -> studies -> report / bench / envs -> cli. A module may import
its own layer and any layer below it; the utilities (errors, file I/O, CSV parsing) sit under everything, and the package root only
holds the lazy top-level names. The test reads every ``from ... import`` and ``import``
statement (those inside functions too) and fails on any arrow running back up; it has no list
of exceptions.
"""
import ast
from pathlib import Path

import viscoarm

ROOT = Path(viscoarm.__file__).parent

#: layer of every top-level room of the package (lower imports nothing higher)
LAYERS = {
    "": 0, "errors": 0, "fileio": 0, "csvinput": 0,
    "params": 1,
    "dynamics": 2,
    "human": 3, "equipment": 3, "identification": 3,
    "control": 4,
    "learning": 5,
    "trajectories": 6, "analysis": 6,
    "loop": 7,
    "studies": 8,
    "report": 9, "bench": 9, "envs": 9,
    "cli": 10,
}


def _room(module: str) -> str:
    parts = module.split(".")
    assert parts[0] == "viscoarm", module
    return parts[1] if len(parts) > 1 else ""


def _module_name(path: Path, root: Path = ROOT) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, root: Path = ROOT):
    """(line, absolute module) of every viscoarm import in ``path``."""
    mod = _module_name(path, root)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("viscoarm"):
                if _room(target) == "" and node.module is None:   # from .. import x
                    for alias in node.names:
                        yield node.lineno, f"{target}.{alias.name}"
                else:
                    yield node.lineno, target
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("viscoarm"):
                    yield node.lineno, alias.name


def _upward_arrows(root: Path = ROOT):
    bad = []
    for path in sorted(root.rglob("*.py")):
        src = _room(_module_name(path, root))
        for line, target in _imports(path, root):
            dst = _room(target)
            if dst == "" and target != "viscoarm":
                dst = target.split(".")[1] if target.count(".") else ""
            if dst not in LAYERS:            # `from .. import __version__` and the like
                dst = ""
            if LAYERS[dst] > LAYERS[src]:
                bad.append(f"{path.relative_to(root)}:{line}: {src or 'viscoarm'} "
                           f"(layer {LAYERS[src]}) imports {target} (layer {LAYERS[dst]})")
    return bad


def test_every_room_has_a_layer():
    rooms = {p.stem if p.is_file() else p.name for p in ROOT.iterdir()
             if (p.suffix == ".py" or (p.is_dir() and (p / "__init__.py").exists()))}
    rooms = {"" if r == "__init__" else r for r in rooms}
    assert rooms <= set(LAYERS), f"give these a layer: {sorted(rooms - set(LAYERS))}"


def test_no_import_runs_back_up_the_layers():
    bad = _upward_arrows()
    assert not bad, "imports against the data flow:\n" + "\n".join(bad)


def test_the_checker_sees_an_upward_import(tmp_path):
    """The scanner itself, on a small tree: params importing the loop (inside a function, and
    absolutely) is reported; the loop importing params is not."""
    root = tmp_path / "viscoarm"
    for sub in ("params", "loop"):
        (root / sub).mkdir(parents=True)
        (root / sub / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "params" / "probe.py").write_text("def f():\n    from ..loop.run import Run\n"
                                              "    import viscoarm.loop\n    return Run\n")
    (root / "loop" / "run.py").write_text("from ..params import probe\nfrom .. import __version__\n")
    bad = _upward_arrows(root)
    assert len(bad) == 2 and all(b.startswith("params/probe.py:") for b in bad), bad
