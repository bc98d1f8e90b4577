"""The job protocol between Blender (or any caller) and the backend process. Standard library only.

One module per concern, their public names gathered here (`protocol.read_job`, `protocol.RESULT_FILE`):
`folder` (the job folder's files), `limits` (stated bounds), `fields` (checks of one field each),
`settings` (defaults and rules), `job`, `results`, `events`, and `files` (atomic writes, locks).
"""
from .events import EVENT_KINDS, format_event, parse_event
from .fields import ProtocolError, contour_sizes, shown
from .files import (JobFolderBusy, inside_job_folder, lock_job_folder, open_for_append, open_fresh, own_folder,
                    parse_json, temporary_beside, write_atomic, write_json_atomic)
from .folder import (CANCEL_FILE, CHECKPOINT_FILE, CHECKPOINT_S_ENV, EVENTS_FILE, HOLD_ENV, JOB_FILE, LOCK_FILE,
                     PREVIEW_DIR, PROTOCOL_VERSION, RELEASE_FILE, RESULT_FILE)
from .job import check_caption, new_job, read_job, validate_job, write_job
from .limits import MAX_EIGENMODES_PER_PART
from .results import read_result, validate_result
from .settings import (DEFAULT_MODEL, DEFAULT_MODELS, DEFAULT_SETTINGS, PRIOR_KINDS, PRIOR_LICENSES, SETTINGS_RULES,
                       merge_settings, prior_model)

__all__ = [
    "EVENT_KINDS", "format_event", "parse_event",
    "ProtocolError", "contour_sizes", "shown",
    "JobFolderBusy", "inside_job_folder", "lock_job_folder", "open_for_append", "open_fresh", "own_folder", "parse_json",
    "temporary_beside", "write_atomic", "write_json_atomic",
    "CANCEL_FILE", "CHECKPOINT_FILE", "CHECKPOINT_S_ENV", "EVENTS_FILE", "HOLD_ENV", "JOB_FILE", "LOCK_FILE",
    "PREVIEW_DIR", "PROTOCOL_VERSION", "RELEASE_FILE", "RESULT_FILE",
    "check_caption", "new_job", "read_job", "validate_job", "write_job",
    "MAX_EIGENMODES_PER_PART",
    "read_result", "validate_result",
    "DEFAULT_MODEL", "DEFAULT_MODELS", "DEFAULT_SETTINGS", "PRIOR_KINDS", "PRIOR_LICENSES", "SETTINGS_RULES",
    "merge_settings", "prior_model",
]
