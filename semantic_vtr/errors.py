"""Domain exceptions. The core raises these; the nodes and the CLI translate them at the edge,
through :func:`printable`."""


class SemanticVtrError(Exception):
    """Base class of every error this package raises on purpose."""


class ConversionError(SemanticVtrError):
    """A ROS message could not be converted (bad encoding, size, step, fields...)."""


class SchemaError(SemanticVtrError):
    """A JSON document (detections, semantic map) does not follow its schema.

    The message names the offending field, e.g. ``detections[2].bbox.size_x``.
    """


class MapFormatError(SchemaError):
    """A teach-map file is malformed; the message names the field."""


class BagError(SemanticVtrError):
    """A bag is missing, truncated, corrupt, or lacks a requested topic or type."""


class ModelError(SemanticVtrError):
    """A detector model is missing, corrupt or has an unexpected input/output layout."""


class ConfigError(SemanticVtrError):
    """A configuration file or parameter is invalid."""


def printable(text: str, limit: int = 300) -> str:
    """An error's text for a log or terminal line: whitespace runs (newlines too) made one
    space, cut to ``limit`` characters (the length said), and what does not encode as UTF-8
    (lone surrogates from a message) escaped, so that printing it cannot fail."""
    flat = ' '.join(text.split())
    cut = flat if len(flat) <= limit else flat[:limit] + f'... ({len(flat)} chars)'
    return cut.encode('utf-8', 'backslashreplace').decode('utf-8')
