"""Error types that the command line turns into one-line messages."""


def one_line(text) -> str:
    """``text`` on one line (an exception's message, a worker's failure): every run of whitespace one space."""
    return " ".join(str(text).split())


class CrossvalError(Exception):
    """A user-facing error: bad input or an unusable setting. The CLI prints it and exits 2."""


class ScenarioError(CrossvalError):
    """A scenario file or override is malformed, incomplete or unphysical."""


class ScenarioErrors(ScenarioError):
    """Several problems of one scenario file, found in one pass: the CLI prints one line for each."""

    def __init__(self, problems):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


class SettingsError(CrossvalError):
    """An engine setting is unknown, of the wrong type or unstable."""


class UnsupportedScenario(SettingsError):
    """The scenario has a feature this engine does not model (e.g. a viscous cushion in MuJoCo's polynomial
    spring): reported as "not supported", which is neither a failure nor a verdict."""


class EngineFailure(Exception):
    """An engine ran but failed (diverged, solver did not converge, produced NaN)."""
