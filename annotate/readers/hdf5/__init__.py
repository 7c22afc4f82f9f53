"""HDF5 demos (LIBERO, robomimic, robosuite human demos): the reader and its helpers.

`layouts` says where each layout keeps its datasets, `meta` reads the file-wide metadata,
`inspection` lists a file without reading its demos, and `reader` yields the canonical demos.
"""

from __future__ import annotations

from annotate.readers.hdf5.reader import Hdf5Reader

__all__ = ["Hdf5Reader"]
