"""Exit statuses of every command (docs/reference/cli.md), and the error that makes one of bad input;
in a module of their own so the workflows outside the CLI speak the CLI's statuses."""

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad input found before anything ran: one line, exit 2, no traceback."""
