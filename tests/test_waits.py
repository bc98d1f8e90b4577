"""The suite's wait on a child (tests/waits.py): a child that goes on printing, computing or writing
files is waited for however long it takes; one that does none of these is killed once the bound has
passed, and the failure says what it last printed."""
import sys

import pytest

from tests import waits

STALL_S = 3.0  # short, so the silent child is found quickly; each busy child outlasts it


def python(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def test_a_silent_idle_child_is_killed_and_named_with_its_last_words():
    with pytest.raises(TimeoutError, match=r"made no progress for 3 s .*killed. Its last output: .*going quiet"):
        waits.run(python("print('going quiet', flush=True); import time; time.sleep(600)"), STALL_S, text=True)


@pytest.mark.parametrize("busy", [
    "for i in range(25):\n    print(i, flush=True); time.sleep(0.2)",  # printing
    "end = time.process_time() + 5\nwhile time.process_time() < end: pass",  # computing, silent
    "for i in range(25):\n    open(sys.argv[1] + f'/{i}', 'w').close(); time.sleep(0.2)",  # writing files
], ids=["printing", "computing", "writing"])
def test_a_child_that_makes_progress_is_waited_for_past_the_bound(busy, tmp_path):
    done = waits.run(python(f"import sys, time\n{busy}\nprint('done')") + [str(tmp_path)], STALL_S,
                     watch=[tmp_path], text=True)
    assert done.returncode == 0 and done.stdout.endswith("done\n"), done.stderr


def test_a_child_that_exits_is_answered_at_once_with_its_output_as_bytes():
    done = waits.run(python("import sys; sys.stderr.write('err'); print('out'); sys.exit(3)"), STALL_S)
    assert (done.returncode, done.stdout, done.stderr) == (3, b"out\n", b"err")
