"""What a block contract says about coupling: port names, direct feedthrough and units at the FMU boundary.

A contract output lists `depends_on`, the contract inputs it may depend on directly. A contract input may
name `source`, the block port that drives it in the system the contracts describe; those links name the loop
that a forbidden feedthrough would close. Everything here works on contract dicts and FmuInfo objects, so
cosim.plan (scenarios) and cosim.blocks (check-block, certify) share one set of rules.
"""

from . import graph
from .errors import ScenarioError, close_names
from .fmu import type_family
from .units import UnitMismatch, conversion


def ports(contract):
    """{port name: (direction 'input'/'output'/'parameter', port dict)} of a contract."""
    out = {}
    for direction in ("inputs", "outputs", "parameters"):
        out.update({p["name"]: (direction[:-1], p) for p in contract.get(direction) or []})
    return out


def check_port_map(port_map, contract, key):
    """Every key of a port map must be a contract port; else a ScenarioError naming it and the close ports."""
    known = ports(contract)
    for name in port_map:
        if name not in known:
            hint = close_names(name, known) or f" (ports: {', '.join(known)})"
            raise ScenarioError(f"{key}.{name}", f"'{name}' is not a port of block {contract['block']}{hint}")


def allowed(contract):
    """{output port: set of input ports it may depend on directly} from the contract's depends_on."""
    return {p["name"]: set(p.get("depends_on") or ()) for p in contract.get("outputs", [])}


def feedthrough(info, contract=None, port_map=None, stated=None):
    """(feedthrough, undeclared, forbidden) of one FMU under an optional contract.

    feedthrough: {FMU output: set of FMU inputs it depends on directly}. `stated` ({FMU output: FMU inputs},
    a scenario's own statement) wins; then the FMU's declared dependencies; an output that declares none takes
    the contract's depends_on when it is a contract port, else depends on every input (FMI's default).
    undeclared: contract output ports coupled with the contract's feedthrough because the FMU said nothing.
    forbidden: [(output port, input port)] declared by the FMU but not allowed by the contract (inputs that
    are not contract ports are the FMU's own business).
    """
    port_map = port_map or {}
    to_port = {port_map.get(p, p): p for p in ports(contract)} if contract else {}
    rules = allowed(contract) if contract else {}
    contract_inputs = {p["name"] for p in contract.get("inputs", [])} if contract else set()
    stated = stated or {}
    inputs = set(info.inputs)
    result, undeclared, forbidden = {}, [], []
    for y in info.outputs:
        port = to_port.get(y)
        declared = info.declared_dependencies(y)
        if y in stated:
            result[y] = set(stated[y])
        elif declared is not None:
            result[y] = declared & inputs
            if port in rules:  # only contract inputs can close the loops the contract rules out
                forbidden += [(port, to_port[u]) for u in sorted(result[y])
                              if to_port.get(u) in contract_inputs and to_port[u] not in rules[port]]
        elif port in rules:
            result[y] = {port_map.get(u, u) for u in rules[port]} & inputs
            undeclared.append(port)
        else:
            result[y] = set(inputs)
    return result, undeclared, forbidden


def describe_allowed(contract, outputs):
    """'y1 <- u1, u2; y2 <- none' (the direct feedthrough each contract output may have) for the given output ports."""
    rules = allowed(contract)
    return "; ".join(f"{y} <- {', '.join(sorted(rules[y])) or 'none'}" for y in outputs)


def boundary(info, contract, port_map=None):
    """({FMU variable: (scale, offset)}, [(port, contract unit)] without an FMU unit) for a contract's ports.

    value in the contract unit = scale * value in the FMU unit + offset. Raises UnitMismatch (with the
    port named in the text) for incompatible or unknown units.
    """
    port_map = port_map or {}
    conversions, missing = {}, []
    for name, (_, port) in ports(contract).items():
        var = port_map.get(name, name)
        if var not in info.variables or type_family(info.variables[var].type) != "float":
            continue
        unit, wanted = info.unit(var), port.get("unit")
        if not wanted:
            continue
        if not unit:
            missing.append((name, wanted))
            continue
        try:
            scale, offset = conversion(unit, wanted, info.units, None)
        except UnitMismatch as e:
            error = UnitMismatch(f"port '{name}' of block {contract['block']} has unit [{wanted}] but FMU "
                                 f"variable '{var}' has [{unit}] ({e})")
            error.port = name
            raise error from None
        if (scale, offset) != (1.0, 0.0):
            conversions[var] = (scale, offset)
    return conversions, missing


def signal_edges(connections, blocks):
    """{node: [nodes]} of signal flow: each connection, and every input to every output inside a block.

    connections: [(source node, target node)]; blocks: {block: (inputs, outputs)}; nodes are 'block.port'.
    The inner edges include paths through the state: a loop found here is a feedback loop, and it is an
    algebraic one only when every block on it feeds through directly.
    """
    edges = {}
    for a, b in connections:
        edges.setdefault(a, []).append(b)
    for block, (inputs, outputs) in blocks.items():
        for u in inputs:
            edges.setdefault(f"{block}.{u}", []).extend(f"{block}.{y}" for y in outputs)
    return edges


def reference_loop(contracts, block, output, input_):
    """The loop input -> output -> ... -> input in the system the contracts' `source` links describe."""
    connections = [(p["source"], f"{name}.{p['name']}") for name, c in contracts.items()
                   for p in c.get("inputs", []) if p.get("source")]
    blocks = {name: ([p["name"] for p in c.get("inputs", [])], [p["name"] for p in c.get("outputs", [])])
              for name, c in contracts.items()}
    edges = signal_edges(connections, blocks)
    path = graph.path(edges, f"{block}.{output}", f"{block}.{input_}")
    return [f"{block}.{input_}"] + path if path else None
