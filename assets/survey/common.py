"""What every survey asset shares: the partitions and a progress logger."""


import contextlib
import time

from dagster import AssetExecutionContext, DynamicPartitionsDefinition, Failure

from aras.errors import ArasError

survey_partitions = DynamicPartitionsDefinition(name="survey")


def log_progress(context: AssetExecutionContext, every_s: float = 5.0):
    """A library progress callback that writes a line to the run's log every few seconds."""
    last = [0.0]

    def report(stage: str, done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] >= every_s or done == total:
            last[0] = now
            context.log.info(f"{stage}: {done:,} / {total:,}")

    return report


@contextlib.contextmanager
def user_errors():
    """An ArasError fails the step with its own message (file and cause), not a traceback."""
    try:
        yield
    except ArasError as exc:
        raise Failure(description=str(exc), allow_retries=False) from exc
