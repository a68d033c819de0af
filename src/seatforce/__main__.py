import sys

try:
    from .cli.main import entry
except KeyboardInterrupt:   # Ctrl-C during start-up
    print("seatforce: interrupted", file=sys.stderr)
    sys.exit(130)
entry()
