"""PlayMeow's data pipeline (SPEC §6): session logs (:mod:`~catmouse.data.sessionlog`), the import
of PlayMeow's own recordings (:mod:`~catmouse.data.playmeow`, ``python -m catmouse.data
import-playmeow``) and PlayMeow's processing (:mod:`~catmouse.data.processing`: resampling, jitter
filter, features, scaling, windows, splits by session).

Only light modules are imported here; nothing pulls in pymunk or the env.
"""

from catmouse.data.playmeow import PlayMeowImportError, import_playmeow
from catmouse.data.processing import (
    ProcessingConfig,
    Scaler,
    Track,
    WindowedDataset,
    as_track,
    build_dataset,
    feature_matrix,
    filter_jitter,
    hampel_filter,
    holdout_split,
    kfold_by_session,
    make_windows,
    resample,
    session_features,
    split_at_gaps,
    velocity_acceleration,
    window_starts,
)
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
    "ProcessingConfig",
    "Scaler",
    "Track",
    "WindowedDataset",
    "as_track",
    "build_dataset",
    "feature_matrix",
    "filter_jitter",
    "hampel_filter",
    "holdout_split",
    "kfold_by_session",
    "make_windows",
    "resample",
    "session_features",
    "split_at_gaps",
    "velocity_acceleration",
    "window_starts",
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
