"""The ``biped-pin`` command line."""
