"""The ``seatforce`` command line."""
