"""The one error type that the CLI turns into a one-line message."""


class InputError(ValueError):
    """Bad user input: names the offending parameter."""

    def __init__(self, parameter: str, message: str):
        self.parameter = parameter
        super().__init__(f"{parameter}: {message}")


class SolveError(RuntimeError):
    """A numerical solve (closure, optimiser, simulation) did not succeed."""
