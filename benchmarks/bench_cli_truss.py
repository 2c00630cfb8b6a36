"""Wall time of ``cre-nlp update`` with its defaults on the paper's Table 1 (HYPOTHETICAL truss).

The truss of ``cases/garteur_truss.py`` (our reconstruction of an unpublished
geometry, from ``../shared/data/garteur-sm11-truss-HYPOTHETICAL``) is written
as a model file, the Table 1 structure's 10 noise-free modes at the 78
sensors as a test file; then the command line runs in a fresh process, with
no option, ``--repeat`` times.  Printed: the wall times (median), the
largest error of Table 1's 11 factors, and the largest change of any other
parameter.  Target: all 11 within 1 %, nothing else beyond 2 %, under 30 s.

    python benchmarks/bench_cli_truss.py --repeat 3
"""
import argparse
import importlib.util
import json
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    spec = importlib.util.spec_from_file_location("garteur_truss", ROOT / "cases" / "garteur_truss.py")
    case = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(case)
    from cre_nlp import simulate_test
    from cre_nlp.io import models as io
    from cre_nlp.io import testfiles

    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        model, test, out = tmp / "truss.json", tmp / "truss_test.json", tmp / "report.json"
        io.save_model(model, case.model)
        testfiles.save_test(test, simulate_test(case.model.with_factors(case.TABLE_1), sensors=case.SENSORS, n_modes=10))
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "cre_nlp.cli.app", "update", str(model), str(test), "--json", str(out),
                            "--quiet"], check=True, stdout=subprocess.DEVNULL)
            times.append(time.perf_counter() - t0)
        rep = json.loads(out.read_text())
    found = {(f["element"], f["type"]): f["factor"] for f in rep["findings"]}
    err = max(abs(found.get(k, 1.0) / f - 1) for k, f in case.TABLE_1.items())
    other = max([abs(f - 1) for k, f in found.items() if k not in case.TABLE_1] or [0.0])
    print(f"cre-nlp update (defaults), truss Table 1, {args.repeat} runs: "
          f"{', '.join(f'{t:.1f}' for t in times)} s (median {statistics.median(times):.1f} s)")
    print(f"largest error of the 11 Table 1 factors: {100 * err:.3f} %; largest other change: {100 * other:.3f} %; "
          f"stages {len(rep['stages'])}; stop: {rep['stop_reason']}")


if __name__ == "__main__":
    main()
