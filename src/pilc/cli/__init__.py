"""The ``pilc`` command line: one module per command family, shared argument types in :mod:`pilc.cli._args`."""
