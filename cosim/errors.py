"""The one exception type for user errors, and key-path formatting."""


class ScenarioError(Exception):
    """A user error in a scenario, an FMU choice or a command line.

    `key` is the key path into the scenario (e.g. ``connections[3].to``) or None; str() gives
    ``"<key>: <message>"`` on one line.
    """

    def __init__(self, key, message):
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}" if key else message)


def key_path(parts):
    """Format a sequence of keys and list indices as a key path: ('connections', 3, 'to') -> connections[3].to."""
    text = ""
    for part in parts:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += f".{part}" if text else str(part)
    return text


def close_names(name, candidates, hint="did you mean"):
    """A short ' (did you mean 'x'?)' suffix naming the candidates closest to `name`, or ''."""
    import difflib
    close = difflib.get_close_matches(name, list(candidates), n=3, cutoff=0.5)
    if not close:
        return ""
    return f" ({hint} " + " or ".join(f"'{c}'" for c in close) + "?)"
