"""Mutation fuzzing of the front end, shared by tests/test_fuzz.py and bench/fuzz_models.py.

:func:`generate` turns the bundled models and a few hand-written seeds into mutated model
texts, deterministically for a seed: characters and tokens deleted, inserted, duplicated or
swapped, lines spliced in from other models, numbers replaced by extreme values (1e308, 0,
-1, nan-ish expressions, huge exponents, deep nesting), long names, odd unicode, includes
and CSV tables of files that are no models (a FIFO, a directory, binary data, /dev/zero).

:func:`run_cases` compiles each text with ``ptmc.load`` in worker processes, one case at a
time per worker, and kills a worker whose case runs past the time limit. Every outcome is
one of :data:`GOOD` (a success, a located :class:`~ptmc.ModelError` or a
:class:`~ptmc.UsageError`) or a failure: a traceback (any other exception), an unlocated
error (a ModelError with a diagnostic without a span, or with none) or a hang.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import random
import re
import resource
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
STDLIB = REPO / "stdlib_models"

OK, LOCATED, USAGE = "success", "located error", "usage error"
TRACEBACK, UNLOCATED, HANG = "traceback", "unlocated error", "hang"
GOOD = (OK, LOCATED, USAGE)
KINDS = (OK, LOCATED, USAGE, TRACEBACK, UNLOCATED, HANG)

WORKER_MEMORY = 4 * 2**30  # address space of a worker [bytes]: a runaway allocation fails
# Mutations compound (a chain of 2000 terms wrapped in 2000 more…); a mutation that makes a
# case longer than this is undone. The parser reads about 50,000 characters of one long
# expression per second, so longer cases measure its speed, not its robustness.
MAX_CASE_CHARS = 40_000

HAND_WRITTEN = {
    "tables": """\
model tables "tables, a map, a source and probes"
param J = 0.5 kg*m^2
param k = 1200 N*m/rad
param T0 = 10 N*m
inertia a J = J
inertia b J = 2*J, c = 0.1 N*m*s/rad
shaft s a -- b k = k, c = 0.5 N*m*s/rad
table mu = [0 rad/s, 0.16; 5 rad/s, 0.13; 50 rad/s, 0.11]
map eng = [_, 0, 0.5, 1; 1000 rpm, -10 N*m, 60 N*m, 110 N*m; 6000 rpm, -25 N*m, 80 N*m, 150 N*m]
table load = csv("table.csv", "s", "N*m")
torque drive at a = T0 * step(0.1 s) + eng(a.w, 0.5) * 0
probe ratio = a.w / max(abs(b.w), 1e-3 rad/s)
initial a w = 100 rpm
""",
    "gears": """\
model gears "a gear pair, a clutch and states"
param J1 = 0.25 kg*m^2
param J2 = 0.1 kg*m^2
param n = 1/(2.1*3.9)
inertia engine J = J1
inertia gearbox J = J2
inertia output
inertia wheel J = 1.5 kg*m^2
damper d engine -- ground c = 0.2 N*m*s/rad
shaft clutch_shaft engine -- gearbox k = 600 N*m/rad, c = 2 N*m*s/rad
gear g gearbox -- output ratio = 1/n
shaft axle output -- wheel k = 1e4 N*m/rad
keep engine
""",
    "include": """\
include "stdlib:modelica_first.ptm"
include "inc.ptm"
param extra = 2 * J_inc
""",
}

# Files a mutated model may include or read as a table; each worker has its own copy.
INCLUDE_TEXT = 'param J_inc = 0.01 kg*m^2 "from an included file"\n'
CSV_TEXT = "# time, torque\n0, 0\n0.5, 10\n1, 12\n"

EXTREME_VALUES = [
    "1e308", "1.8e308", "1e-308", "1e-400", "0", "-1", "0.0", "1e99999999", "1e-99999999",
    "10^10^10", "6^(2^24)", "2^-2000", "0.5^5000", "atan2(0,0)", "(-1)^.5", "sqrt(-1)",
    "1/0", "0^-1", "tan(pi/2)", "exp(1000)", "exp(exp(10))", "sin(exp(exp(10)))",
    "1 mm^99999999", "1 g*m^(1e20)", "(1 m)^1e300", "1e200 kg*m^2 * 1e200", "9" * 5000,
    "0" * 5000 + "1", "1" + "0" * 400, "0." + "0" * 400 + "1", "min(1, atan2(0, 0))",
    "(" * 500 + "1" + ")" * 500, "(" * 99 + "1" + ")" * 99, "+".join(["1"] * 500),
    "^".join(["2"] * 500), "-" * 500 + "1", "*".join(["2"] * 2000), "sqrt(" * 200 + "2" + ")" * 200,
    "1 N*m/(rev/min)", "1e20 rpm", "max(1, 2, 3)", "pi^1000", "sqrt(2)^2000",
    "1e-12", "1e12", "1e-200", "1e200", "1e-30", "1e30",
]
ODD_TEXT = [
    "\u2028", "\u2029", "\x85", "\x0b", "\x0c", "\x00", "\ufeff", "\u200f", "\r", "\t",
    "é", "ß", "𝛑", "\\", '"', "#", "\u00a0", "∞", "NaN", "inf",
]
FILE_LINES = [
    'include "fifo.ptm"', 'include "dir.ptm"', 'include "binary.ptm"', 'include "/dev/zero"',
    'include "/proc/self/environ"', 'include "stdlib:../dsl/grammar.lark"',
    'include "stdlib:../stdlib_models/modelica_first"', 'include "nosuch.ptm"',
    'include "inc.txt"', 'include "self.ptm"', 'include "deep0.ptm"',
    'table q = csv("/dev/zero")', 'table q = csv("fifo.csv")', 'table q = csv("nul.csv")',
    'table q = csv("binary.csv")', 'table q = csv("table.csv", "s", "((((((((m))))))))")',
    'table q = csv("table.csv", "m^99999999", "1")', 'table q = csv("dir.csv")',
    'table q = csv("../../../../../../../../etc/hostname")', 'table q = csv("wide.csv")',
]
DEEP_INCLUDES = 40  # deep0.ptm includes deep1.ptm … past the include-depth limit
TOKEN = re.compile(r"\s+|[A-Za-z_][A-Za-z0-9_]*|\d+\.?\d*(?:[eE][+-]?\d+)?|--|\"[^\"\n]*\"|.",
                   re.S)
NUMBER = re.compile(r"(?<![\w.])\d+\.?\d*(?:[eE][+-]?\d+)?")
VOCABULARY = ["model", "include", "param", "inertia", "state", "keep", "torque", "speed",
              "angle", "at", "initial", "probe", "table", "map", "lock", "open", "engage",
              "disengage", "ground", "--", "=", ",", ":", ";", ".", "(", ")", "[", "]", "+",
              "-", "*", "/", "^", "t", "pi", "sqrt", "atan2", "min", "step", "ramp", "kg*m^2",
              "N*m/rad", "rpm", "gear", "shaft", "clutch", "coupling", "dog", "spring",
              "J", "k", "c", "ratio", "_", '"doc"', "\n", "\\\n", "csv"]


def seeds() -> list[tuple[str, str]]:
    """(name, text) of the bundled models and the hand-written seeds."""
    out = [(p.stem, p.read_text()) for p in sorted(STDLIB.glob("*.ptm"))]
    return out + sorted(HAND_WRITTEN.items())


# --- mutations -------------------------------------------------------------------------------


def _chars(rng: random.Random, text: str, donors: list[str]) -> str:
    if not text:
        return rng.choice(ODD_TEXT)
    i = rng.randrange(len(text))
    op = rng.randrange(4)
    if op == 0:
        return text[:i] + text[i + 1:]
    if op == 1:
        insert = rng.choice(ODD_TEXT + list("()[]=,;:.+-*/^_#\"\\ \n0123456789eEx"))
        return text[:i] + insert + text[i:]
    if op == 2:
        j = min(len(text), i + rng.randint(1, 40))
        return text[:j] + text[i:j] * rng.randint(1, 3) + text[j:]
    j = min(len(text) - 1, i + 1)
    return text[:i] + text[j] + text[i] + text[j + 1:] if j > i else text


def _tokens(rng: random.Random, text: str, donors: list[str]) -> str:
    tokens = TOKEN.findall(text)
    if not tokens:
        return text
    i = rng.randrange(len(tokens))
    op = rng.randrange(4)
    if op == 0:
        del tokens[i]
    elif op == 1:
        tokens.insert(i, tokens[i])
    elif op == 2:
        j = rng.randrange(len(tokens))
        tokens[i], tokens[j] = tokens[j], tokens[i]
    else:
        tokens[i] = rng.choice(VOCABULARY + tokens)
    return "".join(tokens)


def _lines(rng: random.Random, text: str, donors: list[str]) -> str:
    lines = text.split("\n")
    i = rng.randrange(len(lines))
    op = rng.randrange(4)
    if op == 0:
        del lines[i]
    elif op == 1:
        lines.insert(i, lines[i])
    elif op == 2:
        donor = rng.choice(donors).split("\n")
        lines.insert(i, rng.choice(donor))
    else:
        j = rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    return "\n".join(lines)


def _numbers(rng: random.Random, text: str, donors: list[str]) -> str:
    spots = list(NUMBER.finditer(text))
    if not spots:
        return text
    m = rng.choice(spots)
    value = rng.choice(EXTREME_VALUES)
    if rng.random() < 0.3:
        value = f"({value})"
    return text[:m.start()] + value + text[m.end():]


def _names(rng: random.Random, text: str, donors: list[str]) -> str:
    names = sorted(set(re.findall(r"\b[A-Za-z_][A-Za-z0-9_]*\b", text)))
    if not names:
        return text
    name = rng.choice(names)
    new = rng.choice(["x" * rng.choice([1, 100, 5000]), name + rng.choice(ODD_TEXT),
                      rng.choice(VOCABULARY), name.upper(), "_" + name])
    if rng.random() < 0.5:
        return re.sub(rf"\b{re.escape(name)}\b", lambda _: new, text)
    return re.sub(rf"\b{re.escape(name)}\b", lambda _: new, text, count=1)


def _files(rng: random.Random, text: str, donors: list[str]) -> str:
    lines = text.split("\n")
    lines.insert(rng.randrange(len(lines) + 1), rng.choice(FILE_LINES))
    return "\n".join(lines)


def _nesting(rng: random.Random, text: str, donors: list[str]) -> str:
    """Wrap a value after '=' in deep parentheses, a function tower or a long chain."""
    spots = [m.end() for m in re.finditer(r"= *", text)]
    if not spots:
        return text
    at = rng.choice(spots)
    end = text.find("\n", at)
    end = len(text) if end < 0 else end
    value = text[at:end].split('"')[0].split(",")[0].rstrip() or "1"
    depth = rng.choice([50, 99, 100, 101, 150, 500, 2000])
    wrapped = rng.choice([
        "(" * depth + value + ")" * depth,
        "abs(" * depth + value + ")" * depth,
        " + ".join([value] * depth),
        "-" * depth + value,
        value + " * 1" * depth,
    ])
    return text[:at] + wrapped + text[at + len(value):]


MUTATIONS = [_chars, _chars, _tokens, _tokens, _lines, _numbers, _numbers, _names, _files,
             _nesting]


def generate(seed: int, count: int) -> list[tuple[str, str]]:
    """``count`` (label, mutated model text) pairs, the same for the same seed."""
    rng = random.Random(seed)
    pool = seeds()
    donors = [text for _, text in pool]
    cases = []
    for index in range(count):
        name, text = pool[index % len(pool)]
        steps = rng.choice([1, 1, 2, 3, 5])
        applied = []
        for _ in range(steps):
            mutation = rng.choice(MUTATIONS)
            mutated = mutation(rng, text, donors)
            if len(mutated) <= MAX_CASE_CHARS:  # else undone: see MAX_CASE_CHARS
                text = mutated
                applied.append(mutation.__name__.strip("_"))
        cases.append((f"{index}:{name}:{'+'.join(applied)}", text))
    return cases


# --- running cases ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    label: str
    kind: str       # one of KINDS
    detail: str     # the message, or the traceback
    seconds: float
    text: str


def prepare_folder(folder: Path) -> None:
    """The files that FILE_LINES refer to, in a case's folder."""
    (folder / "inc.ptm").write_text(INCLUDE_TEXT)
    (folder / "inc.txt").write_text(INCLUDE_TEXT)
    (folder / "table.csv").write_text(CSV_TEXT)
    (folder / "nul.csv").write_bytes(b"0, 1\n1, \x002\n")
    (folder / "wide.csv").write_text("0, " + "1" * 200_000 + "\n")
    (folder / "binary.ptm").write_bytes(bytes(range(256)) * 4)
    (folder / "binary.csv").write_bytes(bytes(range(256)) * 4)
    (folder / "self.ptm").write_text('include "self.ptm"\n')
    for name in ("dir.ptm", "dir.csv"):
        (folder / name).mkdir(exist_ok=True)
    for name in ("fifo.ptm", "fifo.csv"):
        if not (folder / name).exists():
            os.mkfifo(folder / name)
    for i in range(DEEP_INCLUDES):
        (folder / f"deep{i}.ptm").write_text(f'include "deep{i + 1}.ptm"\n')
    (folder / f"deep{DEEP_INCLUDES}.ptm").write_text("param deepest = 1\n")


def classify(path: str) -> tuple[str, str]:
    """(kind, detail) of compiling the model at ``path``."""
    import ptmc

    try:
        ptmc.load(path)
    except ptmc.ModelError as err:
        if not err.diagnostics or any(d.span is None for d in err.diagnostics):
            return UNLOCATED, err.render() or "a ModelError without diagnostics"
        return LOCATED, err.render()
    except ptmc.UsageError as err:
        return USAGE, str(err)
    except Exception:  # noqa: BLE001 - every other exception is what the fuzzer looks for
        return TRACEBACK, traceback.format_exc()
    return OK, ""


def _worker(conn, folder: str) -> None:
    try:
        resource.setrlimit(resource.RLIMIT_AS, (WORKER_MEMORY, WORKER_MEMORY))
    except (ValueError, OSError):
        pass
    path = os.path.join(folder, "case.ptm")
    while True:
        job = conn.recv()
        if job is None:
            return
        with open(path, "w", encoding="utf-8", errors="surrogatepass") as f:
            f.write(job)
        start = time.perf_counter()
        kind, detail = classify(path)
        conn.send((kind, detail, time.perf_counter() - start))


class _Worker:
    def __init__(self, context, folder: str):
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_worker, args=(child, folder), daemon=True)
        self.process.start()
        child.close()
        self.job: tuple[int, str, str, float] | None = None

    def stop(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.conn.close()


def run_cases(cases: list[tuple[str, str]], workers: int = 2, timeout: float = 5.0,
              progress=None) -> list[Outcome]:
    """Outcomes of ``cases`` (label, text), in order; a case over ``timeout`` s is a hang."""
    import ptmc  # noqa: F401 - import once in the parent, so forked workers start warm

    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)
    results: list[Outcome | None] = [None] * len(cases)
    with tempfile.TemporaryDirectory(prefix="ptmc-fuzz-") as root:
        folders = []
        for w in range(max(1, workers)):
            folder = Path(root) / f"w{w}"
            folder.mkdir()
            prepare_folder(folder)
            folders.append(str(folder))
        pool = [_Worker(context, f) for f in folders]
        todo = list(enumerate(cases))[::-1]
        done = 0
        try:
            while done < len(cases):
                for worker in pool:
                    if worker.job is None and todo:
                        index, (label, text) = todo.pop()
                        worker.conn.send(text)
                        worker.job = (index, label, text, time.perf_counter())
                busy = [w for w in pool if w.job is not None]
                ready = multiprocessing.connection.wait([w.conn for w in busy], timeout=0.05)
                now = time.perf_counter()
                for i, worker in enumerate(pool):
                    if worker.job is None:
                        continue
                    index, label, text, started = worker.job
                    if worker.conn in ready:
                        try:
                            kind, detail, seconds = worker.conn.recv()
                        except EOFError:  # the worker died (a crash of the interpreter)
                            kind, detail, seconds = TRACEBACK, "the worker process died", \
                                now - started
                            worker.stop()
                            pool[i] = _Worker(context, folders[i])
                    elif now - started > timeout:
                        kind, detail, seconds = HANG, f"over {timeout:g} s", now - started
                        worker.stop()
                        pool[i] = _Worker(context, folders[i])
                    else:
                        continue
                    results[index] = Outcome(label, kind, detail, seconds, text)
                    pool[i].job = None
                    done += 1
                    if progress is not None:
                        progress(done, len(cases))
        finally:
            for worker in pool:
                if worker.process.is_alive():
                    worker.conn.send(None)
                worker.stop()
    return [r for r in results if r is not None]


def describe(outcome: Outcome, limit: int = 3000) -> str:
    """A failure for a report: label, kind, the model text (shortened) and the detail."""
    text = outcome.text if len(outcome.text) <= limit else outcome.text[:limit] + "\n[…]"
    return (f"--- case {outcome.label}: {outcome.kind} ({outcome.seconds:.2f} s)\n"
            f"{text}\n--- {outcome.detail[-limit:]}")
