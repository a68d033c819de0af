"""The one error type for a user's malformed input."""


class TrialError(Exception):
    """A malformed or inconsistent input: the message is one line naming the
    file, the row or key, and what is wrong."""

    def __init__(self, where: str, problem: str):
        self.where = str(where)
        self.problem = problem
        super().__init__(f"{where}: {problem}")
