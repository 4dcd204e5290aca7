"""The README's pictures: ``rotopt compare``'s position error of every law and its error budget,
copied into ``docs/``.

Run: ``python experiments/docs_figures.py [--hours 24] [--dt-s 1] [--out docs]`` (about 3 min
on 2 cores at the defaults; the per-law results are cached under ``rotopt-out/docs``, so a
second run only redraws).
"""

import argparse
import shutil
from pathlib import Path

from rotopt import cli

FIGURES = ("position_error.png", "term_budget.png")


def main(argv=None) -> list[Path]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hours", default="24", help="horizon, h (default 24)")
    p.add_argument("--dt-s", default="1", help="integration step, s (default 1)")
    p.add_argument("--out", type=Path, default=Path("docs"), help="where the figures go (default docs)")
    p.add_argument("--work", type=Path, default=Path("rotopt-out/docs"), help="the compare run's folder")
    a = p.parse_args(argv)
    status = cli.main(["compare", "--hours", a.hours, "--dt-s", a.dt_s, "--out", str(a.work)])
    if status != 0:
        raise SystemExit(status)
    a.out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in FIGURES:
        written.append(Path(shutil.copyfile(a.work / name, a.out / name)))
    print("wrote " + ", ".join(map(str, written)))
    return written


if __name__ == "__main__":
    main()
