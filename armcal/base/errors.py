"""The base of every error that is the user's to fix (a bad file, value or argument).

The CLI reports these in one line with exit status 2; the GUI shows them in a dialog.
Messages say what was wrong, with which value, and what to do.
"""


class InputError(ValueError):
    """Bad input from the user: a file, a field, a value or an argument."""
