"""The package layout's rules, checked on the source: every stage in its folder, selection and
decision meeting only in ``pipeline/``, the rule of a noise test asked of its object (never
tested as a string outside ``decide/``), models told apart by the ``Model`` protocol, and
modules, classes and functions short enough to read."""
import ast
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SOURCES = sorted(p for d in ("cre_nlp", "formulations") for p in (ROOT / d).rglob("*.py"))
LIMITS = {"module": 600, "class": 300, "function": 80}
FOLDERS = ("model", "data", "hypotheses", "localize", "select", "decide", "pipeline", "identify", "io", "report",
           "cli", "lab", "planning")


def _rel(p):
    return str(p.relative_to(ROOT))


def _imports(path):
    """Absolute names of the project modules ``path`` imports, function-level imports included."""
    mod = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    pkg = mod.removesuffix(".__init__") if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            out |= {base} | {f"{base}.{a.name}" for a in node.names}
    return out


def test_every_stage_has_its_folder_and_the_package_no_loose_modules():
    assert all((ROOT / "cre_nlp" / f / "__init__.py").is_file() for f in FOLDERS)
    loose = sorted(p.name for p in (ROOT / "cre_nlp").glob("*.py"))
    assert loose == ["__init__.py", "_lazy.py", "errors.py", "parallel.py"]


@pytest.mark.parametrize("folder, never", [("select", "cre_nlp.decide"), ("decide", "cre_nlp.select"),
                                           ("decide", "cre_nlp.pipeline"), ("select", "cre_nlp.pipeline"),
                                           ("identify", "cre_nlp.io"), ("model", "cre_nlp.pipeline")])
def test_a_folder_never_imports_another(folder, never):
    bad = [(_rel(p), m) for p in (ROOT / "cre_nlp" / folder).rglob("*.py") for m in sorted(_imports(p))
           if m == never or m.startswith(never + ".")]
    assert bad == []


def test_the_noise_test_rule_is_never_tested_as_a_string_outside_decide():
    rule = re.compile(r"""(\brule\w*\s*(==|!=|\bin\b))|((==|!=)\s*["'](level|z99)["'])|(["'](level|z99)["']\s*(==|!=))""")
    bad = [f"{_rel(p)}:{i}" for p in SOURCES if "decide" not in p.parts
           for i, line in enumerate(p.read_text().splitlines(), 1) if rule.search(line.split("#")[0])]
    assert bad == []


def test_no_hasattr_parametric_anywhere():
    files = [p for d in ("cre_nlp", "formulations", "tests", "cases", "studies", "benchmarks")
             for p in (ROOT / d).rglob("*.py")]
    pattern = re.compile(r"hasattr\([^)]*[\"']parametric[\"']\)")
    bad = [f"{_rel(p)}:{i}" for p in files if p != pathlib.Path(__file__)
           for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert bad == []


@pytest.mark.parametrize("path", [_rel(p) for p in SOURCES])
def test_modules_classes_and_functions_fit_their_limits(path):
    text = (ROOT / path).read_text()
    long = []
    if len(text.splitlines()) > LIMITS["module"]:
        long.append(("module", len(text.splitlines())))
    for n in ast.walk(ast.parse(text)):
        what = "class" if isinstance(n, ast.ClassDef) else "function" if isinstance(
            n, (ast.FunctionDef, ast.AsyncFunctionDef)) else None
        if what and n.end_lineno - n.lineno + 1 > LIMITS[what]:
            long.append((f"{what} {n.name}", n.end_lineno - n.lineno + 1))
    assert long == []
