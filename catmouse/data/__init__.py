"""PlayMeow's data pipeline (SPEC §6): session logs, import, processing.

Only light modules are imported here; nothing pulls in pymunk or the env.
"""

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
    "SCHEMA_VERSION",
    "TURRET_COLUMNS",
    "SessionLog",
    "SessionLogError",
    "SessionLogWriter",
    "read_session",
    "recover",
    "standard_columns",
]
