"""``workbench report``: the design-review PDF (the workbench's main job)."""

from __future__ import annotations

import argparse
import sys
import time

from workbench.ident.data.measurements import load_measurement
from workbench.commands.tools import add_force_arg, add_params_arg, check_output_file, load, staged, write_json
from workbench.status import StageStatus
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="write the design-review PDF (default reports/design-review.pdf)")
    add_params_arg(p)
    p.add_argument("--data", metavar="RUN", nargs="+", default=[],
                   help="measurement file(s) for the model-versus-measurement pages")
    p.add_argument("--columns", metavar="MAP", default=None,
                   help="column map for the --data files, e.g. t=time,alpha=Theta1.signals.values")
    p.add_argument("--out", metavar="PATH", default="reports/design-review.pdf", help="PDF to write")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="write sections, page count, figures and title-page numbers as JSON")
    p.add_argument("--seed", type=int, default=1, help="seed of every random step")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bars inside the stages (the stage lines stay)")
    add_force_arg(p)
    p.set_defaults(func=run)

    n = sub.add_parser("notebooks", help="execute the notebooks and render them to HTML under reports/")
    n.add_argument("--src", default="notebooks", help="folder of the notebooks (jupytext .py)")
    n.add_argument("--out", default="reports/notebooks", help="folder for the HTML files")
    n.add_argument("names", nargs="*", help="only these notebooks (file names)")
    add_force_arg(n)
    n.set_defaults(func=run_notebooks)


def run(args: argparse.Namespace) -> int:
    from workbench.report.build import build_report

    check_output_file(args.out, args, "--out")
    if args.json:
        check_output_file(args.json, args, "--json")
    prm = load(args)
    # every --data file is read and checked before the stages run: a bad file is an input
    # error (exit 2), not a failed stage found minutes later
    for path in args.data:
        load_measurement(path, columns=args.columns)
    t0 = time.perf_counter()

    def progress(stage: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {stage} ...", file=sys.stderr, flush=True)

    cmd = "workbench report" + (f" --params {args.params}" if args.params else "") + \
        (f" --data {' '.join(args.data)}" if args.data else "") + \
        (f" --columns {args.columns}" if args.columns else "") + f" --seed {args.seed}"
    res = build_report(prm, out=args.out, data=args.data, seed=args.seed, progress=progress,
                       argv_hint=cmd, columns=args.columns, bars=not args.no_progress)
    failed = [s.title for s in res.sections if s.status == StageStatus.FAILED]
    print(f"wrote {res.pdf} ({res.pages} pages, {res.runtime_s:.1f} s)")
    if failed:
        print(f"stages that failed (reported on the title page): {', '.join(failed)}")
    if args.json:
        print(f"wrote {write_json(args.json, res.to_dict())}")
    return 1 if failed else 0


def run_notebooks(args: argparse.Namespace) -> int:
    from workbench.report.notebooks import render_notebooks

    with staged(Path(args.out), args) as st:
        written = [st.final(f) for f in render_notebooks(args.src, st.path, args.names or None)]
    for f in written:
        print(f"wrote {f}")
    return 0
