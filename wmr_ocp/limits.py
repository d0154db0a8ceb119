"""Upper limits on problem sizes, so that a typo fails at once instead of after hours.

A grid of ten million intervals or a sample spacing of a nanosecond is almost always a
slip of the keyboard; unchecked, the first builds a model for hours and the second asks
for tens of GiB before anything is said. The limits below are far above what the
paper's problems need (N = 80, T = 8 s, samples every 0.01 s) and the messages say what
the size would have cost.

The costs are measured on this project's model (a laptop-class CPU): building the
Pyomo model takes about 2-4 ms and 40-60 kB per interval (N = 8000: 28 s and 0.5 GB),
before any translation or solve; a logged plant sample takes about 1 kB until it is
written out.
"""

from __future__ import annotations

MAX_INTERVALS = 5000
"""Largest number of control intervals ``N`` of a model (scenario, study or ``--N``)."""

BUILD_S_PER_INTERVAL = 3.5e-3
"""Seconds to build the model, per interval (the upper end of the measurements)."""

BUILD_BYTES_PER_INTERVAL = 64e3
"""Memory of the built model, per interval [bytes]."""

MAX_SAMPLES = 1_000_000
"""Most logged plant samples of one simulation (``duration / sample_dt``)."""

BYTES_PER_SAMPLE = 1e3
"""Memory of one logged sample until the result is written [bytes]."""

MAX_WORKERS = 256
"""Most worker processes of one command (``--workers``)."""

BYTES_PER_WORKER = 0.25e9
"""Memory of one worker process (Python, Pyomo, CasADi and a model) [bytes]."""

SAMPLE_DT_DEFAULT = 0.01
"""The plant's default sample spacing [s] (what ``run`` logs at)."""

MAX_HORIZON = MAX_SAMPLES * SAMPLE_DT_DEFAULT
"""Longest horizon ``T`` of a scenario [s]: its runs log the plant at 0.01 s."""

MAX_STUDY_RUNS = 10_000
"""Most runs of one study without ``--yes`` (the shipped studies have 12 to 120). A study
lists and hashes its runs before the first starts, and at a second a run, 10,000 runs
are about three hours on one worker."""


def _count(n: int) -> float:
    """``n`` as a float for the estimates (an integer of 400 digits does not fit)."""
    return float(min(n, 10**300))


def _size(nbytes: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes / 1e3:.3g} kB"


def duration_text(seconds: float) -> str:
    """``seconds`` in the largest unit that keeps it >= 1 (``"3.2 h"``, ``"45 s"``)."""
    for unit, scale in (("years", 365 * 86400.0), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds:.3g} s"


def intervals_problem(N: int) -> str | None:
    """Why a grid of ``N`` intervals is too large, or None if it is within the limit.

    Parameters
    ----------
    N
        Number of control intervals.

    Returns
    -------
    str or None
        A message (without the key or flag) that says the limit and why.
    """
    if N <= MAX_INTERVALS:
        return None
    return (
        f"must be at most {MAX_INTERVALS} intervals, got {N}: building the model takes "
        f"about {BUILD_S_PER_INTERVAL * 1e3:g} ms and {_size(BUILD_BYTES_PER_INTERVAL)} per "
        f"interval, so N = {N} would need about "
        f"{duration_text(_count(N) * BUILD_S_PER_INTERVAL)} and "
        f"{_size(_count(N) * BUILD_BYTES_PER_INTERVAL)} before the solver starts"
    )


def workers_problem(workers: int) -> str | None:
    """Why ``workers`` processes are too many, or None.

    Parameters
    ----------
    workers
        Number of worker processes asked for (already checked to be >= 1).

    Returns
    -------
    str or None
        A message that says the limit and the memory the processes would take.
    """
    if workers <= MAX_WORKERS:
        return None
    return (
        f"must be at most {MAX_WORKERS}, got {workers}: each worker is a process of about "
        f"{_size(BYTES_PER_WORKER)}, so {workers} would need about "
        f"{_size(_count(workers) * BYTES_PER_WORKER)}"
    )


def samples_problem(duration: float, sample_dt: float) -> str | None:
    """Why ``duration / sample_dt`` logged samples are too many, or None.

    Parameters
    ----------
    duration, sample_dt
        Simulated time and sample spacing [s], both finite and positive.

    Returns
    -------
    str or None
        A message that says the count, the limit and the memory it would take.
    """
    count = duration / sample_dt
    if count <= MAX_SAMPLES:
        return None
    return (
        f"{duration:g} s sampled every {sample_dt:g} s is {count:.3g} samples, above the "
        f"limit of {MAX_SAMPLES}: each logged sample takes about "
        f"{_size(BYTES_PER_SAMPLE)} of memory, so this would need about "
        f"{_size(count * BYTES_PER_SAMPLE)}"
    )


def study_runs_problem(runs: int, estimate: str) -> str | None:
    """Why a study of ``runs`` runs is too large to start without ``--yes``, or None.

    Parameters
    ----------
    runs
        Number of runs, counted from the study's axes.
    estimate
        The rough time of the runs, in words (said in the message).

    Returns
    -------
    str or None
        A message (without the study file) that says the count, the limit and the flag.
    """
    if runs <= MAX_STUDY_RUNS:
        return None
    return (
        f"the study has {runs} runs, above the limit of {MAX_STUDY_RUNS} runs of one study "
        f"({estimate}); give --yes to run it anyway, or shorten an axis"
    )
