"""Connection-graph analysis: algebraic loops and the Gauss-Seidel order.

Inputs are plain data:
  components   list of component names in scenario order
  connections  list of (from_component, output, to_component, input)
  feedthrough  {component: {output: set of inputs it depends on directly}}
"""
import heapq
from collections import deque


def variable_edges(connections, feedthrough):
    """Edges of the variable graph: output -> input (connections) and input -> output (direct feedthrough)."""
    edges = {}
    sources = {(a, y) for a, y, _, _ in connections}
    for a, y, b, u in connections:
        edges.setdefault(f"{a}.{y}", []).append(f"{b}.{u}")
        for z, deps in feedthrough.get(b, {}).items():
            if u in deps and (b, z) in sources:
                edges.setdefault(f"{b}.{u}", [])
                if f"{b}.{z}" not in edges[f"{b}.{u}"]:
                    edges[f"{b}.{u}"].append(f"{b}.{z}")
    return edges


def path(edges, start, goal):
    """Shortest node path start -> ... -> goal along `edges` ({node: [next nodes]}), or None."""
    previous = {start: None}
    queue = deque([start])
    while queue:
        node = queue.popleft()
        if node == goal:
            path = []
            while node is not None:
                path.append(node)
                node = previous[node]
            return path[::-1]
        for nxt in edges.get(node, ()):
            if nxt not in previous:
                previous[nxt] = node
                queue.append(nxt)
    return None


def algebraic_loop(connections, feedthrough):
    """The first direct-feedthrough loop as a list of variable names starting at an output
    (['a.y', 'b.u', 'b.y', 'a.u'] means a.y feeds b.u, b.u feeds b.y, b.y feeds a.u, a.u feeds a.y),
    or None if there is none."""
    edges = variable_edges(connections, feedthrough)
    state = {}  # node -> 1 on the stack, 2 done
    stack = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in edges.get(node, ()):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for a, y, _, _ in connections:
        start = f"{a}.{y}"
        if start not in state:
            loop = visit(start)
            if loop:
                outputs = {f"{c}.{v}" for c, v, _, _ in connections}
                first = min((i for i, n in enumerate(loop) if n in outputs), default=0)
                return loop[first:] + loop[:first]
    return None


def format_loop(loop):
    """'a.y -> b.u -> b.y -> a.u'."""
    return " -> ".join(loop)


def strongly_connected(components, connections):
    """Strongly connected components of the component graph, in topological order of the condensation
    (ties broken by scenario order); each a list in scenario order."""
    index = {c: i for i, c in enumerate(components)}
    succ = {c: [] for c in components}
    for a, _, b, _ in connections:
        if b not in succ[a]:
            succ[a].append(b)
    # Tarjan
    counter = [0]
    low, num, on_stack, stack, sccs = {}, {}, set(), [], []

    def strong(v):
        num[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in num:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], num[w])
        if low[v] == num[v]:
            scc = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                scc.append(w)
                if w == v:
                    break
            sccs.append(sorted(scc, key=index.get))

    for c in components:
        if c not in num:
            strong(c)
    # topological order of the condensation, smallest scenario index first among the ready ones
    which = {c: i for i, scc in enumerate(sccs) for c in scc}
    preds = {i: set() for i in range(len(sccs))}
    for a, _, b, _ in connections:
        if which[a] != which[b]:
            preds[which[b]].add(which[a])
    order = _kahn(list(range(len(sccs))), preds, lambda i: index[sccs[i][0]], min)  # acyclic: min never used
    return [sccs[i] for i in order]


def _kahn(nodes, preds, priority, break_cycle):
    """Topological order of `nodes` given {node: set of predecessors}; when stuck, break_cycle(remaining)
    names the node to take next."""
    preds = {n: set(preds.get(n, ())) & set(nodes) for n in nodes}
    order = []
    ready = [(priority(n), n) for n in nodes if not preds[n]]
    heapq.heapify(ready)
    remaining = set(nodes)
    while remaining:
        if not ready:
            n = break_cycle(remaining)
            heapq.heappush(ready, (priority(n), n))
        _, n = heapq.heappop(ready)
        if n not in remaining:
            continue
        remaining.discard(n)
        order.append(n)
        for m in remaining:
            if n in preds[m]:
                preds[m].discard(n)
                if not preds[m]:
                    heapq.heappush(ready, (priority(m), m))
    return order


def gauss_seidel_order(components, connections, feedthrough):
    """Order in which Gauss-Seidel steps the components.

    Strongly connected components go in topological order. Inside one, a component whose in-loop inputs have
    no direct feedthrough to its in-loop outputs acts as a delay and goes first (the delay feeding the most
    other components of the loop first: most of them then see fresh values); the rest follow in topological
    order of the direct-feedthrough edges (a -> b when a drives an input of b that feeds an in-loop output of b).
    Remaining ties keep scenario order.
    """
    index = {c: i for i, c in enumerate(components)}
    order = []
    for scc in strongly_connected(components, connections):
        members = set(scc)
        inside = [(a, y, b, u) for a, y, b, u in connections if a in members and b in members]
        loop_outputs = {(a, y) for a, y, _, _ in inside}
        preds = {c: set() for c in scc}
        for a, _, b, u in inside:
            feeds = any(u in deps and (b, z) in loop_outputs for z, deps in feedthrough.get(b, {}).items())
            if feeds and a != b:
                preds[b].add(a)

        consumers = {c: len({b for a, _, b, _ in inside if a == c and b != c}) for c in scc}
        delays = {c for c in scc if not preds[c]}

        def priority(c, delays=delays, consumers=consumers):
            return (0, -consumers[c], index[c]) if c in delays else (1, 0, index[c])

        def fewest_preds(remaining, preds=preds):
            return min(remaining, key=lambda c: (len(preds[c] & remaining), index[c]))

        order += _kahn(scc, preds, priority, fewest_preds)
    return order
