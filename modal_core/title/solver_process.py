"""A solver process (`solver_pool`): reads pickled glyphs from stdin, answers each with a pickled
(True, SolvedGlyph) or (False, the error) on stdout, and exits at the end of stdin.

Run as a script by the pool, not imported. Its first message is the parent's import path, the
package this modal_core lives in and that package's folder: the package is made importable here
without running its `__init__` (which needs Blender), so glyphs pickle under the same names on
both sides.
"""
import importlib
import pickle
import sys
import types


def _package_without_init(package: str, folder: str) -> None:
    """`package` (e.g. bl_ext.user_default.modal_kinetic_typography) as empty modules whose path
    leads to `folder`, so its submodules import and its own `__init__` never runs."""
    names = package.split(".")
    for depth in range(1, len(names) + 1):
        name = ".".join(names[:depth])
        module = types.ModuleType(name)
        module.__path__ = [folder] if depth == len(names) else []
        sys.modules[name] = module


def main() -> None:
    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # a stray print must not corrupt the answers
    path, package, folder = pickle.load(stdin)
    sys.path[:] = path
    if package:
        _package_without_init(package, folder)
    solving = importlib.import_module(f"{package}.modal_core.title.solving" if package else "modal_core.title.solving")
    pickle.dump("ready", stdout)
    stdout.flush()
    while True:
        try:
            source = pickle.load(stdin)
        except EOFError:  # the parent closed it, or died
            return
        try:
            answer = pickle.dumps((True, solving.solve_glyph(source)), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # the parent raises it where the glyph was asked for
            try:
                answer = pickle.dumps((False, exc))
            except Exception:  # an error that does not pickle still answers, by its words
                answer = pickle.dumps((False, RuntimeError(f"{type(exc).__name__}: {exc}")))
        stdout.write(answer)
        stdout.flush()


if __name__ == "__main__":
    main()
