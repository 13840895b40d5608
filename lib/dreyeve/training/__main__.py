"""``python -m dreyeve.training JOB.json`` (or ``torchrun --nproc_per_node N -m dreyeve.training
JOB.json``): train the job of :func:`dreyeve.training.loop.job_from_json`."""

from .loop import main

if __name__ == "__main__":
    raise SystemExit(main())
