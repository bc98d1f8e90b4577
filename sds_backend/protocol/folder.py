"""The job folder: what the caller and the backend exchange, file by file. Standard library only.

A job is a folder:

    job.json        what to do: caption, letter, the outline, the basis at its points, settings
                    (`protocol.job`, its settings `protocol.settings`)
    events.jsonl    every event the backend printed on stdout, one JSON object per line (`protocol.events`)
    previews/       a strip of the current frames every `preview_every` steps (PNG)
    checkpoint.pt   the full optimizer state; `resume` continues from it bit-for-bit on the CPU
    cancel          created by the caller to stop the run at the next step (SIGTERM does the same)
    backend.lock    locked by the one backend running the job (its pid inside); left in place (`protocol.files`)
    release         tests only: lets a run held at step HOLD_ENV go on (sds_backend.runner.Hold)
    result.json     the learned drive, the sculpted base outline and the frames' outlines (`protocol.results`)
"""

PROTOCOL_VERSION = 1

JOB_FILE = "job.json"
RESULT_FILE = "result.json"
EVENTS_FILE = "events.jsonl"
CHECKPOINT_FILE = "checkpoint.pt"
CANCEL_FILE = "cancel"
RELEASE_FILE = "release"
# Tests only: a whole step N in the backend's environment holds the run after step N's events until
# the job folder has RELEASE_FILE or a cancel arrives, so a test can cancel or kill at a known step.
HOLD_ENV = "MKT_BACKEND_HOLD_AT_STEP"
# Seconds a run may go without a checkpoint (sds_backend.runner: 30 when unset). The test suite sets
# "inf", so that every checkpoint lands on a step the test knows, however slow the machine.
CHECKPOINT_S_ENV = "MKT_CHECKPOINT_S"
PREVIEW_DIR = "previews"
LOCK_FILE = "backend.lock"
