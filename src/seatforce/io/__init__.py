"""Trial files: reading, validation, outputs (FORMATS.md).

Every malformed input raises :class:`TrialError` with one line naming the file,
the row or key and the problem; the command line turns it into exit status 2.
"""
from .errors import TrialError
from .config import TrialConfig, load_config, parse_config
from .csvfiles import read_table, Table, write_table
from .trial import Trial, load_trial

__all__ = ["TrialError", "TrialConfig", "load_config", "parse_config", "read_table", "Table",
           "write_table", "Trial", "load_trial"]
