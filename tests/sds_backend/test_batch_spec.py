"""A batch spec expanded again, into the wrong folder, or written wrong (#25): nothing finished is lost,
nothing lands outside OUT_DIR; a large batch planned in a few files, each job's job.json written from
the plan as it starts, byte for byte what expanding wrote before. No job runs here (torch is never
imported): a run's files are stood in for by bytes, which is all `batch new` may look at."""
import json
import sys
from pathlib import Path

import pytest

from sds_backend import protocol
from sds_backend.__main__ import main
from sds_backend.batch.execute import BATCH_CANCEL_FILE
from sds_backend.batch.run import run_batch
from sds_backend.batch.spec import BATCH_FILE, MAX_JOBS, prepare_jobs, read_batch, read_plan
from sds_backend.jobs import make_job
from modal_core.geometry.typefaces import typeface
from tests.sds_backend.test_faults import folder_bytes

SPEC = """faces = ["dejavu_sans"]
characters = "K"
captions = ["a letter kicking a ball"]
seeds = [0, 1]
[settings]
frames = 8
preview_every = 8
prior = {kind = "modelscope", model = "a/local-model"}
[variants.full]
"""


def expand(spec: Path, out: Path, capsys) -> tuple[int, str]:
    code = main(["batch", "new", str(spec), str(out)])
    captured = capsys.readouterr()
    return code, captured.out + captured.err


@pytest.fixture
def batch(tmp_path, capsys) -> tuple[Path, Path]:
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    assert expand(spec, out, capsys)[0] == 0
    return spec, out


def test_a_changed_spec_never_deletes_a_jobs_checkpoint_or_result(batch, capsys):
    spec, out = batch
    done, untouched = read_batch(out)
    prepare_jobs(out)  # as a batch run does for each job it starts
    (out / done.folder / protocol.CHECKPOINT_FILE).write_bytes(b"a checkpoint's bytes")
    (out / done.folder / protocol.RESULT_FILE).write_bytes(b"a result's bytes")
    (out / done.folder / protocol.EVENTS_FILE).write_bytes(b"its events\n")
    before = {job.folder: folder_bytes(out / job.folder) for job in (done, untouched)}
    listing = (out / BATCH_FILE).read_bytes()
    spec.write_text(SPEC.replace("preview_every = 8", "preview_every = 10"))  # the smallest change
    code, said = expand(spec, out, capsys)
    assert code == 2
    assert f"changes the settings of 1 job(s) that have run (a checkpoint or a result), first {done.folder!r}" in said
    assert "give the changed settings a new variant name" in said and "delete their folders" in said
    assert {job.folder: folder_bytes(out / job.folder) for job in (done, untouched)} == before  # byte for byte
    assert (out / BATCH_FILE).read_bytes() == listing
    # the way on it names: the new settings under a new variant, beside the kept one
    spec.write_text(SPEC + "[variants.previews_10]\npreview_every = 10\n")
    code, said = expand(spec, out, capsys)
    assert code == 0 and "4 jobs" in said and "(2 kept as they were)" in said
    assert folder_bytes(out / done.folder) == before[done.folder]


def test_a_job_that_never_ran_takes_the_changed_settings(batch, capsys):
    spec, out = batch
    started, planned = read_batch(out)
    prepare_jobs(out, [started.folder])  # its folder written, as a run does, but no step taken
    spec.write_text(SPEC.replace("preview_every = 8", "preview_every = 10"))
    code, said = expand(spec, out, capsys)
    assert code == 0 and "(0 kept as they were)" in said
    assert protocol.read_job(out / started.folder)["settings"]["preview_every"] == 10
    assert not (out / planned.folder).exists()
    prepare_jobs(out)
    assert all(protocol.read_job(out / j.folder)["settings"]["preview_every"] == 10 for j in read_batch(out))


def test_a_batch_the_earlier_backend_expanded_is_taken_over_by_expanding_it_again(batch, capsys):
    """A version-1 batch (every job folder written by `batch new`, batch.json listing them without
    bases) is refused by `batch run` with the way on; expanding its spec again plans it anew and keeps
    each job folder as it was, the finished one's result byte for byte."""
    spec, out = batch
    done, fresh = read_batch(out)
    prepare_jobs(out)  # version 1 wrote every folder at once
    (out / done.folder / protocol.RESULT_FILE).write_bytes(b"a result's bytes")
    listing = json.loads((out / BATCH_FILE).read_text())
    (out / BATCH_FILE).write_text(json.dumps({"batch": 1, "spec": listing["spec"], "jobs": [
        {k: v for k, v in job.items() if k != "basis"} for job in listing["jobs"]]}))
    for basis in (out / "bases").iterdir():
        basis.unlink()
    before = {job.folder: folder_bytes(out / job.folder) for job in (done, fresh)}
    code = main(["batch", "run", str(out), "--workers", "1"])
    said = capsys.readouterr().err
    assert code == 2 and "is not a batch plan this backend wrote; expand the spec again" in said
    assert "(every job folder whose job.json is unchanged is kept)" in said
    code, said = expand(spec, out, capsys)
    assert code == 0 and "(2 kept as they were)" in said
    assert {job.folder: folder_bytes(out / job.folder) for job in (done, fresh)} == before
    assert read_plan(out).jobs == [done, fresh]


def test_a_folder_holding_another_batch_is_refused(batch, tmp_path, capsys):
    _, out = batch
    other = tmp_path / "other.toml"
    other.write_text(SPEC.replace("K", "A"))
    listing, files = (out / BATCH_FILE).read_bytes(), sorted(out.rglob("*"))
    code, said = expand(other, out, capsys)
    assert code == 2 and f"{str(out)!r} holds another batch" in said and "into a folder of its own" in said
    assert (out / BATCH_FILE).read_bytes() == listing and sorted(out.rglob("*")) == files


def test_a_json_spec_repeating_a_key_is_refused(tmp_path, capsys):
    spec = tmp_path / "spec.json"
    spec.write_text('{"faces": ["dejavu_sans"], "characters": "K", "captions": ["a letter"], '
                    '"variants": {"fast": {"steps": 10}, "fast": {"frozen_shape": true}}}')
    code, said = expand(spec, tmp_path / "out", capsys)
    assert code == 2 and "the key 'fast' appears twice in one object" in said and str(spec) in said
    assert not (tmp_path / "out").exists()


def test_names_differing_only_in_case_are_refused(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC + "[variants.Full]\nfrozen_shape = true\n")
    code, said = expand(spec, tmp_path / "out", capsys)
    assert code == 2 and "differ only in case" in said and "macOS and Windows" in said
    font = Path(sys.modules["modal_core"].__file__).parent / "fonts"
    face = next(font.rglob("*.ttf"))
    (tmp_path / "myface.ttf").write_bytes(face.read_bytes())
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "MyFace.ttf").write_bytes(face.read_bytes())
    spec.write_text(SPEC.replace('["dejavu_sans"]', '["myface.ttf", "sub/MyFace.ttf"]'))
    code, said = expand(spec, tmp_path / "out", capsys)
    assert code == 2 and "differ only in case" in said
    assert not (tmp_path / "out").exists()


def test_a_batch_beyond_the_bound_is_refused_before_it_expands(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    seeds = MAX_JOBS * 10  # 100 000 jobs: counted, never expanded
    spec.write_text(SPEC.replace("seeds = [0, 1]", f"seeds = {list(range(seeds))}"))
    code, said = expand(spec, tmp_path / "out", capsys)
    assert code == 2 and f"the spec makes {seeds} jobs, more than the {MAX_JOBS} a batch may hold" in said
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("folder", ["../outside_job", "/tmp/elsewhere", "a/b", "..", ".hidden", "C:x"])
def test_a_tampered_batch_listing_cannot_send_a_job_outside(batch, capsys, folder):
    _, out = batch
    listing = json.loads((out / BATCH_FILE).read_text())
    listing["jobs"][0]["folder"] = folder
    (out / BATCH_FILE).write_text(json.dumps(listing))
    assert main(["batch", "run", str(out), "--workers", "1"]) == 2
    said = capsys.readouterr().err
    assert "jobs[0] has the folder" in said and "not a folder name of OUT_DIR's own" in said
    assert not (out.parent / "outside_job").exists()


def test_a_batch_where_no_job_finished_names_no_metrics_file(batch, capsys):
    _, out = batch  # its model folder does not exist: each job fails at the start, alone
    assert main(["batch", "run", str(out), "--workers", "1"]) == 1
    said = capsys.readouterr().err
    assert "0/2 done, 2 failed; no contact sheet or metrics (no job finished)" in said
    assert "metrics.md" not in said and not (out / "metrics.md").exists()


@pytest.mark.parametrize("field, value", [("basis", "../../outside"), ("basis", "0" * 15), ("variant", "nonesuch")])
def test_a_tampered_batch_listing_cannot_name_a_basis_or_variant_the_plan_lacks(batch, capsys, field, value):
    _, out = batch
    listing = json.loads((out / BATCH_FILE).read_text())
    listing["jobs"][1][field] = value
    (out / BATCH_FILE).write_text(json.dumps(listing))
    assert main(["batch", "run", str(out), "--workers", "1"]) == 2
    assert "jobs[1] names a basis or variant the plan does not hold" in capsys.readouterr().err
    assert not (out / listing["jobs"][0]["folder"]).exists()


PLANNED = """faces = ["dejavu_sans"]
characters = "KA"
captions = ["a letter kicking a ball", "a jelly letter wobbling"]
seeds = [7]
steps = [20, 30]
[settings]
frames = 8
prior = {kind = "modelscope", model = "a/local-model"}
[variants.full]
[variants.global_turns]
basis_options = {global_only = true}
turns = true
"""


def test_the_plan_gives_each_job_the_job_json_expanding_wrote_before(tmp_path, capsys):
    """Each job's job.json, written from the plan when it starts, byte for byte what `batch new` wrote
    for it before plans: the job of that letter, caption and settings made on its own, as Blender does."""
    spec = tmp_path / "spec.toml"
    spec.write_text(PLANNED)
    out = tmp_path / "out"
    assert expand(spec, out, capsys)[0] == 0
    jobs = read_batch(out)
    assert len(jobs) == 16 and not any((out / job.folder).exists() for job in jobs)
    prepare_jobs(out)
    variants = {"full": {}, "global_turns": {"basis_options": {"global_only": True}, "turns": True}}
    font = typeface("dejavu_sans").path
    for job in jobs:
        settings = {"frames": 8, "prior": {"kind": "modelscope", "model": "a/local-model"}, **variants[job.variant],
                    "seed": job.seed, "steps": job.steps}
        make_job(tmp_path / "eager", job.caption, job.letter, font, settings)
        assert (out / job.folder / protocol.JOB_FILE).read_bytes() == \
            (tmp_path / "eager" / protocol.JOB_FILE).read_bytes(), job.folder
    assert read_plan(out).job(jobs[-1])["basis"]["turn_rates"]  # the variant's turns reached its basis


def test_planning_the_largest_batch_writes_a_few_files(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace("seeds = [0, 1]", f"seeds = {list(range(MAX_JOBS))}"))
    out = tmp_path / "out"
    code, said = expand(spec, out, capsys)
    assert code == 0 and f"{MAX_JOBS} jobs" in said
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    (basis,) = {job.basis for job in read_batch(out)}  # one letter, one face, one variant: one basis
    assert files == sorted([BATCH_FILE, f"bases/{basis}.json"])
    assert sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) < 300 * MAX_JOBS  # bytes: no job.json


class FakePool:
    """Two workers; each job it is handed ends done at the next wait, one at a time."""
    workers, lost, describe = 2, None, "fake pool"

    def __init__(self, out: Path, cancel_after: int | None = None):
        self.out, self.cancel_after = out, cancel_after
        self.pending, self.held, self.handed = [], [], []

    def submit(self, job_dir: Path, cancel_file: Path) -> None:
        assert (job_dir / protocol.JOB_FILE).is_file()  # written before the job is handed over
        self.pending.append(job_dir)
        self.handed.append(job_dir.name)
        self.held.append((len(self.pending), sum((self.out / j.folder).exists() for j in read_batch(self.out))))
        if self.cancel_after is not None and len(self.handed) == self.cancel_after:
            (self.out / BATCH_CANCEL_FILE).touch()

    def wait(self, timeout: float) -> list[dict]:
        if not self.pending:
            return []
        job_dir = self.pending.pop(0)
        status = "cancelled" if (self.out / BATCH_CANCEL_FILE).exists() else "done"
        return [{"folder": job_dir.name, "status": status, "message": "", "resumed_from": None, "seconds": 1.0}]

    def close(self) -> None:
        pass


@pytest.mark.parametrize("cancel_after", [None, 3])
def test_a_run_writes_each_jobs_folder_as_the_pool_takes_it_and_holds_few(tmp_path, capsys, cancel_after,
                                                                          monkeypatch):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace("seeds = [0, 1]", f"seeds = {list(range(12))}"))
    out = tmp_path / "out"
    assert expand(spec, out, capsys)[0] == 0
    monkeypatch.setattr("sds_backend.batch.run.write_contact_sheets", lambda out_dir, finished: [])
    monkeypatch.setattr("sds_backend.batch.run.write_metrics", lambda out_dir, finished, failed: "")
    monkeypatch.setattr("sds_backend.batch.run.finished_result", lambda job_dir: None)
    pool = FakePool(out, cancel_after)
    code = run_batch(out, lambda: pool, stream=sys.stderr)
    jobs = [job.folder for job in read_batch(out)]
    assert pool.handed == jobs[:len(pool.handed)]  # in the plan's order
    # never more than two jobs per worker held, and no folder written before its job was handed over
    assert all(held <= 4 and written == i + 1 for i, (held, written) in enumerate(pool.held)), pool.held
    if cancel_after is None:
        assert code == 0 and pool.handed == jobs
    else:
        said = capsys.readouterr().err
        # the three handed over stopped, the nine in line never handed over nor their folders written
        assert code == 3 and f"cancelled: {len(jobs)} job(s) stopped or not started" in said, said
        assert len(pool.handed) == cancel_after
        assert sorted(p.name for p in out.iterdir() if p.name in jobs) == sorted(pool.handed)


def test_a_rerun_reads_no_result_the_ledger_saw_finished_and_reads_any_result_changed_since(tmp_path, capsys,
                                                                                           monkeypatch):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace("seeds = [0, 1]", f"seeds = {list(range(12))}"))
    out = tmp_path / "out"
    assert expand(spec, out, capsys)[0] == 0
    jobs = [out / folder for folder in (job.folder for job in read_batch(out))]
    prepare_jobs(out)
    for job_dir in jobs:  # every job finished (a stand-in result: what a run's result reading is told)
        (job_dir / protocol.RESULT_FILE).write_bytes(b"a finished result")
    read = []

    def finished_result(job_dir):
        read.append(job_dir.name)
        return {} if (job_dir / protocol.RESULT_FILE).is_file() else None

    monkeypatch.setattr("sds_backend.batch.run.finished_result", finished_result)
    monkeypatch.setattr("sds_backend.batch.run.write_contact_sheets", lambda out_dir, finished: [])
    monkeypatch.setattr("sds_backend.batch.run.write_metrics", lambda out_dir, finished, failed: "")

    def rerun() -> tuple[list[str], list[str]]:
        """The results read before any job starts, and the jobs handed to the pool."""
        read.clear()
        pool = FakePool(out)
        assert run_batch(out, lambda: pool, stream=sys.stderr) == 0
        return read[:len(read) - len(jobs)], pool.handed  # the run's end reads every result, for the sheets

    assert rerun() == ([j.name for j in jobs], [])  # the first run reads each, and notes it in the ledger
    assert "12 jobs, 12 already done, 0 to run" in capsys.readouterr().err
    assert rerun() == ([], [])  # nothing read before it starts
    (jobs[3] / protocol.RESULT_FILE).write_bytes(b"a result written again since, longer")
    (jobs[7] / protocol.RESULT_FILE).unlink()
    with open(out / "done.jsonl", "a") as ledger:
        ledger.write('{"folder": "torn')  # a torn last line costs nothing but itself
    assert rerun() == ([jobs[3].name, jobs[7].name], [jobs[7].name])


def test_a_lost_job_is_reported_where_its_events_say_it_stopped(tmp_path):
    """What a lost job's line says a re-run will do, from the events every run appended: a fresh run
    discards an earlier run's checkpoint; a resumed one starts from its own; a torn last line is
    passed over."""
    from sds_backend.batch.pools import where_it_stopped

    def said(*events, checkpoint=True, torn=False):
        job_dir = tmp_path / str(len(list(tmp_path.iterdir())))
        job_dir.mkdir()
        lines = [json.dumps(dict(zip(("event", "step", "resumed"), e))) for e in events]
        (job_dir / protocol.EVENTS_FILE).write_text("\n".join(lines) + ('\n{"event": "st' if torn else ""))
        if checkpoint:
            (job_dir / protocol.CHECKPOINT_FILE).write_bytes(b"its state")
        return where_it_stopped(job_dir)

    assert said(checkpoint=False) == "it had not started; run the batch again to start it"
    ran = [("started", 0, False), ("step", 1), ("step", 2), ("step", 3), ("checkpoint", 3), ("step", 4)]
    assert said(*ran, torn=True) == "it was at step 4; run the batch again to resume it from its checkpoint at step 3"
    assert said(*ran, ("started", 0, False), ("step", 1)) == \
        "it was at step 1, with no checkpoint to resume from; run the batch again to start it over"
    assert said(*ran, ("cancelled", 4), ("started", 4, True), ("step", 5)) == \
        "it was at step 5; run the batch again to resume it from its checkpoint at step 4"
    assert said(*ran, checkpoint=False) == \
        "it was at step 4, with no checkpoint to resume from; run the batch again to start it over"
