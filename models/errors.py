"""Error types shared by every layer."""


class InputError(ValueError):
    """Bad input: message names the field, the value and the allowed range."""


class Reentry(ArithmeticError):
    """The propagated orbit fell below ``models.mean_elements.REENTRY_ALTITUDE_M``: not a result, a status (the plan
    path books ArithmeticError as a ``numerical`` plan with this message)."""
