"""One pipeline: every correction goes through a registered formulation's ``correct``;
the default is the registry's cre_joint; the driving layer has no import cycles,
no long functions, and no case script patches the library at run time."""
import ast
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import formulations
from cre_nlp import Staged, simulate_test, update
from cre_nlp.data.simulate import MODERATE_NOISE
from cre_nlp.lab.structures import CANTILEVER_SENSORS, EFFECTS, cantilever, simulated
from cre_nlp.pipeline.diagnose import diagnose
from formulations import cre_joint

ROOT = pathlib.Path(__file__).resolve().parents[1]
DRIVING = ["cre_nlp/localize/eliminated.py", "cre_nlp/localize/working.py", *sorted(
    str(p.relative_to(ROOT)) for folder in ("pipeline", "decide", "select")
    for p in (ROOT / "cre_nlp" / folder).glob("*.py"))]


@pytest.fixture
def calls(monkeypatch):
    """Every call of cre_joint's ``correct`` and every JointNLP built, and whether it was built inside
    one (or inside ``prepare``, the same formulation's build ahead)."""
    log = {"correct": [], "built": [], "inside": False}
    correct, init = cre_joint.Formulation.correct, cre_joint.JointNLP.__init__
    prepare = cre_joint.Formulation.prepare

    def spy_correct(self, pm, test, active, p, r, bounds, **kw):
        log["correct"].append((type(self).__module__, tuple(active)))
        log["inside"] = True
        try:
            return correct(self, pm, test, active, p, r, bounds, **kw)
        finally:
            log["inside"] = False

    def spy_init(self, *a, **kw):
        log["built"].append(log["inside"])
        return init(self, *a, **kw)

    def spy_prepare(self, *a, **kw):  # the NLP built ahead, while the noise-floor draws run
        log["inside"] = True
        try:
            return prepare(self, *a, **kw)
        finally:
            log["inside"] = False

    monkeypatch.setattr(cre_joint.Formulation, "correct", spy_correct)
    monkeypatch.setattr(cre_joint.Formulation, "prepare", spy_prepare)
    monkeypatch.setattr(cre_joint.JointNLP, "__init__", spy_init)
    return log


def _two_stage_case():
    model = cantilever()
    test = simulate_test(model.with_factors({(8, "I"): 2.0, (3, "I"): 0.7}), list(CANTILEVER_SENSORS), 5)
    return model, test


@pytest.mark.parametrize("selection", ["greedy", "sparse"])
def test_default_and_named_cre_joint_run_the_same_code(calls, selection):
    model, test = _two_stage_case()
    settings = Staged(selection=selection)
    runs = {}
    for how in (None, "cre_joint", formulations.get("cre_joint")):
        calls["correct"].clear()
        res = update(model, test, settings, formulation=how)
        n_corrections = sum(1 for s in res.stages if s.solver is not None)
        assert n_corrections >= 1
        # every stage that corrected went through cre_joint's correct, and nothing else built an NLP
        assert len(calls["correct"]) == n_corrections
        assert all(m == "formulations.cre_joint" for m, _ in calls["correct"])
        assert res.formulation == "cre_joint"
        runs[repr(how)] = (res.p, [tuple(s.active) for s in res.stages], list(calls["correct"]))
    assert all(calls["built"]) and calls["built"], "a JointNLP was built outside Formulation.correct"
    first = runs["None"]
    for p, stages, log in runs.values():
        assert np.array_equal(p, first[0])  # bit for bit: the same code on the same data
        assert stages == first[1] and log == first[2]
    assert set(formulations.resolve(None).__class__.__mro__) == set(cre_joint.Formulation.__mro__)


def test_diagnose_refits_go_through_the_formulation(calls):
    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "flexible joint")
    model, test = simulated(effect, noise=MODERATE_NOISE, seed=0)
    dg = diagnose(model, test, draws=3)
    corrections = sum(1 for s in dg.result.stages if s.solver is not None)
    # the update's corrections, 3 resampling refits, and the held-out refit
    assert len(calls["correct"]) == corrections + 3 + 1
    assert calls["built"] and all(calls["built"])


@pytest.mark.parametrize("call", ["update", "diagnose"])
@pytest.mark.parametrize("options, words", [({"no_such_option": 1}, "no_such_option"),
                                            ({"max_iter": "many"}, "type mismatch")])
def test_options_ipopt_rejects_are_an_error_before_any_work(monkeypatch, call, options, words):
    """IPOPT options are checked on entry: the localization never runs for options the
    correction would reject only after it."""
    import cre_nlp.pipeline.update
    from cre_nlp.errors import InputError

    def reached(*a, **kw):
        raise AssertionError("the localization ran before the options were checked")

    monkeypatch.setattr(cre_nlp.pipeline.update, "Localizer", reached)
    effect = next(e for e in EFFECTS if e.structure == "cantilever" and e.name == "flexible joint")
    model, test = simulated(effect, seed=0)
    run = update if call == "update" else diagnose
    with pytest.raises(InputError, match=words):
        run(model, test, ipopt_options=options)
    with pytest.raises(AssertionError, match="localization ran"):  # valid options pass the check
        run(model, test, ipopt_options={"max_iter": 200, "tol": 1e-9})


def _imports(path):
    """Project modules imported anywhere in ``path`` (function-level imports included)."""
    tree = ast.parse(path.read_text())
    mod = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    pkg = pkg.removesuffix(".__init__")
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            out.add(target)
            out |= {f"{target}.{a.name}" for a in node.names}
    return out


def test_no_import_cycles():
    files = [p for d in ("cre_nlp", "formulations") for p in (ROOT / d).rglob("*.py")]
    names = {}
    for p in files:
        mod = ".".join(p.relative_to(ROOT).with_suffix("").parts)
        names[mod.removesuffix(".__init__")] = p
    graph = {m: {t for t in _imports(p) if t in names and t != m} for m, p in names.items()}
    state, cycles = {}, []

    def visit(m, stack):
        state[m] = 1
        for t in graph[m]:
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t, stack + [t])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert cycles == []


@pytest.mark.parametrize("module", ["cre_nlp.pipeline.update", "cre_nlp.pipeline.diagnose", "cre_nlp.pipeline.stage",
                                    "cre_nlp.pipeline.settings", "cre_nlp.pipeline.results", "cre_nlp.decide.rules",
                                    "cre_nlp.decide.verdict", "cre_nlp.localize.kkt",
                                    "cre_nlp.select.sparse", "cre_nlp.select.greedy", "formulations.cre_joint",
                                    "formulations.cre_reduced", "cre_nlp.io.models", "cre_nlp.io.testfiles", "cre_nlp.io.uff", "cre_nlp.cli.app"])
def test_each_module_imports_alone(module):
    subprocess.run([sys.executable, "-c", f"import {module}"], check=True, cwd=ROOT, timeout=120)


@pytest.mark.parametrize("path", DRIVING)
def test_driving_layer_functions_fit_on_a_screen(path):
    tree = ast.parse((ROOT / path).read_text())
    long = [(n.name, n.end_lineno - n.lineno + 1) for n in ast.walk(tree)
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > 80]
    assert long == []


@pytest.mark.parametrize("path", sorted(str(p.relative_to(ROOT)) for p in (ROOT / "cases").glob("*.py")))
def test_case_scripts_patch_nothing(path):
    """No case script assigns into an imported module (run-time patching) or loads C libraries itself."""
    tree = ast.parse((ROOT / path).read_text())
    modules = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            modules |= {a.asname or a.name for a in node.names
                        if node.module and (node.module.startswith("cre_nlp") or node.module == "formulations")
                        and a.name[:1].islower()}
    assert "ctypes" not in modules
    patched = [ast.unparse(t) for node in ast.walk(tree) if isinstance(node, (ast.Assign, ast.AugAssign))
               for t in (node.targets if isinstance(node, ast.Assign) else [node.target])
               if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id in modules]
    assert patched == []


def test_auto_selection_is_sparse_for_exact_data_and_greedy_otherwise():
    from cre_nlp.hypotheses.frame import hypothesis_model
    from cre_nlp.pipeline.stage import resolve_selection

    model, test = _two_stage_case()
    noisy = simulate_test(model, list(CANTILEVER_SENSORS), 5, noise=MODERATE_NOISE, seed=0)
    joint = formulations.get("cre_joint")
    assert resolve_selection("auto", model.parametric(), joint, test) == "sparse"
    assert resolve_selection("auto", model.parametric(), joint, test, (0.005, 0.03)) == "greedy"  # assumed std
    assert resolve_selection("auto", model.parametric(), joint, test, (0.0, 0.0)) == "sparse"  # exact
    assert resolve_selection("auto", model.parametric(), joint, noisy) == "greedy"
    assert resolve_selection("auto", hypothesis_model(model), joint, test) == "greedy"
    assert resolve_selection("auto", model.parametric(), formulations.get("cre_reduced"), test) == "greedy"
    assert resolve_selection("greedy", model.parametric(), joint, test) == "greedy"
    # update assumes 0.5 % / 3 % for a test without std: greedy, each pick through the noise test;
    # data stated exact (noise (0, 0)): sparse
    assert update(model, test).selection == "greedy" and update(model, noisy).selection == "greedy"
    assert update(model, test, noise=(0.0, 0.0)).selection == "sparse"


@pytest.mark.parametrize("module,blocked,call", [
    ("cre_nlp.io.uff", "pyuff", lambda m: m._pyuff()),
    ("cre_nlp.lab.executors", "distributed", lambda m: m.make_executor("dask")),
])
def test_a_missing_extra_is_a_one_line_error_naming_the_install(monkeypatch, module, blocked, call):
    import builtins
    import importlib

    from cre_nlp.errors import InputError

    real_import = builtins.__import__

    def fake(name, *args, **kw):
        if name == blocked or name.startswith(blocked + "."):
            raise ImportError(name)
        return real_import(name, *args, **kw)

    mod = importlib.import_module(module)
    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(InputError, match=r"pip install 'cre_nlp\[(uff|study)\]'") as err:
        call(mod)
    assert "\n" not in str(err.value)
