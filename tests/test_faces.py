"""The documented faces: the package ``cre_nlp`` and its folders.  Each public name is the
defining module's own object, is named in the face's docstring, and is not shadowed by a
submodule of the same name (which would make ``from face import name`` give the module
once that submodule is imported); what ``cases/`` and ``studies/`` import comes from a face."""
import ast
import importlib
import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
FACES = ["cre_nlp", "cre_nlp.model", "cre_nlp.data", "cre_nlp.hypotheses", "cre_nlp.decide", "cre_nlp.pipeline", "cre_nlp.planning",
         "cre_nlp.identify", "cre_nlp.report", "cre_nlp.cli"]
#: the faces that import their names (folders whose modules are imported together anyway)
EAGER = ["cre_nlp.localize", "cre_nlp.select", "cre_nlp.io", "cre_nlp.lab"]


@pytest.mark.parametrize("face", FACES)
def test_every_name_is_its_module_own_documented_and_unshadowed(face):
    pkg = importlib.import_module(face)
    homes = pkg.__getattr__.homes
    assert sorted(homes) == pkg.__all__ == dir(pkg)
    for name, module in homes.items():
        assert getattr(pkg, name) is getattr(importlib.import_module(module), name), name
        assert f"``{name}``" in pkg.__doc__, name
        assert importlib.util.find_spec(f"{face}.{name}") is None, f"{face}.{name} is also a module"
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        pkg.__getattr__("nothing")


@pytest.mark.parametrize("face", EAGER)
def test_every_eager_face_is_documented(face):
    pkg = importlib.import_module(face)
    assert pkg.__doc__ and len(pkg.__doc__.strip().splitlines()) >= 3
    for name in getattr(pkg, "__all__", ()):
        getattr(pkg, name)


def _imported(path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("cre_nlp"):
            yield node.module, node.lineno
        elif isinstance(node, ast.Import):
            yield from ((a.name, node.lineno) for a in node.names if a.name.startswith("cre_nlp"))


@pytest.mark.parametrize("path", sorted(str(p.relative_to(ROOT)) for d in ("cases", "studies")
                                        for p in (ROOT / d).glob("*.py")))
def test_cases_and_studies_use_only_the_faces(path):
    faces = set(FACES) | set(EAGER) | {"cre_nlp.errors"}
    inner = [f"{path}:{line}: {module}" for module, line in _imported(ROOT / path) if module not in faces]
    assert inner == []
