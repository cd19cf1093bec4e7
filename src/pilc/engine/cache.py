"""The engine's one cache: prepared forms keyed by the content they were prepared from.

Preparing a plant for the compiled kernel (its modal form, the storage of its
matrices by their nonzeros) and packing a controller with it cost a
millisecond or more, so the engine keeps the results in :data:`COMPILED`.
Every key is a ``pilc._content.content_key`` of the arrays and numbers an entry was
made from, never the identity of an object, so two equal plants share an
entry and a changed plant can never meet the entry of its old self. The
objects a key is taken from hold read-only copies of their arrays
(:class:`~pilc.lti.plants.PlantForm`,
:class:`~pilc.laws.description.LTIController`), so their content cannot
change under a key they computed once.
"""

import threading
from collections import OrderedDict

from pilc._content import content_key

__all__ = ["content_key", "ContentCache", "COMPILED"]


class ContentCache:
    """A bounded least-recently-used map from content keys to prepared values, safe across threads.

    Parameters
    ----------
    max_entries : int
        Entries kept; the least recently used goes first.
    """

    def __init__(self, max_entries):
        self.max_entries = int(max_entries)
        self._entries = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key, make):
        """The value stored under ``key``, made by ``make()`` (and stored) when there is none."""
        with self._lock:
            value = self._entries.get(key)
            if value is not None:
                self._entries.move_to_end(key)
                return value
        value = make()  # outside the lock: preparing can take long, and two threads at worst both prepare
        with self._lock:
            self._entries[key] = value
            self._entries.move_to_end(key)
            while len(self._entries) > self.max_entries:
                self._entries.popitem(last=False)
        return value

    def __contains__(self, key):
        with self._lock:
            return key in self._entries

    def __len__(self):
        with self._lock:
            return len(self._entries)

    def clear(self):
        """Forget every entry."""
        with self._lock:
            self._entries.clear()


COMPILED = ContentCache(256)
"""Prepared plants, controllers and their packed pairs of the compiled path (:mod:`pilc.engine.simulate`)."""
