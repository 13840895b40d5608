"""The cache's codec for values that are neither one array nor one table: tuples and dicts of
tables and arrays, dataclasses (:func:`dreyeve.study.cache.cached_value` with ``codec=``).

It lives apart from :mod:`dreyeve.study.cache` because every cache key covers the code of the
modules its computation imports: a constant added to ``cache`` would give every entry of the
study, trained networks included, a new key.
"""

from __future__ import annotations

import pandas as pd

from .cache import Codec

#: Any picklable value, pickled by pandas: read back only by the pandas and numpy versions that
#: wrote it (they key its entries). Entries are named and checked like ``cache.TABLE_CODEC``'s.
PICKLE_CODEC = Codec.from_file_io("pandas-pickle", ".pkl", ("pandas", "numpy"),
                                  save=lambda value, fh: pd.to_pickle(value, fh),
                                  load=pd.read_pickle)
