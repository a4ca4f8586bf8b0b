"""The error types that the CLI turns into a one-line message and an exit status."""


class InputError(ValueError):
    """Bad user input: names the offending parameter (CLI exit 2)."""

    def __init__(self, parameter: str, message: str):
        self.parameter = parameter
        super().__init__(f"{parameter}: {message}")


class SolveError(RuntimeError):
    """A numerical solve (closure, optimiser, simulation) did not succeed (CLI exit 3)."""


class OutputError(Exception):
    """A result could not be written (disk full, a file-size limit, a directory made unwritable during the run): names
    the output option; nothing half-written is left behind (CLI exit 4)."""

    def __init__(self, parameter: str, message: str):
        self.parameter = parameter
        super().__init__(f"{parameter}: {message}")

