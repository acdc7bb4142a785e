"""What the generated docs pages (tests/speed_page.py, tests/interop_page.py) share: the machine they ran on, a
Markdown table, the rows of a page's tables read back (for tests/test_pages.py)."""
import datetime
import importlib.metadata
import os
import platform
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("eps-cosim", "fmpy", "numpy", "scipy", "pythonfmu")


def version(package):
    """The installed version of `package`, or None."""
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def cpu_model():
    """The CPU's model name from /proc/cpuinfo ('unknown' elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load():
    """The 1-minute load average ('n/a' where the OS has none)."""
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except OSError:
        return "n/a"


def machine(packages=PACKAGES):
    """One Markdown paragraph: date, cores, CPU, OS, Python and package versions, the load average now."""
    stamp = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    pkgs = ", ".join(f"{p} {version(p) or 'not installed'}" for p in packages)
    return (f"Measured {stamp} on {os.cpu_count()} cores of {cpu_model()} ({platform.system()} {platform.release()}), "
            f"Python {platform.python_version()}, {pkgs}; load average {load()} at the start")


def command(argv, script):
    """The command line that wrote the page, as a user would type it in the repository."""
    return " ".join(["python", f"tests/{Path(script).name}", *argv])


def table(header, rows):
    """A Markdown table: header (names), rows (sequences of cells, str() each)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def sig1(x):
    """A fraction at one significant digit: 0, 3e-12, 0.2."""
    if x == 0:
        return "0"
    return f"{x:.0e}".replace("e-0", "e-").replace("e+00", "") if abs(x) < 0.01 else f"{x:.1g}"


def tables(text):
    """{section heading: [[cells of each row], ...]} of every table of a page (the heading above it)."""
    out, heading, rows = {}, None, None
    for line in text.splitlines():
        if line.startswith("#"):
            heading, rows = line.lstrip("#").strip(), None
        elif line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if rows is None:
                rows = out.setdefault(heading, [])
                rows.append(cells)           # the header row
            elif not re.fullmatch(r"-+", cells[0]):
                rows.append(cells)
        else:
            rows = None
    return out


def write(text, out):
    """Write the page to `out` (or print it when out is None)."""
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(text)
        print(f"-> {out}", file=sys.stderr)
    else:
        print(text, end="")


def main(doc, page, quick_help, argv=None):
    """The command line of a page generator: page(argv, quick) -> Markdown, written to --out or printed."""
    import argparse
    import sys
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("--out", help="the Markdown file to write (default: print it)")
    p.add_argument("--quick", action="store_true", help=quick_help)
    args = p.parse_args(argv)
    write(page(argv, args.quick), args.out)
    return 0
