"""The package's shape: a folder per kind of code, imports only downward, no import circle,
the public API at the root (the contract is ``[tool.importlinter]`` in pyproject.toml)."""
import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_circles_finds_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []


def test_the_layer_contract_holds():
    run = subprocess.run([str(LINT)], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout[-3000:]
    assert "1 kept, 0 broken" in run.stdout


def test_the_layer_contract_breaks_on_an_upward_import(tmp_path):
    """The same contract shape on a small package with one upward import is reported broken
    (so the check above can fail)."""
    pkg = tmp_path / "shape"
    for name, body in {"__init__.py": "", "model.py": "from shape import engine\n",
                       "engine.py": "from shape import model\n"}.items():
        (pkg / name).parent.mkdir(parents=True, exist_ok=True)
        (pkg / name).write_text(body)
    (tmp_path / ".importlinter").write_text(textwrap.dedent("""\
        [importlinter]
        root_package = shape
        [importlinter:contract:layers]
        name = layers
        type = layers
        containers = shape
        layers =
            engine
            model
        """))
    run = subprocess.run([str(LINT)], cwd=tmp_path, capture_output=True, text=True,
                         env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert run.returncode == 1 and "shape.model -> shape.engine" in run.stdout


def test_no_import_circle_in_the_package():
    graph = grimp.build_graph("auvtrack", exclude_type_checking_imports=True)
    edges = {m: set(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
    assert circles(edges) == []


def test_no_import_circle_in_bench():
    scripts = {p.stem: p for p in (ROOT / "bench").glob("*.py")}
    edges = {}
    for name, path in scripts.items():
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                found.add(node.module.split(".")[0])
        edges[name] = found & set(scripts)
    assert circles(edges) == []


def test_the_root_is_the_public_api():
    root = ROOT / "src" / "auvtrack"
    modules = sorted(p.name for p in root.glob("*.py"))
    assert len(modules) <= 8, modules
    import auvtrack

    missing = [n for n in auvtrack.__all__ if not hasattr(auvtrack, n)]
    assert missing == []
    from auvtrack import Controller, load_scenario, simulate  # noqa: F401
    with pytest.raises(AttributeError):
        auvtrack.no_such_name  # noqa: B018


def test_importing_auvtrack_loads_no_numerics():
    code = "import sys, auvtrack; print(sorted(m for m in ('numba', 'numpy', 'scipy') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]" and out.stderr == ""
