"""The argument parser of ``cre-nlp``: one function per subcommand's arguments
(``run``, ``update``, ``diagnose``, ``identify``, ``study``), and the options the
subcommands share."""
from __future__ import annotations

import argparse


class _Parser(argparse.ArgumentParser):
    """argparse with the package's one-line errors: ``error: cre-nlp update: PROBLEM`` (exit 2)."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def _add_solver_arguments(p):
    """The options of the correction: --max-per-stage, --selection, --formulation, --ipopt."""
    p.add_argument("--max-per-stage", type=int, default=None, metavar="N",
                   help="at most N parameters freed per stage (default: see README)")
    p.add_argument("--selection", choices=("auto", "greedy", "sparse"), default="auto",
                   help="how a stage picks the parameters it frees (default auto: the sparse joint fit for "
                        "data without std, greedy for data with std and when the candidates include springs)")
    p.add_argument("--formulation", metavar="NAME", default=None,
                   help="the correction formulation (default cre_joint; also cre_reduced, cre_eliminated, "
                        "eigensensitivity)")
    p.add_argument("--ipopt", metavar="KEY=VALUE", action="append", default=None,
                   help="an IPOPT option for the NLP formulations (repeatable), e.g. --ipopt max_iter=200")


def _output_arguments(p):
    """``--json``, ``--quiet`` and ``--report`` of ``run``, ``update`` and ``diagnose``."""
    p.add_argument("--json", metavar="OUT", help="write the JSON report here")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--report", metavar="DIR", help="write the report here: report.html (one page to open "
                   "or send), report.md with PNG figures, report.json")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``cre-nlp`` and its subcommands."""
    parser = _Parser(prog="cre-nlp", description="FE model updating from modal tests by the "
                                     "error in constitutive relation (joint CasADi/IPOPT NLP).",
                     epilog="exit status: 0 done; 2 bad input, or an output (a file or the standard output) "
                            "that cannot be written, one line on stderr; 3 a failed solve; study: 1 a system "
                            "error, 130 interrupted")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_run_arguments, _update_arguments, _diagnose_arguments):
        _output_arguments(add(sub))
    _identify_arguments(sub)
    _plan_arguments(sub)
    _study_arguments(sub)
    return parser


def _run_arguments(sub):
    """``cre-nlp run CASE.py``."""
    p_run = sub.add_parser("run", help="run a case script (cases/*.py) and print the report")
    p_run.add_argument("case")
    return p_run


def _update_arguments(sub):
    """``cre-nlp update MODEL.json TEST.json`` and its options."""
    p_upd = sub.add_parser("update", help="update a model (JSON) from test data (JSON, or UFF .uff/.unv)")
    p_upd.add_argument("model")
    p_upd.add_argument("test")
    p_upd.add_argument("--r", type=float, nargs="+", help="confidence r per stage (default: see README)")
    p_upd.add_argument("--max-stages", type=int, default=None)
    p_upd.add_argument("--updated-model", metavar="OUT", help="write the updated model (same JSON format)")
    p_upd.add_argument("--node-tol", type=float, metavar="METRES", help="UFF test: map test nodes to the nearest "
                       "model node within this distance (default: by id, else 1%% of the model's size)")
    p_upd.add_argument("--level", type=float, default=None, metavar="P",
                       help="the noise test's level, as diagnose's (the modal data's chi2 in their stated std "
                            "and the candidates' likelihood ratio; up to 199 noise draws at P = 0.01; "
                            "default 0.01)")
    p_upd.add_argument("--noise", type=float, nargs=2, metavar=("FREQ", "SHAPE"), default=None,
                       help="relative std assumed when the test states none (default 0.005 0.03, as diagnose; "
                            "0 0 treats the data as exact)")
    p_upd.add_argument("--rule", choices=("level", "max"), default="level",
                       help="level: the calibrated noise test (default); max: a candidate must remove more of "
                            "the CRE than the best one removes from the largest of 8 noise draws (not calibrated)")
    p_upd.add_argument("--min-gain", type=float, default=None, metavar="SHARE",
                       help="the smallest share of a stage's CRE a candidate must remove to be tried "
                            "(default 0.05)")
    _add_solver_arguments(p_upd)
    return p_upd


def _diagnose_arguments(sub):
    """``cre-nlp diagnose MODEL.json TEST.json`` and its options."""
    p_dia = sub.add_parser("diagnose", help="what the model gets wrong, the cause in words, the model "
                           "extended, and the gain (MODEL JSON, TEST JSON or UFF)")
    p_dia.add_argument("model")
    p_dia.add_argument("test")
    p_dia.add_argument("--kinds", nargs="+", metavar="KIND", default=None,
                       help="hypothesis kinds (default all): element point_mass support_spring hinge_spring")
    p_dia.add_argument("--noise", type=float, nargs=2, metavar=("FREQ", "SHAPE"), default=None,
                       help="relative std assumed when the test states none (default 0.005 0.03; 0 0 = exact data)")
    p_dia.add_argument("--held-out", type=int, nargs="*", metavar="MODE", default=None,
                       help="test modes (1-based) held out for the gain check (default: the highest of >= 4 modes; "
                            "give the flag alone for none)")
    p_dia.add_argument("--n-modes", type=int, default=None, help="use only the first N test modes")
    p_dia.add_argument("--draws", type=int, default=0, help="noise-resampling refits for a resampling std "
                       "(default 0: the std given is the linearized std of the CRE estimate, with its Cramer-Rao bound)")
    p_dia.add_argument("--level", type=float, default=0.01, help="level of the noise test: the chance that an exact "
                       "model with its noise as stated is judged anything but adequate (default 0.01)")
    p_dia.add_argument("--noise-scale", default="auto", metavar="FACTOR|auto",
                       help="a factor on the stated (or assumed) std (1: as stated), or 'auto' (default): when "
                            "the corrected model's residuals reject the std at the level, the std times their "
                            "estimate of it (1 to 3), diagnosed again")
    p_dia.add_argument("--posterior", default="0", metavar="N",
                       help="N MCMC samples of the accepted parameters' posterior (e.g. 1000; needs emcee: "
                            "pip install 'cre_nlp[posterior]'); default 0: none")
    p_dia.add_argument("--r", type=float, nargs="+", help="confidence r per stage (default: see README)")
    p_dia.add_argument("--max-stages", type=int, default=None)
    p_dia.add_argument("--updated-model", metavar="OUT",
                       help="write the corrected and extended model (same JSON format)")
    p_dia.add_argument("--node-tol", type=float, metavar="METRES", help="UFF test: map test nodes to the nearest "
                       "model node within this distance")
    _add_solver_arguments(p_dia)
    return p_dia


def _identify_arguments(sub):
    """``cre-nlp identify RECORDS --out TEST.json`` and its options."""
    p_id = sub.add_parser("identify", help="identify modes from vibration records (UFF 58, CSV, .npy/.npz) "
                          "by SSI-cov (pyOMA2) and write a test file for update/diagnose")
    p_id.add_argument("records")
    p_id.add_argument("--sensors", metavar="SENSORS.json", help="which model node and DOF each channel measures "
                      "(default: the UFF 58 file's own nodes and directions)")
    p_id.add_argument("--model", metavar="MODEL.json", help="check the sensors against this model's nodes and "
                      "free DOFs")
    p_id.add_argument("--fs", type=float, metavar="HZ", help="sampling rate (when the file has no time axis)")
    p_id.add_argument("--n-modes", type=int, metavar="N", help="how many modes (default: every stable one)")
    p_id.add_argument("--band", type=float, nargs=2, metavar=("F1", "F2"), help="the modes' band, Hz "
                      "(default 0 to 0.9 x Nyquist)")
    p_id.add_argument("--block-rows", type=int, metavar="N", help="SSI block rows (default: lags over half a "
                      "period of the lowest spectral peak, 10..100)")
    p_id.add_argument("--max-order", type=int, metavar="N", help="highest model order (default 40, or "
                      "4 x N + 20)")
    p_id.add_argument("--segments", type=int, default=16, metavar="N", help="record segments for the stds "
                      "(default 16)")
    p_id.add_argument("--out", metavar="TEST.json", required=True, help="the test file to write")
    p_id.add_argument("--json", metavar="OUT", help="write the identification (JSON) here")
    p_id.add_argument("--report", metavar="DIR", help="write the report here: report.html (one page), "
                      "report.md, the stabilization diagram, auto-MAC and table")
    p_id.add_argument("--quiet", action="store_true", help="no progress lines")


def _plan_arguments(sub):
    """``cre-nlp plan MODEL.json --modes M --noise FREQ SHAPE`` and its options."""
    p = sub.add_parser("plan", help="before the test: what a sensor set can detect, its blind spots, and "
                       "where to put the sensors")
    p.add_argument("model", metavar="MODEL.json")
    p.add_argument("--modes", type=int, required=True, metavar="M", help="the target modes: the M lowest")
    p.add_argument("--noise", type=float, nargs=2, required=True, metavar=("FREQ", "SHAPE"),
                   help="the relative std the test will state: frequencies (e.g. 0.005) and shapes (0.03)")
    p.add_argument("--noise-model", choices=("channel", "multiplicative"), default="channel",
                   help="the shapes' noise: one std per mode and channel, SHAPE x the mode's largest value at "
                        "the sensors (channel, default), or SHAPE x each value (multiplicative)")
    p.add_argument("--sensors", metavar="SENSORS.json", help="the planned sensors: {\"sensors\": [{\"node\": "
                   "3, \"dof\": \"uy\"}, ...]}")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--candidates", metavar="CANDIDATES.json", help="where sensors may go (same format, key "
                   "\"candidates\" or \"sensors\")")
    g.add_argument("--candidate-dofs", nargs="+", metavar="DOF", help="sensors may go on these DOFs of every "
                   "node, e.g. ux uy")
    p.add_argument("--n-sensors", type=int, metavar="N", help="how many sensors to place (default: as many "
                   "as --sensors)")
    p.add_argument("--kinds", nargs="+", metavar="KIND", help="the hypothesis kinds (default all: element, "
                   "point_mass, support_spring, hinge_spring for a frame; element, point_mass, ground_spring "
                   "for FE matrices)")
    p.add_argument("--hypotheses", nargs="+", metavar="LABEL", help="the hypotheses the placement serves, "
                   "by label, e.g. \"point mass at node 11\" (default all)")
    p.add_argument("--level", type=float, default=0.01, metavar="P", help="the noise test's level "
                   "(default 0.01)")
    p.add_argument("--power", type=float, default=0.8, metavar="P", help="the chance of detection that "
                   "defines the smallest detectable change (default 0.8)")
    p.add_argument("--json", metavar="OUT", help="write the plan (JSON) here")
    p.add_argument("--report", metavar="DIR", help="write the report here: report.html, report.md, figures")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def _study_arguments(sub):
    """``cre-nlp study STUDY.py`` and its options (``cli.study``)."""
    p = sub.add_parser("study", help="run a study script (studies/*.py): a grid of runs, resumable, "
                       "on a local or remote Dask cluster")
    p.add_argument("study", help="study script defining study = Study(...)")
    p.add_argument("--out", metavar="DIR", help="results folder (default: study-results/NAME)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="send the runs to this Dask scheduler "
                   "(default: a local in-process Dask cluster)")
    p.add_argument("--executor", choices=("dask", "process", "thread", "serial"), default="dask",
                   help="how runs execute locally (process: a fresh process per run, exact per-run memory)")
    p.add_argument("--workers", type=int, default=1, help="runs at a time locally (default 1)")
    p.add_argument("--where", action="append", metavar="AXIS=V1,V2",
                   help="restrict an axis of the grid (repeatable; seed=0:5 for a range)")
    p.add_argument("--max-runs", type=int, default=None, help="stop after this many new runs")
    p.add_argument("--retry-errors", action="store_true", help="rerun the runs that ended in an error")
    p.add_argument("--quiet", action="store_true", help="no progress line")
