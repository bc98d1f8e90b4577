"""The job schema: one check (`protocol.validate_job`) shared by `validate`, `run` and Blender. Any
JSON value in any field gives a valid job or a ProtocolError naming that field, and on the CLIs
exit code 2 with that message, never a traceback. Also the checkpoint and job folder a run trusts."""
import contextlib
import io
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from modal_core.modes.basis import MAX_EIGENMODES_PER_PART
from sds_backend import protocol
from sds_backend.jobs import make_job
from sds_backend.optimize import ModalOptimization
from sds_backend.protocol import ProtocolError
from sds_backend.runner import EXIT_BAD_JOB, load_checkpoint, run_job
from tests import waits

ROOT = Path(__file__).resolve().parents[2]
NAN, INF = float("nan"), float("inf")


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    return make_job(tmp_path_factory.mktemp("job"), "a bird beating its wings", "V")


def field_name(path) -> str:
    """("settings", "prior", "kind") -> "settings.prior.kind"; ("outline", "contours", 0) -> "outline.contours[0]"."""
    name = ""
    for key in path:
        name += f"[{key}]" if isinstance(key, int) else (f".{key}" if name else key)
    return name


def replaced(tree, path, value):
    """A copy of `tree` with the field at `path` set to `value` (only the containers on the path copied)."""
    if not path:
        return value
    copy = dict(tree) if isinstance(tree, dict) else list(tree)
    copy[path[0]] = replaced(tree[path[0]], path[1:], value)
    return copy


def field_paths(tree, path=()):
    """Every field of a job: each object's keys, each list's first and last item, all the way down."""
    if path:
        yield path
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from field_paths(value, (*path, key))
    elif isinstance(tree, list):
        for i in sorted({0, len(tree) - 1} if tree else ()):
            yield from field_paths(tree[i], (*path, i))


def names_the_field(message: str, path) -> bool:
    """The message names the field, or (for a value that no longer agrees with another field, e.g.
    a contour of another length and the displacements) the container they share, two levels deep."""
    return any(field_name(path[:k]) in message for k in range(min(2, len(path)), len(path) + 1))


def test_every_setting_has_exactly_one_rule_and_the_defaults_pass():
    def shape(tree):
        return {k: shape(v) for k, v in tree.items()} if isinstance(tree, dict) and tree else None

    assert shape(protocol.SETTINGS_RULES) == shape(protocol.DEFAULT_SETTINGS)
    assert protocol.merge_settings(None) == protocol.DEFAULT_SETTINGS


deep = []
for _ in range(100_000):
    deep = [deep]


# (field, value, what the message says besides the field's path)
BAD_FIELDS = [
    (("settings", "guidance_scale"), NAN, "finite number between 0 and 100, got NaN"),
    (("settings", "guidance_scale"), INF, "got Infinity"),
    (("settings", "guidance_scale"), -1, "got -1"),
    (("settings", "guidance_scale"), 10**400, "got a 1329-bit whole number"),  # too large for a float
    (("settings", "a_max"), INF, "got Infinity"),
    (("settings", "a_max"), 0, "above 0"),
    (("settings", "learning_rates", "amplitude"), NAN, "got NaN"),
    (("settings", "learning_rates", "phase"), -INF, "got -Infinity"),
    (("settings", "learning_rates", "shape"), -0.01, "above 0"),
    (("settings", "learning_rates", "shape_final"), 0, "above 0"),
    (("settings", "learning_rates", "motion_final_fraction"), 2, "between 0 and 1"),
    (("settings", "loss_weights", "sds"), NAN, "got NaN"),
    (("settings", "loss_weights", "edge"), -100, "got -100"),
    (("settings", "seed"), "0", 'got "0"'),
    (("settings", "seed"), -1, "from 0 to"),
    (("settings", "seed"), 1.5, "whole number"),
    (("settings", "seed"), 2**40, "from 0 to 2147483647"),
    (("settings", "steps"), True, "got true"),  # True is an int in Python, never a number in a job
    (("settings", "steps"), 16.0, "whole number"),
    (("settings", "steps"), None, "got null"),
    (("settings", "speed"), False, "got false"),
    (("settings", "frozen_shape"), "no", 'true or false, got "no"'),
    (("settings", "free_drive"), "yes", 'true or false, got "yes"'),
    (("settings", "frozen_shape"), 1, "true or false, got 1"),
    (("settings", "prior", "allow_download"), 0, "true or false"),
    (("settings", "frames"), 100_000, "from 1 to 128"),
    (("settings", "frames"), 0, "from 1 to 128"),
    (("settings", "canvas"), 100_000, "from 1 to 2048"),
    (("settings", "model_resolution"), 100_000, "from 8 to 1024"),
    (("settings", "harmonics"), 10**6, "from 1 to 16"),
    (("settings", "timestep_range"), [900, 50], "0 ≤ low < high < 1000"),
    (("settings", "timestep_range"), [0.5, 900], "[0] must be a whole number"),
    (("settings", "timestep_range"), "50-949", "must be 2 whole numbers"),
    (("settings", "prior", "model"), 5, "must be text, got 5"),
    (("settings", "prior", "model"), "", "is empty"),
    (("settings", "prior", "kind"), "magic", "one of modelscope, wan, target"),
    (("settings", "prior", "target"), [1], "must be an object"),
    (("settings", "prior", "target"), {"amplitudes": [[0.0] * 3], "phases": [0.0] * 3}, ".amplitudes must be 11 rows"),
    (("settings", "device"), ["cpu"], "one of auto, cpu, cuda"),
    (("settings", "basis_options", "eigenmodes_per_part"), -3, "from 1 to 8"),
    (("settings", "basis_options", "eigenmodes_per_part"), 0, "from 1 to 8"),
    (("settings", "learning_rates"), [1], "must be an object holding amplitude"),
    (("settings",), [1], "must be an object of settings"),
    (("settings", "steps"), deep, "got a list of 1 item"),  # nested 100 000 deep: no RecursionError
    (("protocol",), 0, "must be 1"),
    (("protocol",), -1, "must be 1"),
    (("protocol",), True, "must be 1, the version this backend speaks, got true"),
    (("protocol",), 1.0, "must be 1"),
    (("protocol",), "1", "must be 1"),
    (("caption",), 42, "must be text, got 42"),
    (("caption",), "  ", "is empty"),
    (("caption",), "a bird\x00 beating its wings", "control character U+0000 at character 6"),
    (("caption",), "a bird \ud800", "lone surrogate"),
    (("caption",), "x" * 5000, "5000 bytes long"),
    (("letter",), "", "is empty"),
    (("letter",), ["V"], "must be text"),
    (("parts", "point_parts", 0), 0.5, "whole number from 0 to 1"),
    (("parts", "point_parts", 0), True, "got true"),
    (("parts", "point_parts", 0), 2, "from 0 to 1"),
    (("parts", "names", 1), "whole", "the whole-letter modes' group"),
    (("basis", "modes", 0, "name"), "", "is empty"),
    (("basis", "modes", 0, "name"), None, "must be text, got null"),
    (("basis", "modes", 0, "part"), "tail", 'not one of parts.names or "whole"'),
    (("outline", "contours", 0, 0, 1), 1e300, "between -1000000 and 1000000 px"),
    (("outline", "contours", 0, 0), [1, 2, 3], "must be a point [x, y]"),
    (("outline", "fill_rule"), "evenodd", "one of nonzero"),
    (("transform", "scale"), 0, "above 0"),
    (("basis", "displacements", 0, 0, 0), NAN, "got NaN"),
    (("basis", "amplitude_map", 0, 0), True, "got true"),
    (("basis", "amplitude_map", 0, 1), 1e300, "between -1000000 and 1000000"),  # inf in float32
]


def test_the_schema_allows_exactly_the_eigenmode_counts_modal_core_computes():
    # the protocol is imported by Blender without modal_core's solver, so it keeps its own copy
    assert protocol.MAX_EIGENMODES_PER_PART == MAX_EIGENMODES_PER_PART


@pytest.mark.parametrize("path,value,says", BAD_FIELDS, ids=[f"{field_name(p)}-{says}" for p, _, says in BAD_FIELDS])
def test_a_bad_field_is_refused_by_its_path(job, path, value, says):
    with pytest.raises(ProtocolError) as refused:
        protocol.validate_job(replaced(job, path, value))
    assert field_name(path) in str(refused.value) and says in str(refused.value)


def test_a_mode_without_a_name_and_repeated_names_are_refused_before_running(job):
    """Before, a nameless mode ran every step and then crashed writing the result (and resume repeated it)."""
    nameless = replaced(job, ("basis", "modes", 2), {k: v for k, v in job["basis"]["modes"][2].items() if k != "name"})
    with pytest.raises(ProtocolError, match=r"basis\.modes\[2\] lacks 'name'"):
        protocol.validate_job(nameless)
    twice = replaced(job, ("basis", "modes", 3, "name"), job["basis"]["modes"][0]["name"])
    with pytest.raises(ProtocolError, match=r"basis\.modes\[0\]\.name and basis\.modes\[3\]\.name are both"):
        protocol.validate_job(twice)


def test_target_prior_shapes_are_checked_against_the_modes(job):
    target = {"amplitudes": [[0.0] * 3] * 11, "phases": [0.0] * 3}
    protocol.validate_job(replaced(job, ("settings", "prior"), {**job["settings"]["prior"], "kind": "target",
                                                                 "target": target}))
    with pytest.raises(ProtocolError, match=r"settings\.prior\.target\.phases\[1\] must be a finite number"):
        protocol.validate_job(replaced(job, ("settings", "prior", "target"), {**target, "phases": [0.0, NAN, 0.0]}))
    with pytest.raises(ProtocolError, match=r"settings\.prior\.kind 'target' needs settings\.prior\.target"):
        protocol.merge_settings({"prior": {"kind": "target"}})


# Any JSON value: NaN and infinities included, and values the job itself uses, so that some
# substitutions stay valid or agree with one field and not another.
MEANINGFUL = st.sampled_from(["target", "random_full", "cpu", "float16", "nonzero", "whole", "left_arm",
                              "right_arm", "left_arm.move_x", "rigid", "", " ", "\x00", "\ud800", 0, 1, 2, -1, 16,
                              999, 10**6, 10**400, 0.5, 1e300, -0.0])
SCALARS = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8) | MEANINGFUL
JSON_VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4) |
                           st.dictionaries(st.text(max_size=6) | st.sampled_from(sorted(protocol.DEFAULT_SETTINGS)),
                                           inner, max_size=3), max_leaves=8)


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_any_json_value_in_any_field_gives_a_valid_job_or_an_error_naming_that_field(job, data):
    paths = sorted(set(field_paths(job)), key=field_name)
    path = data.draw(st.sampled_from(paths), label="field")
    value = data.draw(JSON_VALUES, label="value")
    try:
        protocol.validate_job(replaced(job, path, value))
    except ProtocolError as exc:
        assert names_the_field(str(exc), path), f"{field_name(path)} = {value!r}: {exc}"


def cli(*args):
    out = waits.run([sys.executable, "-m", "sds_backend", *args], cwd=ROOT)
    return out.returncode, out.stdout.decode("utf-8", "replace"), out.stderr.decode("utf-8", "replace")


def job_text(job, path, value) -> bytes:
    return json.dumps(replaced(job, path, value)).encode()


CLI_FILES = [
    ("guidance NaN", lambda job: job_text(job, ("settings", "guidance_scale"), NAN), "settings.guidance_scale"),
    ("seed text", lambda job: job_text(job, ("settings", "seed"), "seven"), "settings.seed"),
    ("frozen no", lambda job: job_text(job, ("settings", "frozen_shape"), "no"), "settings.frozen_shape"),
    ("protocol true", lambda job: job_text(job, ("protocol",), True), "protocol must be 1"),
    ("NUL in caption", lambda job: job_text(job, ("caption",), "a bird\x00 flying"), "caption holds a control"),
    ("lone surrogate", lambda job: job_text(job, ("caption",), "a bird \ud800"), "caption holds a lone surrogate"),
    ("100 000 frames", lambda job: job_text(job, ("settings", "frames"), 10**5), "settings.frames must be"),
    ("not UTF-8", lambda job: job_text(job, ("caption",), "a bird").replace(b'"a bird"', b'"a \xff bird"'),
     "not UTF-8 text (byte 0xff"),
    ("nested 100 000 deep", lambda job: b"[" * 100_000 + b"]" * 100_000, "nests lists or objects too deeply"),
    ("huge integer", lambda job: job_text(job, ("caption",), "x").replace(b'"x"', b"1" + b"0" * 5000),
     "cannot read"),
]


@pytest.mark.parametrize("write,says", [c[1:] for c in CLI_FILES], ids=[c[0] for c in CLI_FILES])
def test_cli_validate_refuses_a_bad_job_file_with_exit_2_and_no_traceback(job, tmp_path, write, says):
    (tmp_path / protocol.JOB_FILE).write_bytes(write(job))
    code, out, err = cli("validate", str(tmp_path))
    assert code == 2 and says in err and "Traceback" not in err and "job valid" not in out, err


@pytest.mark.parametrize("args,says", [
    (["--settings", "[1]"], "settings must be an object of settings"),
    (["--settings", '{"steps": -3}'], "settings.steps must be a whole number"),
    (["--settings", '{"basis_options": {"eigenmodes_per_part": -3}}'], "settings.basis_options.eigenmodes_per_part"),
    (["--settings", "[" * 100_000], "--settings nests lists or objects too deeply"),
    (["--settings", '{"steps": 10'], "--settings is not valid JSON"),
])
def test_cli_new_refuses_bad_settings_with_exit_2_and_no_traceback(tmp_path, args, says):
    code, _, err = cli("new", str(tmp_path / "job"), "--letter", "V", "--caption", "a bird", *args)
    assert code == 2 and says in err and "Traceback" not in err, err
    assert not (tmp_path / "job").exists()


def test_cli_new_refuses_a_caption_that_is_not_text(tmp_path):
    """A byte that is not UTF-8 in the arguments reaches Python as a lone surrogate."""
    code, _, err = cli("new", str(tmp_path / "job"), "--letter", "V", "--caption", b"a bird \xff")
    assert code == 2 and "caption holds a lone surrogate" in err and "Traceback" not in err, err


def test_run_refuses_what_validate_refuses_before_loading_a_model(job, tmp_path):
    """NaN guidance used to finish with exit 0 and a result that ignored the caption."""
    (tmp_path / protocol.JOB_FILE).write_bytes(job_text(job, ("settings", "guidance_scale"), NAN))
    code, out, err = cli("run", str(tmp_path))
    events = [protocol.parse_event(line) for line in out.splitlines()]
    assert code == EXIT_BAD_JOB and "Traceback" not in err, err
    assert events[-1]["event"] == "error" and "settings.guidance_scale must be a finite number" in events[-1]["message"]


def test_result_validation_refuses_booleans_and_steps_beyond_the_job(job):
    frames = [job["outline"]["contours"]] * 16
    good = {"protocol": 1, "mode_names": [m["name"] for m in job["basis"]["modes"]],
            "amplitudes": [[0.0] * 3] * 11, "phases": [0.0] * 3, "phase_group": [0] * 11,
            "base_outline": job["outline"]["contours"], "frames": frames, "steps_done": 1000}
    protocol.validate_result(good, job)
    for key, value, says in [("protocol", True, "another protocol version"),
                             ("amplitudes", [[True, 0.0, 0.0]] + [[0.0] * 3] * 10, "amplitudes[0][0] is true"),
                             ("phase_group", [0.0] * 11, "phase_group[0] must be a whole number"),
                             ("steps_done", 10**6, "steps_done must be a whole number from 0 to 1000")]:
        with pytest.raises(ProtocolError, match=re.escape(says)):
            protocol.validate_result({**good, key: value}, job)


@pytest.mark.parametrize("change,says", [
    (lambda state: state.update(step=10**6), "at step 1000000, outside the job's 0 to 1000 steps"),
    (lambda state: state.update(step=-50), "at step -50"),
    (lambda state: state.update(step=True), "at step True"),
    (lambda state: state["coordinates"].__setitem__((0, 0), NAN), "NaN or infinite values in 'coordinates'"),
    (lambda state: state["phases"].__setitem__(1, INF), "NaN or infinite values in 'phases'"),
])
def test_a_checkpoint_no_run_could_have_written_is_refused(job, tmp_path, change, says):
    state = ModalOptimization(job, prior=None).state_dict()
    change(state)
    torch.save(state, tmp_path / protocol.CHECKPOINT_FILE)
    opt = ModalOptimization(job, prior=None)
    with pytest.raises(ProtocolError, match=re.escape(says) + ".*delete it and `run` the job again"):
        load_checkpoint(opt, tmp_path / protocol.CHECKPOINT_FILE)
    assert opt.step == 0 and bool(torch.isfinite(opt.coordinates).all())


def test_a_sound_checkpoint_still_loads(job, tmp_path):
    trained = ModalOptimization(job, prior=None)
    trained.step = 40
    torch.save(trained.state_dict(), tmp_path / protocol.CHECKPOINT_FILE)
    opt = ModalOptimization(job, prior=None)
    load_checkpoint(opt, tmp_path / protocol.CHECKPOINT_FILE)
    assert opt.step == 40


def _writable(folder: Path) -> bool:
    probe = folder / "probe"
    try:
        probe.touch()
    except OSError:
        return False
    probe.unlink()
    return True


@contextlib.contextmanager
def read_only(folder: Path):
    """`folder` unwritable: by its mode, or (root ignores modes) by the immutable flag, which binds root too."""
    folder.chmod(0o555)
    flagged = False
    if _writable(folder) and shutil.which("chattr"):
        flagged = subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0
    try:
        if _writable(folder):
            pytest.skip("cannot make a folder read-only here")
        yield
    finally:
        if flagged:
            subprocess.run(["chattr", "-i", str(folder)], capture_output=True)
        folder.chmod(0o755)


def test_a_read_only_job_folder_is_refused_before_the_model_loads(job, tmp_path):
    """The model named does not exist: were it looked up first, the message would be about the model."""
    protocol.write_job(tmp_path, replaced(job, ("settings", "prior", "model"), "/nowhere/t2v"))
    out = io.StringIO()
    with read_only(tmp_path):
        code = run_job(tmp_path, stream=out)
        assert sorted(p.name for p in tmp_path.iterdir()) == [protocol.JOB_FILE]
    event = json.loads(out.getvalue().splitlines()[-1])
    assert code == EXIT_BAD_JOB and event["event"] == "error" and "is not writable" in event["message"], event
    assert "/nowhere" not in event["message"]


def test_cli_new_takes_a_decomposed_letter_as_the_one_blender_takes(tmp_path):
    """e + a combining acute, as some keyboards and files give é: one letter, composed (NFC)."""
    code, out, err = cli("new", str(tmp_path / "job"), "--letter", "e\u0301", "--caption", "a bird")
    assert code == 0, err
    assert protocol.read_job(tmp_path / "job")["letter"] == "\u00e9"
