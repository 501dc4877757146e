"""The two kinds of failure a user can meet, mapped to exit codes by the CLI."""
from __future__ import annotations


class ScenarioError(ValueError):
    """Bad input: names the file, the key and what was expected (exit code 2)."""

    def __init__(self, file: str, key: str, expected: str, got: object = None):
        self.file, self.key, self.expected, self.got = file, key, expected, got
        msg = f"{file}: {key}: expected {expected}"
        if got is not None:
            msg += f", got {got!r}"
        super().__init__(msg)


class ModelError(ValueError):
    """A model that violates the paper's Properties 1-3 (exit code 2 from the CLI)."""


class ComputationError(RuntimeError):
    """A failed computation (integrator, NLP): a readable reason (exit code 1).

    ``partial`` carries whatever was computed before the failure.
    """

    def __init__(self, reason: str, partial: object = None):
        self.reason, self.partial = reason, partial
        super().__init__(reason)
