"""Error types shared by every layer."""


class InputError(ValueError):
    """Bad input: message names the field, the value and the allowed range."""
