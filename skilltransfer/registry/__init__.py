"""The checkpoint registry: named, versioned, hash-verified skills with lineage, and no pickles.

A checkpoint is one folder with two files: `weights.safetensors` holds every tensor (networks
and optimiser state), `metadata.json` holds everything else as JSON, including the sha256 of
the weights. A registry is a root folder of checkpoints plus a SQLite index of which exist:

    ROOT/
      NAME/vN/metadata.json
      NAME/vN/weights.safetensors
      .registry/index.sqlite      the index: versions, and a copy of each metadata.json
      .registry/staging/          saves being written; never visible to readers
      .registry/previous/         the old copy of a version while a save replaces it
      .registry/orphans/          kept for inspection; never deleted by the registry
      .registry/trash/            folders being deleted

The package, top to bottom: `references` (names, NAME@vN, where the registry is), `folder`
(the folder format and hostile-file reading), `index` (the SQLite index and its one write
transaction helper), `housekeeping` (.registry's areas, cleaning up after dead saves) and
`store` (the `Registry` that puts them together).
"""

from skilltransfer.registry.folder import METADATA_FILE, WEIGHTS_FILE
from skilltransfer.registry.index import INDEX_FORMAT, LOCK_TIMEOUT_S
from skilltransfer.registry.references import (
    DEFAULT_DIRNAME,
    ENV_VAR,
    REF_SYNTAX,
    Checkpoint,
    check_name,
    parents_of,
    registry_root,
)
from skilltransfer.registry.store import Registry

__all__ = [
    "DEFAULT_DIRNAME",
    "ENV_VAR",
    "INDEX_FORMAT",
    "LOCK_TIMEOUT_S",
    "METADATA_FILE",
    "REF_SYNTAX",
    "WEIGHTS_FILE",
    "Checkpoint",
    "Registry",
    "check_name",
    "parents_of",
    "registry_root",
]
