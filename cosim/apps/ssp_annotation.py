"""What SSP 1.0 cannot say about a run, in an annotation of ours (type ANNOTATION, namespace NS['cosim']) on the
DefaultExperiment: the algorithm, run.step, output interval, abort bound, input derivatives, initialization,
iterated loops and step control, the recorded variables, and per component its order, its own step, its
exchange and its sampling parameter. write_annotation makes it at export (cosim.apps.ssp_export);
read_annotation applies it at import (cosim.apps.ssp_import). Also the SSP namespaces and names both share."""
from xml.etree.ElementTree import Element, SubElement, register_namespace

from lxml import etree

from ..errors import ScenarioError

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "cosim": "urn:eps-cosim:ssp-master:1",
      "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"}
for _prefix, _uri in NS.items():
    register_namespace(_prefix, _uri)
ANNOTATION = "org.eps-cosim.master"     # ssc:Annotation type of the master settings (reverse domain notation)
SSP_TYPE = {"float": "Real", "int": "Integer", "bool": "Boolean", "string": "String", "enum": "Enumeration"}


def qualified(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def number(x):
    """A float as SSP files carry it: its exact repr."""
    return repr(float(x))


def parse_number(text, key):
    """The float an SSP attribute gives; ScenarioError naming `key` when it is not a number."""
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ScenarioError(key, f"'{text}' is not a number") from None


def tag_of(element):
    """prefix:localname of an lxml element (the namespace URI itself when it is not one of NS)."""
    qname = etree.QName(element)
    prefix = next((p for p, uri in NS.items() if uri == qname.namespace), qname.namespace)
    return f"{prefix}:{qname.localname}"


def label_of(element):
    """An element as messages name it: its tag and its name attribute."""
    name = element.get("name")
    return tag_of(element) + (f" '{name}'" if name else "")


def write_annotation(plan, source):
    """The ssd:Annotations element carrying the master settings (see the module); source: the signal source's
    element name, or None."""
    run = plan.scenario.data.get("run", {})
    attrs = {"algorithm": plan.algorithm, "step": number(plan.run_step),
             "outputInterval": number(run.get("output_interval", plan.run_step))}
    if plan.abort_above is not None:
        attrs["abortAbove"] = number(plan.abort_above)
    if plan.input_derivative_order:
        attrs["inputDerivatives"] = str(plan.input_derivative_order)
    for key, name in (("init_iterations", "initIterations"), ("init_tolerance", "initTolerance")):
        if key in run:
            attrs[name] = repr(run[key])
    annotations = Element(qualified("ssd", "Annotations"))
    master = SubElement(SubElement(annotations, qualified("ssc", "Annotation"), {"type": ANNOTATION}),
                        qualified("cosim", "Master"), attrs)
    order = [n for n in plan.order if n in plan.components] + ([source] if source else [])
    for i, name in enumerate(order):
        entry = {"name": name, "order": str(i)}
        comp = plan.components.get(name)
        if comp is not None:
            if comp.step is not None or plan.schedule is not None:
                entry["step"] = number(plan.step * (plan.schedule.spans[name] if plan.schedule else 1))
            if comp.exchange:
                entry["exchange"] = comp.exchange
            if name in plan.sampling:
                entry["samplingParameter"] = plan.sampling[name]
        elif plan.schedule is not None:   # the signal source: every tick, as the scenario's signals
            entry["step"] = number(plan.step)
        SubElement(master, qualified("cosim", "Component"), entry)
    for key, name, fields in (("iterate_loops", "IterateLoops", (("tolerance", "tolerance"),
                                                                  ("max_iterations", "maxIterations"),
                                                                  ("scheme", "scheme"))),
                              ("step_control", "StepControl", (("tolerance", "tolerance"), ("min_step", "minStep"),
                                                               ("max_step", "maxStep")))):
        if key in run:
            SubElement(master, qualified("cosim", name), {attr: (str(run[key][k]) if isinstance(run[key][k], str)
                                                          else repr(run[key][k]))
                                                   for k, attr in fields if k in run[key]})
    outputs = SubElement(master, qualified("cosim", "Outputs"))
    for _, c, v in plan.outputs:
        SubElement(outputs, qualified("cosim", "Output"), {"name": f"{c}.{v}"})
    return annotations



MASTER_RUN = {"algorithm": ("algorithm", ("jacobi", "gauss_seidel")), "step": ("step", float), "outputInterval": ("output_interval", float),
              "abortAbove": ("abort_above", float), "inputDerivatives": ("input_derivatives", int),
              "initIterations": ("init_iterations", int), "initTolerance": ("init_tolerance", float)}
MASTER_PARTS = {"IterateLoops": ("iterate_loops", {"tolerance": ("tolerance", float),
                                                    "maxIterations": ("max_iterations", int),
                                                    "scheme": ("scheme", ("auto", "communication_point",
                                                                          "rollback"))}),
                "StepControl": ("step_control", {"tolerance": ("tolerance", float), "minStep": ("min_step", float),
                                                 "maxStep": ("max_step", float)})}
MASTER_COMPONENT = {"step": ("step", float), "exchange": ("exchange", ("sampled",)),
                    "samplingParameter": ("sampling_parameter", str)}


def _attributes(element, table, where, warnings):
    """{scenario key: typed value} of the attributes of `element` named in `table` {attribute: (key, type)};
    an unknown attribute is a warning."""
    out = {}
    for attribute, text in element.attrib.items():
        if attribute not in table:
            if attribute != "name" and attribute != "order":
                warnings.append(f"{where}: attribute '{attribute}' is not supported by the importer and was ignored")
            continue
        key, kind = table[attribute]
        if isinstance(kind, tuple):
            if text not in kind:
                raise ScenarioError(f"{where}.{attribute}", f"'{text}' is not one of {', '.join(kind)}")
            out[key] = text
        elif kind is str:
            out[key] = text
        elif kind is int:
            try:
                out[key] = int(text)
            except ValueError:
                raise ScenarioError(f"{where}.{attribute}", f"'{text}' is not an integer") from None
        else:
            out[key] = parse_number(text, f"{where}.{attribute}")
    return out


def read_annotation(annotation, run, infos, warnings):
    """Apply our annotation (cosim.apps.ssp_export) to `run`; returns {component: extra scenario keys}. Its values are
    checked like a scenario's (the schema, then the plan); what it has but the importer does not know is a
    warning."""
    where = f"Annotation '{ANNOTATION}'"
    content = [c for c in annotation if isinstance(c.tag, str)]
    if len(content) != 1 or tag_of(content[0]) != "cosim:Master":
        raise ScenarioError(where, f"expected one cosim:Master element ({NS['cosim']})")
    master = content[0]
    run.update(_attributes(master, MASTER_RUN, f"{where} Master", warnings))
    extras, order = {}, {}
    for child in master:
        if not isinstance(child.tag, str):
            continue
        tag = tag_of(child)
        if tag == "cosim:Component":
            name = child.get("name")
            key = f"{where} Component '{name}'"
            if name not in infos:
                raise ScenarioError(key, f"'{name}' is not a component of the system")
            extras[name] = _attributes(child, MASTER_COMPONENT, key, warnings)
            if child.get("order") is not None:
                try:
                    order[name] = int(child.get("order"))
                except ValueError:
                    raise ScenarioError(f"{key}.order", f"'{child.get('order')}' is not an integer") from None
        elif tag.startswith("cosim:") and tag[6:] in MASTER_PARTS:
            key, table = MASTER_PARTS[tag[6:]]
            run[key] = _attributes(child, table, f"{where} {tag[6:]}", warnings)
        elif tag == "cosim:Outputs":
            run["outputs"] = [o.get("name") or "" for o in child if isinstance(o.tag, str) and tag_of(o) == "cosim:Output"]
        else:
            warnings.append(f"{where}: {label_of(child)} is not supported by the importer and was ignored")
    if order:
        if sorted(order.values()) != list(range(len(order))):
            raise ScenarioError(f"{where} Component.order", f"the orders {sorted(order.values())} are not 0 .. "
                                                            f"{len(order) - 1}, each once")
        run["order"] = sorted(order, key=order.get)
    return {name: extra for name, extra in extras.items() if extra}
