"""How runs are scheduled, apart from how they are scored (:mod:`replication.experiments`).

* :mod:`~replication.scheduling.plan`: which runs a profile needs (:class:`~.plan.RunSpec`), where a run's
  files lie (:class:`~.plan.RunFiles`), and the make fragment that builds them (``make plan``);
* :mod:`~replication.scheduling.lock`: one process at a time per run (a lock file with a heartbeat), and
  :func:`~.lock.run_unless_done`, which runs a run's work only when it is neither done nor held elsewhere;
* :mod:`~replication.scheduling.checkpoint`: the resumable, atomically written training checkpoint;
* :mod:`~replication.scheduling.verify`: the digests that check a run's files before they are used;
* :mod:`~replication.scheduling.status`: runs done, running and missing, with an ETA (``tmmoe status``);
* :mod:`~replication.scheduling.engine`: every missing run, locally or on a Ray cluster (``tmmoe runs``).

None of them changes what a run computes; the README's provenance check
(:mod:`replication.tools.readme`) leaves the engine and the status out of the result code.
"""
