"""The names experiment files, cases and the command line look up, and how a package adds to them.

pilc's core never imports a case study. What a study contributes by name - a
case ``pilc serve-plant`` runs, a ``kind`` of an experiment file's
``[reference]`` table, a stored robust design - is looked up here, in one of
four tables:

* :data:`cases`: ``name -> build(seed) -> (experiment, main_law_label)``, the
  cases :func:`pilc.machine.cases.load_case` (``pilc serve-plant``,
  ``pilc machine run``) takes by name;
* :data:`signal_kinds`: ``kind -> generator(dt, **parameters) -> array``, the
  ``kind`` of a ``[reference]`` or ``[disturbance.*]`` table
  (:mod:`pilc.harness.files`); a generator with a ``seed`` parameter is drawn
  from each run's seed when it is a disturbance;
* :data:`law_kinds`: ``kind -> build(experiment, **parameters) -> ILCLaw``,
  the kinds of :class:`pilc.LawSpec` and of an experiment file's ``[laws.*]``
  tables (:func:`pilc.harness.experiment.build_law`);
* :data:`robust_designs`: ``name -> load() -> RobustDesign or TuneRecord``,
  the stored designs the ``"robust"`` law kind takes by name
  (``design = "robot"``).

The plug-in point
-----------------
A package adds names by calling ``register`` on these tables when its module is
imported, and declares that module with :func:`add_provider`. A lookup that
misses (and every listing of the names) first imports the declared providers
that are not imported yet, once, in the order they were declared. The package
root declares :mod:`pilc.studies`, so ``pilc.load_experiment("robot.toml")``
with ``kind = "pick_and_place"`` imports the studies the first time the name
is needed, and ``import pilc`` alone does not. A lookup that still misses
raises :class:`~pilc.errors.PilcValueError` naming the known names and this
rule.

Examples
--------
>>> from pilc.harness import registry
>>> "chemical" in registry.cases          # imports the declared providers if needed
True
>>> list(registry.robust_designs)
['chemical', 'robot', 'robot-tuned']
"""

import importlib

from pilc.errors import PilcTypeError, PilcValueError

__all__ = ["Registry", "add_provider", "providers", "load_providers", "cases", "signal_kinds", "law_kinds",
           "robust_designs"]

_providers = []
_imported = set()


def add_provider(module):
    """Declare ``module`` (a dotted name) as one that registers names when imported.

    Nothing is imported now; the first lookup that misses imports it. Declaring
    the same module twice has no effect.

    Parameters
    ----------
    module : str
        e.g. ``"pilc.studies"``.
    """
    if not isinstance(module, str) or not module or module.startswith("."):
        raise PilcTypeError(f"module must be an absolute dotted module name, got {module!r}")
    if module not in _providers:
        _providers.append(module)


def providers():
    """The declared provider modules, in declaration order (a tuple of str)."""
    return tuple(_providers)


def load_providers():
    """Import every declared provider not imported yet (each at most once per process).

    A provider that fails to import raises its error here and is tried again
    on the next lookup. A lookup made while a provider is being imported does
    not import it a second time.
    """
    for module in list(_providers):
        if module in _imported:
            continue
        _imported.add(module)
        try:
            importlib.import_module(module)
        except BaseException:
            _imported.discard(module)
            raise


class Registry:
    """A table of named entries that providers fill (module docstring).

    Iterating, ``len``, ``in`` (on a miss) and :meth:`names` import the
    declared providers first, so they see every name a provider registers.

    Parameters
    ----------
    what : str
        What a name is, for messages (``"case"``, ``"law kind"``).
    attribute : str
        This table's name in :mod:`pilc.harness.registry`, for messages.
    """

    def __init__(self, what, attribute):
        self.what = what
        self.attribute = attribute
        self._entries = {}

    def register(self, name, entry=None, *, replace=False):
        """Add ``entry`` under ``name``; without ``entry``, a decorator that adds the function it decorates.

        Parameters
        ----------
        name : str
        entry : object, optional
        replace : bool
            Allow replacing an entry already registered under ``name``.

        Returns
        -------
        object
            ``entry`` (or the decorator).
        """
        if not isinstance(name, str) or not name:
            raise PilcTypeError(f"{self.what} name must be a non-empty string, got {name!r}")
        if entry is None:
            return lambda function: self.register(name, function, replace=replace)
        if name in self._entries and not replace and self._entries[name] is not entry:
            owner = getattr(self._entries[name], "__module__", None) or "an earlier registration"
            raise PilcValueError(f"{self.what} {name!r} is already registered (by {owner}); pass replace=True "
                                 "to replace it")
        self._entries[name] = entry
        return entry

    def lookup(self, name):
        """The entry registered under ``name``, importing the declared providers if it is not there yet.

        Raises
        ------
        PilcValueError
            If no provider registers ``name``; the message lists the known names.
        """
        if not isinstance(name, str) or name not in self:
            raise PilcValueError(f"{self.what} must be one of {list(self.names())}, got {name!r} "
                                 f"(a package adds one with pilc.harness.registry.{self.attribute}.register() "
                                 "in a module declared with pilc.harness.registry.add_provider())")
        return self._entries[name]

    def names(self):
        """Every registered name, in registration order, after importing the declared providers."""
        load_providers()
        return tuple(self._entries)

    def __contains__(self, name):
        if name not in self._entries:
            load_providers()
        return name in self._entries

    def __iter__(self):
        return iter(self.names())

    def __len__(self):
        return len(self.names())

    def __repr__(self):
        return f"<pilc registry of {self.what}s: {list(self._entries)}>"


cases = Registry("case", "cases")
"""Cases by name: ``build(seed) -> (Experiment, main law label)``."""

signal_kinds = Registry("signal kind", "signal_kinds")
"""Reference and disturbance kinds of experiment files: ``generator(dt, **parameters) -> array``."""

law_kinds = Registry("law kind", "law_kinds")
"""Law kinds of :class:`pilc.LawSpec` and experiment files: ``build(experiment, **parameters) -> ILCLaw``."""

robust_designs = Registry("stored robust design", "robust_designs")
"""Stored robust designs by name: ``load() -> RobustDesign or TuneRecord`` (anything with ``.law(model, reference)``)."""
