"""The ``semantic-vtr`` command line."""
