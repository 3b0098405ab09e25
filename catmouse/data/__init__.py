"""PlayMeow's data pipeline (SPEC §6): session logs (:mod:`~catmouse.data.sessionlog`), the import
of PlayMeow's own recordings (:mod:`~catmouse.data.playmeow`, ``python -m catmouse.data
import-playmeow``), processing.

Only light modules are imported here; nothing pulls in pymunk or the env.
"""

from catmouse.data.playmeow import PlayMeowImportError, import_playmeow
from catmouse.data.sessionlog import (
    SCHEMA_VERSION,
    TURRET_COLUMNS,
    SessionLog,
    SessionLogError,
    SessionLogWriter,
    read_session,
    recover,
    standard_columns,
)

__all__ = [
    "PlayMeowImportError",
    "import_playmeow",
    "SCHEMA_VERSION",
    "TURRET_COLUMNS",
    "SessionLog",
    "SessionLogError",
    "SessionLogWriter",
    "read_session",
    "recover",
    "standard_columns",
]
