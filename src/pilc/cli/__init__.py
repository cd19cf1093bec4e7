"""The ``pilc`` command line: one module per command family, shared argument types in ``pilc.cli._args``."""
