"""The house rules of the package, checked on its source (issue 10).

* no function longer than 60 lines outside numba kernels (from ``def`` to its last
  line, the docstring not counted);
* no module imports another module's private (underscore) name;
* no import cycle (the operators on Shape build csg nodes, which are Shapes: csg lends
  them to base, as the compiler lends Shapes their programs);
* every Python snippet of the README and of docs/api.md runs;
* the README is a front page (at most 300 lines) whose links resolve.
"""
import ast
import pathlib
import re
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
PKG = ROOT / "volcsg"
MAX_LINES = 60
ALLOWED_CYCLES = []


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path, ast.parse(path.read_text())


def _is_package(name):
    return (ROOT / name.replace(".", "/") / "__init__.py").exists()


def _is_module(name):
    return _is_package(name) or (ROOT / (name.replace(".", "/") + ".py")).exists()


def _resolve(module, node, path):
    """Absolute name of the module a ``from ... import`` names."""
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    if path.name != "__init__.py":
        base = base[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _body_lines(fn):
    """Lines of ``fn`` from ``def`` to its end, less its docstring."""
    n = fn.end_lineno - fn.lineno + 1
    body = fn.body
    if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) \
            and isinstance(body[0].value.value, str):
        n -= body[0].end_lineno - body[0].lineno + 1
    return n


def _numba(fn):
    return any("njit" in ast.unparse(d) or "numba" in ast.unparse(d) for d in fn.decorator_list)


def test_no_long_functions():
    long = []
    for name, path, tree in _modules():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not _numba(node):
                n = _body_lines(node)
                if n > MAX_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "functions over 60 lines (docstring excluded):\n" + "\n".join(long)


def test_no_private_imports_across_modules():
    bad = []
    for name, path, tree in _modules():
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                src = _resolve(name, node, path)
                for alias in node.names:
                    if alias.name.startswith("_") and not alias.name.startswith("__"):
                        bad.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {alias.name} from {src}")
    assert not bad, "\n".join(bad)


def _runtime_nodes(tree):
    """Every node of ``tree`` but those under ``if TYPE_CHECKING:`` (imports for the
    annotations only, which never run)."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            skip.update(id(n) for child in node.body for n in ast.walk(child))
    return [n for n in ast.walk(tree) if id(n) not in skip]


def _graph():
    edges = {}
    for name, path, tree in _modules():
        out = edges.setdefault(name, set())
        for node in _runtime_nodes(tree):
            if isinstance(node, ast.ImportFrom):
                src = _resolve(name, node, path)
                if not src.startswith("volcsg"):
                    continue
                for alias in node.names:
                    sub = f"{src}.{alias.name}"
                    out.add(sub if _is_module(sub) else src)
            elif isinstance(node, ast.Import):
                out.update(a.name for a in node.names if a.name.startswith("volcsg"))
        out.discard(name)
    return edges


def _cycles(edges):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(comp)

    for v in list(edges):
        if v not in index:
            visit(v)
    return comps


def test_import_graph_has_only_the_documented_cycle():
    comps = _cycles(_graph())
    extra = [sorted(c) for c in comps if c not in ALLOWED_CYCLES]
    assert not extra, f"import cycles: {extra}"


def test_format_layer_does_not_import_mesh():
    for name, out in _graph().items():
        if name.startswith("volcsg.io"):
            assert "volcsg.meshing.mesh" not in out and "volcsg.meshing" not in out, name


def test_only_vdb_imports_pyopenvdb_and_only_cluster_imports_dask():
    for name, path, tree in _modules():
        text = path.read_text()
        if re.search(r"^\s*import pyopenvdb|^\s*from pyopenvdb", text, re.M):
            assert name == "volcsg.sampling.vdb", path
        if re.search(r"^\s*(from|import) (dask|distributed)", text, re.M):
            assert name == "volcsg.parallel.cluster", path


def _readme_snippets():
    """The Python snippets of the README and of every page of docs/."""
    text = "".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])
    return re.findall(r"```python\n(.*?)```", text, re.S)


def _toml_snippets():
    """The scene samples of docs/ (``toml`` blocks), as (page, text)."""
    return [(p.name, s) for p in sorted((ROOT / "docs").glob("*.md"))
            for s in re.findall(r"```toml\n(.*?)```", p.read_text(), re.S)]


@pytest.mark.parametrize("k", range(len(_toml_snippets())))
def test_docs_scene_samples_load(k, tmp_path):
    """Each scene sample of the docs loads as a scene (beside the shipped scenes'
    files it names), a whole scene or a fragment with an [output] naming its first object."""
    from volcsg.scene.load import load_scene

    page, text = _toml_snippets()[k]
    shutil.copytree(ROOT / "scenes", tmp_path / "scenes")
    if "[output]" not in text:
        text += '\n[output]\nresults = ["' + re.findall(r"^\[objects\.(\w+)\]", text, re.M)[0] + '"]\n'
    f = tmp_path / "scenes" / "sample.toml"
    f.write_text(text)
    assert load_scene(f).objects, page


def test_readme_has_python_snippets():
    assert len(_readme_snippets()) >= 2


def test_readme_is_a_front_page_whose_links_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#]+)\)", doc.read_text()):
            if "://" in target:
                continue
            assert (doc.parent / target).exists(), f"{doc.name} links to {target}, which is not there"


@pytest.mark.parametrize("k", range(len(_readme_snippets())))
def test_readme_snippet_runs(k, tmp_path):
    code = _readme_snippets()[k]
    shutil.copytree(ROOT / "scenes", tmp_path / "scenes")       # as from the repository's root
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, f"README snippet {k} failed:\n{code}\n--- stderr:\n{r.stderr[-3000:]}"


def test_public_functions_have_type_hints_and_objects_say_what_they_are():
    import typing

    import volcsg
    for f in (volcsg.sample, volcsg.validate, volcsg.slice, volcsg.formula, volcsg.load_program, volcsg.sphere,
              volcsg.box, volcsg.cylinder, volcsg.union, volcsg.difference, volcsg.load_mesh):
        hints = typing.get_type_hints(f)
        assert "return" in hints, f.__name__
    assert (ROOT / "volcsg" / "py.typed").is_file()
    assert repr(volcsg.sphere(1.0)) == "<Sphere, bounds [-1.0, -1.0, -1.0]..[1.0, 1.0, 1.0]>"
    assert repr(volcsg.halfspace([0, 0, 0], [0, 0, 1])) == "<HalfSpace, unbounded>"
    g = volcsg.sample(volcsg.sphere(1.0), 0.25)
    assert repr(g).startswith("<Grid ") and "voxel size 0.25" in repr(g) and "active voxels" in repr(g)


def test_mesh_to_and_from_trimesh():
    import volcsg
    m = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.25))
    t = m.to_trimesh()
    assert t.is_watertight and len(t.faces) == len(m.faces)
    back = volcsg.Mesh.from_trimesh(t)
    assert (back.vertices == m.vertices).all() and (back.faces == m.faces).all()
    with pytest.raises(volcsg.ParameterError, match="trimesh"):
        volcsg.Mesh.from_trimesh(3)


def test_every_public_function_and_method_has_type_hints():
    """The namespace's callables (and the public methods of its classes) annotate every
    parameter and their return: what an editor or mypy shows a user (py.typed is shipped)."""
    import inspect
    import volcsg
    bare = []
    for name in volcsg.__all__:
        obj = getattr(volcsg, name)
        if inspect.isclass(obj):
            if issubclass(obj, Exception):
                continue
            members = [(f"{name}.{m}", f) for m, f in inspect.getmembers(obj, inspect.isfunction)
                       if not m.startswith("_")]
        elif callable(obj):
            members = [(name, obj)]
        else:
            continue
        for qual, f in members:
            sig = inspect.signature(f)
            params = [p for n, p in sig.parameters.items() if n != "self"
                      and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
            if sig.return_annotation is inspect.Signature.empty or any(
                    p.annotation is inspect.Parameter.empty for p in params):
                bare.append(qual)
    assert not bare, f"no type hints: {', '.join(sorted(set(bare)))}"
    assert (ROOT / "volcsg" / "py.typed").is_file()
