"""Build the EPS block FMUs into build/fmus/, and the master's compiled parts.

    python build.py [--out DIR] [--only BLOCK ...] [--backend python|native|all] [--no-validate]

The FMUs are built by fmus/builder.py (see there: the pythonfmu and the native C FMUs). With the native backend
the co-simulation master's stepping kernel (cosim/kernel.c) and its Model Exchange partition (cosim/me_kernel.c)
are compiled with the same compiler into cosim/build/, beside the master's own code (see docs/cosim.md, "The
compiled kernel"; installed, they are compiled on first use, cosim/compiled.py).
"""
import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))

from fmus import AUXILIARY, BLOCKS  # noqa: E402,F401  (the blocks built; tests read them here)
from fmus.builder import build  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "build" / "fmus"), help="output folder (default build/fmus)")
    ap.add_argument("--only", nargs="*", choices=sorted(BLOCKS), help="build only these blocks")
    ap.add_argument("--backend", choices=("python", "native", "all"), default="all",
                    help="which FMUs to build (default all)")
    ap.add_argument("--no-validate", action="store_true", help="skip fmpy validation of the results")
    args = ap.parse_args(argv)
    problems = build(args.out, args.only, args.backend, validate=not args.no_validate)
    if args.backend in ("native", "all"):
        from fmus.native import build_native
        from cosim import kernel, me_kernel
        for library in (kernel.KERNEL, me_kernel.ME):
            t0 = time.perf_counter()
            try:
                print(f"{library.build(build_native.compiler())}  ({time.perf_counter() - t0:.2f} s)  {library.what}")
            except RuntimeError as e:
                problems += 1
                print(f"error: {e}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (RuntimeError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
