"""The command line's block commands: check-block, certify, build, fmus, examples and blocks (cosim.apps.cli)."""
import os
from pathlib import Path

from ..errors import ScenarioError
from .cli_common import add_reliability_options


def _add_check_block(p):
    p.add_argument("block", help="block name with a contract in the block registry's contracts folder")
    p.add_argument("fmu")
    p.add_argument("--ports", help="port map: YAML/JSON file or inline contract=fmu_var,...")
    p.add_argument("--profile", help="judge the verdict on this profile of the contract only")


def _check_block(args):
    from ..blocks import check_block, format_check, parse_port_map
    check = check_block(args.block, args.fmu, parse_port_map(args.ports), args.profile)
    print(format_check(args.block, args.fmu, check))
    return 0 if check.verdict == "drop-in" else 1


# certify ---------------------------------------------------------------------------------------------------------
def _add_certify(p):
    p.add_argument("block", help="block name with a contract and certification cases")
    p.add_argument("fmu")
    p.add_argument("--ports", help="port map: YAML/JSON file or inline contract=fmu_var,...")
    p.add_argument("--design", action="append", metavar="NAME",
                   help="a design the FMU implements as configured: run its equivalence case (repeatable)")
    p.add_argument("--set", action="append", metavar="PARAMETER=VALUE",
                   help="an FMU parameter for every case (contract units for ports; value parsed as YAML)")
    p.add_argument("--out", help="write the certificate here: certificate.json and junit.xml")
    add_reliability_options(p, "each certification case")


def _certify(args):
    from ..blocks import parse_port_map
    from .certify import certify, format_certify, write_certificate
    from ..scenario import parse_override
    parameters = dict(parse_override(item) for item in args.set or [])
    runner = isolated_runner(args.timeout) if args.timeout is not None or args.isolate else None
    cert = certify(args.block, args.fmu, parse_port_map(args.ports), args.design, parameters, runner=runner)
    print(format_certify(cert))
    if args.out:
        for path in write_certificate(cert, args.out):
            print(f"-> {path}")
    return 0 if cert.passed else 1


def isolated_runner(timeout=None):
    """certify's runner for --timeout/--isolate: each case in a child process of its own
    (cosim.isolation.call_out_of_process); a case whose FMU crashes, or that takes longer than `timeout` seconds,
    fails with the reason and the other cases run."""
    from .certify import CaseResult, run_case
    from ..isolation import ChildLost, call_out_of_process

    def run(case, *args):
        try:
            return call_out_of_process(run_case, case, *args, timeout=timeout)
        except ChildLost as lost:
            return CaseResult(case.name, case.kind, False, problem=f"the case's {lost.detail.removeprefix('its ')}",
                              design=case.design, profile=case.profile)
    return run


# build, fmus, examples --------------------------------------------------------------------------------------------
def _add_build(p):
    p.add_argument("--kernel-only", action="store_true", help="compile the stepping kernel only")


def _build(args):
    """Compile the stepping kernel, and build every registry's FMUs that has a build callable, again."""
    import shutil
    from .. import kernel
    from .. import registry as registries
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise ScenarioError("build", "no C compiler: set $CC or install cc/gcc")
    from .. import me_kernel
    for library in (kernel.KERNEL, me_kernel.ME):
        print(f"{library.build(compiler, library.path().parent)}  {library.what}")
    if args.kernel_only:
        return 0
    found = registries.registry()
    problems = 0
    for part in (found.parts if found else []):
        if part.build:
            print(f"building the FMUs of {part.source} into {part.fmu_dir}")
            problems += registries.build(part, say=print)
    return 1 if problems else 0


def _add_fmus(p):
    p.add_argument("out", help="folder to copy the built FMUs and their contracts into")


def _fmus(args):
    """Copy every registry's built FMUs (built first where they are missing) and contracts into OUT."""
    import shutil
    from .. import registry as registries
    from ..blocks import load_contracts, owner
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ScenarioError("out", f"{out} exists and is not a folder")
    found = registries.required("fmus")
    copied = 0
    for block in sorted(load_contracts()):
        part = owner(block, "fmus")
        for backend, spec in part.backends.items():
            for version in spec.fmi_versions:
                path = part.built_path(block, backend, version)
                registries.ensure_built(part, path, "fmus", block)
                target = out / Path(path).relative_to(part.fmu_dir)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, target)
                print(target)
                copied += 1
    (out / "contracts").mkdir(parents=True, exist_ok=True)
    for part in found.parts:
        for contract_file in sorted(Path(part.contracts_dir).glob("*.yaml")):
            shutil.copy2(contract_file, out / "contracts" / contract_file.name)
    print(f"{copied} FMUs and their contracts -> {out}")
    return 0


def _add_examples(p):
    p.add_argument("out", help="folder to copy the shipped scenarios and their data files into")


def _examples(args):
    import shutil
    from .. import registry as registries
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ScenarioError("out", f"{out} is not an empty folder")
    found = registries.required("examples")
    folders = [p.scenarios_dir for p in found.parts if p.scenarios_dir]
    if not folders:
        raise ScenarioError("examples", f"{found.source} ships no scenarios")
    out.mkdir(parents=True, exist_ok=True)
    count = 0
    for folder in folders:
        for f in sorted(Path(folder).iterdir()):
            if f.is_file() and f.suffix in (".yaml", ".csv"):
                shutil.copy2(f, out / f.name)
                count += f.suffix == ".yaml"
    print(f"{count} scenarios and their data files -> {out}")
    return 0


# blocks ----------------------------------------------------------------------------------------------------------
def _add_blocks(p):
    p.add_argument("--out", help="write the catalog to this file (default: print it)")


def _blocks(args):
    from .catalog import catalog
    text = catalog()
    if args.out:
        Path(args.out).write_text(text)
        print(f"-> {args.out}")
    else:
        print(text, end="")
    return 0


# bench -----------------------------------------------------------------------------------------------------------


# name -> (help, add_arguments(parser), handler(args) -> exit code); cosim.apps.cli merges the tables
COMMANDS = {
    "check-block": ("check that an FMU is a drop-in for a block contract", _add_check_block, _check_block),
    "build": ("compile the stepping kernel and build the registered blocks' FMUs (again)", _add_build, _build),
    "fmus": ("copy the built FMUs and their contracts into a folder, for other tools", _add_fmus, _fmus),
    "examples": ("copy the shipped scenarios and their data files into a folder, to edit", _add_examples,
                 _examples),
    "blocks": ("the block catalog: every block's ports, profiles and design hook, as Markdown", _add_blocks,
               _blocks),
    "certify": ("run a block's certification cases on an FMU: equivalence and acceptance, by profile",
                _add_certify, _certify),
}
