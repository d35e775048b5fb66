"""The package as users get it: public names at the top level, a non-editable
install that ships every module and the MJCF assets, and a layout whose
layers import only the layers below them."""
import ast
import os
import pathlib
import subprocess
import sys
import textwrap

import pytest

import mjsoil

ROOT = pathlib.Path(__file__).resolve().parents[1]
PKG = ROOT / "mjsoil"

#: each layer, with the layers it may import (DESIGN.md §6); the ground floor
#: is the package's top-level modules
LAYERS = {
    "envs": {"tools", "validation", "cosim", "surface", "grains", "soil", "vehicles", ""},
    "tools": {"validation", "cosim", "surface", "grains", "soil", "vehicles", ""},
    "validation": {"cosim", "surface", "grains", "soil", "vehicles", ""},
    "cosim": {"surface", "grains", "soil", ""},
    "surface": {"soil", ""},
    "grains": {"soil", ""},
    "soil": {""},
    "vehicles": {""},
    "": {""},
}


def test_public_names_resolve_lazily():
    code = textwrap.dedent("""
        import sys, mjsoil
        heavy = [m for m in ("numba", "mjsoil.cosim.coupler", "mjsoil.soil.carpet") if m in sys.modules]
        assert not heavy, heavy
        from mjsoil import attach, presets, terrain, Carpet, SoilParams, SoilDivergenceError
        assert attach is mjsoil.attach and callable(attach)
        assert "dry_sand" in presets.names() and callable(terrain.get)
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    with pytest.raises(AttributeError, match="no attribute 'atach'"):
        mjsoil.atach  # noqa: B018
    assert set(mjsoil.__all__) <= set(dir(mjsoil))


def _imports(path: pathlib.Path) -> set[str]:
    """Absolute mjsoil modules a file imports (relative imports resolved)."""
    rel = path.relative_to(ROOT).with_suffix("").parts
    pkg = list(rel[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("mjsoil")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            if mod.startswith("mjsoil"):
                # "from mjsoil.soil import presets" imports the module mjsoil.soil.presets
                found |= {f"{mod}.{a.name}" if (PKG.joinpath(*mod.split(".")[1:], a.name + ".py")).exists()
                          else mod for a in node.names}
    return found


def _layer(module: str) -> str:
    parts = module.split(".")[1:]
    return parts[0] if parts and (PKG / parts[0]).is_dir() else ""


def test_layers_import_only_downward_and_no_circle():
    graph = {}
    for f in PKG.rglob("*.py"):
        mod = ".".join(f.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        graph[mod] = _imports(f) - {mod}
    for mod, deps in graph.items():
        if mod in ("mjsoil", "mjsoil.__main__"):
            continue          # the facade and ``python -m mjsoil`` sit above every layer
        for d in deps:
            assert _layer(d) in LAYERS[_layer(mod)] | {_layer(mod)}, \
                f"{mod} imports {d}: upward across layers"
    # no circle among modules (a module importing its own package's __init__ is fine)
    state = {}

    def visit(m, stack):
        state[m] = 1
        for d in graph.get(m, ()):
            if d == "mjsoil" or m.startswith(d + "."):
                continue
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join([*stack, m, d]))
            if state.get(d) is None:
                visit(d, [*stack, m])
        state[m] = 2
    for m in graph:
        if state.get(m) is None:
            visit(m, [])


@pytest.mark.slow
def test_non_editable_install_ships_modules_and_assets(tmp_path):
    """``pip install .`` (not editable) into a folder: every module of the
    source tree is there, the MJCF files are found inside the installed
    package, and the command line runs from it."""
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                        "--no-build-isolation", "--target", str(target), str(ROOT)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    src = {p.relative_to(PKG).as_posix() for p in PKG.rglob("*.py")}
    got = {p.relative_to(target / "mjsoil").as_posix() for p in (target / "mjsoil").rglob("*.py")}
    assert src <= got, f"not installed: {sorted(src - got)}"
    code = textwrap.dedent("""
        import mjsoil, pathlib
        from mjsoil.vehicles import rovers
        here = pathlib.Path(mjsoil.__file__).resolve().parent
        assert rovers.ASSETS == here / "assets", rovers.ASSETS
        for name in rovers.names():
            rovers.load_model(name)
        print(here)
    """)
    env = dict(os.environ, PYTHONPATH=str(target))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert pathlib.Path(r.stdout.strip()) == (target / "mjsoil").resolve()
    r = subprocess.run([sys.executable, "-m", "mjsoil", "rollout", "--help"], capture_output=True,
                       text=True, env=env, cwd=tmp_path)
    assert r.returncode == 0 and "--rover" in r.stdout, r.stderr[-2000:]
