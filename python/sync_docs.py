"""Copies the docstrings of impactobs.pyi into the Rust doc comments of the
items they describe (tests/python/test_stub.py checks they agree). Run from
the repository root: .venv/bin/python python/sync_docs.py"""
import ast, inspect, re, sys
stub = ast.parse(open("python/impactobs.pyi").read())
docs = {n.name: inspect.cleandoc(ast.get_docstring(n, clean=False)) for n in stub.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
targets = {"Model": ("python/src/model.rs", '#[pyclass(name = "Model"'),
           "Design": ("python/src/design.rs", '#[pyclass(name = "Design"'),
           "Observer": ("python/src/observer.rs", '#[pyclass(name = "Observer"'),
           "simulate": ("python/src/simulate.rs", "pub fn simulate<"),
           "design": ("python/src/design.rs", "pub fn design("),
           "compare": ("python/src/compare.rs", "pub fn compare<")}
for name, (path, anchor) in targets.items():
    lines = open(path).read().split("\n")
    i = next(k for k, l in enumerate(lines) if l.startswith(anchor))
    j = i
    while lines[j - 1].startswith("#["):
        j -= 1
    k = j
    while lines[k - 1].startswith("///"):
        k -= 1
    new = ["/// " + l if l else "///" for l in docs[name].split("\n")]
    lines[k:j] = new
    open(path, "w").write("\n".join(lines))
