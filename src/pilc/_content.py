"""Content keys: a digest of arrays and numbers, for caches that must never serve a changed object.

A leaf (no pilc imports but the errors), so the immutable objects of every
layer can compute their own key once (:class:`~pilc.lti.plants.PlantForm`,
:class:`~pilc.laws.description.LTIController`); the engine's cache that uses
them is :mod:`pilc.engine.cache`.
"""

import hashlib

import numpy as np

from pilc.errors import PilcTypeError

__all__ = ["content_key", "read_only"]


def read_only(array):
    """A read-only float copy of ``array`` (what a frozen object holds, so its content cannot change)."""
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def _feed(digest, part):
    if isinstance(part, np.ndarray):
        array = np.ascontiguousarray(part)
        digest.update(b"a" + array.dtype.str.encode() + repr(array.shape).encode())
        digest.update(array.data if array.size else b"")
    elif isinstance(part, (tuple, list)):
        digest.update(b"t%d" % len(part))
        for item in part:
            _feed(digest, item)
    elif part is None or isinstance(part, (bool, int, float, str, bytes, np.generic)):
        # repr keeps the type apart from the value (1, 1.0, True and "1" differ) and is exact for floats.
        digest.update(f"{type(part).__name__}:{part!r};".encode())
    else:
        raise PilcTypeError(f"content_key takes arrays, numbers, strings, None and tuples of them, got "
                            f"{type(part).__name__}")


def content_key(*parts):
    """A 16-byte digest of ``parts``: arrays (dtype, shape and bytes), numbers, strings, ``None``, tuples.

    Parameters
    ----------
    *parts
        What an entry is made from, in a fixed order.

    Returns
    -------
    bytes
        Equal for equal content; different content collides with
        probability about ``2**-128``.
    """
    digest = hashlib.blake2b(digest_size=16)
    _feed(digest, parts)
    return digest.digest()
