"""Build the generated C on this machine and run it from Python: checking an export before it goes to a target.

:func:`c_compiler` finds the system's C compiler (``$CC``, else ``cc``),
:func:`compile_shared` builds ``NAME.c`` into a shared library with the flags
the generated code is promised to pass (``-std=c99 -Wall -Wextra -Werror
-pedantic``), and :class:`CController` calls ``NAME_init``,
``NAME_start_trial`` and ``NAME_step`` through ``ctypes``, with the state
struct laid out as the header declares it. The tests compare it with the
law's Python step and the engine (``tests/test_export.py``); a real target
links ``NAME.c`` into its own program instead (docs/realtime.md).
"""

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from pilc.errors import PilcFileError, PilcTypeError, PilcValueError

__all__ = ["C_FLAGS", "c_compiler", "compile_c", "compile_shared", "CController"]

C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
"""The flags the generated code compiles clean under."""


def c_compiler():
    """The path of the C compiler (``$CC`` or ``cc`` on ``PATH``), or ``None`` when there is none."""
    return shutil.which(os.environ.get("CC") or "cc")


def compile_c(sources, output, *, shared=False, optimise="-O2", extra=()):
    """Compile and link C ``sources`` into ``output`` with :data:`C_FLAGS`; returns ``output`` as a Path.

    Parameters
    ----------
    sources : sequence of path
    output : path
    shared : bool
        A shared library (``-shared -fPIC``) instead of a program.
    optimise : str
        The optimisation flag.
    extra : sequence of str
        Further flags (include folders, libraries), after the sources.
    """
    compiler = c_compiler()
    if compiler is None:
        raise PilcFileError("no C compiler: set CC or install cc")
    command = [compiler, *C_FLAGS, optimise, *(["-shared", "-fPIC"] if shared else []),
               *[str(source) for source in sources], "-o", str(output), *extra]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise PilcFileError(f"{' '.join(command)} failed:\n{done.stderr.strip()}")
    return Path(output)


def compile_shared(export, output=None):
    """Build the source of a :class:`~pilc.export.c_code.CExport` into a shared library (default ``NAME.so`` beside it)."""
    output = export.source.with_suffix(".so") if output is None else Path(output)
    return compile_c([export.source], output, shared=True)


class CController:
    """The generated controller, loaded from a shared library, stepped from Python.

    Parameters
    ----------
    export : CExport
        What :func:`~pilc.export.to_c` wrote.
    library : path, optional
        Its shared library (default: :func:`compile_shared` builds it).

    Attributes
    ----------
    signals : ndarray, shape (NS,)
        ``s`` of the last step.
    tripped_at : int
        The watchdog's sample, -1 when it did not fire.
    """

    def __init__(self, export, library=None):
        import ctypes

        from pilc.export.c_code import CExport

        if not isinstance(export, CExport):
            raise PilcTypeError(f"export must be the CExport of pilc.export.to_c, got {type(export).__name__}")
        self.export = export
        self._real = ctypes.c_double if export.precision == "double" else ctypes.c_float
        self._dtype = np.float64 if export.precision == "double" else np.float32
        real = self._real

        class State(ctypes.Structure):
            _fields_ = [("z", real * max(export.n_states, 1)),
                        ("ff", real * max(export.n_samples * export.n_feedforward, 1)),
                        ("s", real * max(export.n_signals, 1)),
                        ("sample", ctypes.c_long), ("tripped_at", ctypes.c_long), ("overruns", ctypes.c_long),
                        ("u_applied", real * export.n_inputs)]

        path = compile_shared(export) if library is None else Path(library)
        self._library = ctypes.CDLL(str(path.resolve()))
        pointer = ctypes.POINTER(real)
        name = export.name
        self._init = getattr(self._library, f"{name}_init")
        self._start = getattr(self._library, f"{name}_start_trial")
        self._step = getattr(self._library, f"{name}_step")
        self._init.argtypes = [ctypes.POINTER(State)]
        self._start.argtypes = [ctypes.POINTER(State), pointer]
        self._step.argtypes = [ctypes.POINTER(State), pointer, pointer, pointer]
        for function in (self._init, self._start, self._step):
            function.restype = None
        self._state = State()
        self._pointer = pointer
        self._u = np.zeros(export.n_inputs, dtype=self._dtype)
        self._init(ctypes.byref(self._state))

    def _as(self, array):
        return array.ctypes.data_as(self._pointer)

    def start_trial(self, feedforward=None):
        """``NAME_start_trial``: the ``(T, NFF)`` feedforward (``None``: zeros)."""
        import ctypes

        if feedforward is None:
            self._start(ctypes.byref(self._state), None)
            return
        export = self.export
        feedforward = np.ascontiguousarray(feedforward, dtype=self._dtype)
        if feedforward.shape != (export.n_samples, export.n_feedforward):
            raise PilcValueError(f"feedforward must be shaped ({export.n_samples}, {export.n_feedforward}), "
                                 f"got {feedforward.shape}")
        self._feedforward = feedforward
        self._start(ctypes.byref(self._state), self._as(feedforward))

    def step(self, y, r):
        """``NAME_step``: ``u`` (a new array, float64) for the sample's ``y`` and ``r``."""
        import ctypes

        y = np.ascontiguousarray(y, dtype=self._dtype)
        r = np.ascontiguousarray(r, dtype=self._dtype)
        self._step(ctypes.byref(self._state), self._as(y), self._as(r), self._as(self._u))
        return self._u.astype(float)

    @property
    def state(self):
        """The controller state ``z`` (a copy); set it to check one sample at a time against another step."""
        return np.ctypeslib.as_array(self._state.z)[: self.export.n_states].astype(float)

    @state.setter
    def state(self, z):
        z = np.asarray(z, dtype=self._dtype)
        if z.shape != (self.export.n_states,):
            raise PilcValueError(f"state must be shaped ({self.export.n_states},), got {z.shape}")
        np.ctypeslib.as_array(self._state.z)[: self.export.n_states] = z

    @property
    def signals(self):
        return np.ctypeslib.as_array(self._state.s)[: self.export.n_signals].astype(float)

    @property
    def tripped_at(self):
        return int(self._state.tripped_at)

    @property
    def sample(self):
        return int(self._state.sample)

    @property
    def overruns(self):
        return int(self._state.overruns)
