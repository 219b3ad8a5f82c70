"""Domain exceptions. The core raises these; the nodes and the CLI translate them at the edge."""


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
