"""The one error type of bad input to the model, the laws and the nodes' parameters."""


class ParameterError(ValueError):
    """A parameter value that makes the model meaningless (one line, names the parameter)."""
