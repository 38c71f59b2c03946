"""Guidance laws: the paper's NMPC (nmpc.py over ocp.py and design_model.py) and the PID baseline.

numba caches each compiled function under __pycache__, keyed by its own file only: a
solver in solvers.py keeps the cost of an older ocp.py inlined after ocp.py changes. The
cache is therefore dropped whenever any source file of this package changes.
"""

import hashlib
from pathlib import Path


def _drop_stale_numba_cache() -> None:
    here = Path(__file__).parent
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(here.glob("*.py")))).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "numba-sources.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return
        for path in (*cache.glob("*.nbi"), *cache.glob("*.nbc")):
            path.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install: numba then compiles without a cache
        pass


_drop_stale_numba_cache()
