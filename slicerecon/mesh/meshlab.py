"""The one door to pymeshlab: a lazily imported module and a lock around its calls.

pymeshlab's MeshSet is not thread-safe; every call in slicerecon goes through
:func:`_meshset` under :data:`_PYMESHLAB_LOCK`.
"""

from __future__ import annotations

import threading
import numpy as np


_PYMESHLAB_LOCK = threading.Lock()


def _pymeshlab():
    """The ``pymeshlab`` module, first loaded on a thread that lives as long as the process.

    pymeshlab loads its Qt plugins on the thread that imports it, and at process exit
    their destructors release that thread's Qt thread data once more than they took it.
    When the importing thread has already ended (a Dask worker's task thread, shut down
    before the process exits) that release decrements freed heap memory, and glibc aborts
    with ``malloc_consolidate(): unaligned fastbin chunk detected``.  Imported off the main
    thread, the module is therefore loaded on a daemon thread that never ends.
    """
    import sys

    with _PYMESHLAB_LOCK:
        if "pymeshlab" not in sys.modules and \
                threading.current_thread() is not threading.main_thread():
            loaded = threading.Event()

            def keep():
                try:
                    import pymeshlab  # noqa: F401
                finally:
                    loaded.set()
                threading.Event().wait()

            threading.Thread(target=keep, name="slicerecon-pymeshlab", daemon=True).start()
            loaded.wait()
    import pymeshlab

    return pymeshlab


def _meshset(V: np.ndarray, F: np.ndarray):
    pymeshlab = _pymeshlab()

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F))
    return ms
