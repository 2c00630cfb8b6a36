"""The documented faces of ``cre_nlp.data`` and ``cre_nlp.identify``: each public name is the
defining module's own object and is listed in the face's docstring."""
import importlib

import pytest

FACES = {"cre_nlp.data": ("cre_nlp.data.testdata", "cre_nlp.data.simulate"),
         "cre_nlp.identify": ("cre_nlp.identify.ssi", "cre_nlp.identify.frf")}


@pytest.mark.parametrize("face", sorted(FACES))
def test_every_name_is_its_module_own_and_documented(face):
    pkg = importlib.import_module(face)
    homes = [importlib.import_module(m) for m in FACES[face]]
    for name in pkg.__all__:
        obj = getattr(pkg, name)
        assert any(getattr(h, name, None) is obj for h in homes), name
        assert f"``{name}``" in pkg.__doc__, name
        assert name in dir(pkg)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        getattr(pkg, "nothing")

