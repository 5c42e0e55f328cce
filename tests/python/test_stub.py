"""The type stub impactobs.pyi ships in the wheel and describes the module
as it is: the same public names, the same signatures, and docstrings that
name the seed's equations."""

import ast
import importlib.metadata
import inspect

from pyharness import REPO, io  # noqa: F401 (fixtures)

STUB = REPO / "python" / "impactobs.pyi"


def stub_tree():
    return ast.parse(STUB.read_text())


def test_stub_names_equal_the_module(io):
    tree = stub_tree()
    stub = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    runtime = {n for n in dir(io) if not n.startswith("_") and (inspect.isclass(getattr(io, n)) or callable(getattr(io, n)))}
    assert stub == runtime
    for cls in [n for n in tree.body if isinstance(n, ast.ClassDef)]:
        members = {m.name for m in cls.body if isinstance(m, ast.FunctionDef) and not m.name.startswith("_")}
        real = {m for m in dir(getattr(io, cls.name)) if not m.startswith("_")}
        assert members == real, cls.name


def params(args):
    names = [a.arg for a in args.posonlyargs + args.args + args.kwonlyargs]
    return [n for n in names if n != "self"]


def test_stub_signatures_equal_the_module(io):
    for node in stub_tree().body:
        targets = []
        if isinstance(node, ast.FunctionDef):
            targets.append((node, getattr(io, node.name)))
        elif isinstance(node, ast.ClassDef):
            cls = getattr(io, node.name)
            for m in node.body:
                if isinstance(m, ast.FunctionDef) and not any(isinstance(d, ast.Name) and d.id == "property" for d in m.decorator_list):
                    targets.append((m, cls if m.name == "__init__" else getattr(cls, m.name)))
        for fn, obj in targets:
            sig = inspect.signature(obj)
            real = [p for p in sig.parameters if p != "self"]
            assert real == params(fn.args), f"{fn.name}: runtime {real}, stub {params(fn.args)}"


def test_docstrings_name_the_seed_equations(io):
    for obj, eqs in [
        (io.simulate, ["(3.63)", "(3.59)"]),
        (io.design, ["(6.41)", "(6.34)", "(6.42)"]),
        (io.Observer, ["(5.8)", "(5.26)", "(6.34)", "(6.24)"]),
        (io.Model, ["(5.3)", "(6.1)"]),
        (io.compare, ["(7.6)"]),
        (io.Design, ["(6.24)"]),
    ]:
        doc = inspect.getdoc(obj) or ""
        for e in eqs:
            assert e in doc, (obj, e)


def test_runtime_docstrings_are_the_stubs(io):
    """One text: help() in Python shows what the stub says."""
    for node in stub_tree().body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            assert inspect.getdoc(getattr(io, node.name)) == inspect.cleandoc(ast.get_docstring(node, clean=False)), node.name


def test_wheel_ships_the_stub(io):
    files = [str(f) for f in importlib.metadata.files("impactobs")]
    assert any(f.endswith("impactobs/__init__.pyi") or f.endswith("impactobs.pyi") for f in files), files
    assert any(f.endswith("py.typed") for f in files), files
