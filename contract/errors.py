"""The root error of the contract package.

The packages that read or write the contract translate it into their own root error at their
boundary, keeping its message: it names the file and what is wrong with it.
"""

from __future__ import annotations


class ContractError(Exception):
    """A file of the contract is missing, unreadable, or not what its version promises."""


class NoManifestError(ContractError):
    """The folder has no `manifest.json`: it is not (yet) a shards folder."""
